"""Where predicted poses come from: a predictions file, the ground truth, or noisy ground truth.

Predictions file (DESIGN "File contracts"): one JSON object keyed by assembly id::

    {"<id>": {"order": [part indices in placement sequence], "poses": [[tx, ty, tz, qw, qx, qy, qz], ...]}}

poses in the dataset's part order and world frame; ``order`` may be omitted or null (KT is then not
reported). Other keys of an entry are ignored. Validation policy (every problem is a one-line
:class:`UserError` naming the file):

- malformed JSON, a top level that is not an object, an entry without ``poses``: error;
- an id that is not in the dataset: error (a typo must not silently shrink the evaluation);
- a dataset id without a prediction: skipped with a warning; the count is reported;
- the wrong number of poses, a pose that is not 7 numbers, NaN or infinity: error;
- a translation beyond 1e6 (the shape's diagonal is 1): error; squared distances of such poses
  overflow, and a metric that cannot be computed would silently drop out of the means;
- a quaternion whose norm is off by more than 1e-3: error. Within 1e-3 it is renormalised
  (float32 round-off and printing to few digits are normal); a warning counts those off by more
  than 1e-6;
- an ``order`` that is not a permutation of the part indices: error.

Sources other than a file:

- ``gt``: the ground-truth poses and order (the upper bound: geometric metrics are perfect).
- ``noisy:SIGMA``: ground truth with Gaussian noise, order unchanged. Each translation gets
  ``N(0, SIGMA^2)`` per axis. Each rotation is composed (in the world frame, about the part's
  centre) with a random rotation whose rotation vector has ``N(0, s_i^2)`` components,
  ``s_i = SIGMA * sqrt(3/2) / r_i`` with ``r_i`` the RMS radius of part ``i``'s canonical points:
  the rotation then moves the points by the same RMS distance as the translation noise
  (``E|w x p|^2 = 2 s^2 |p|^2`` against ``3 SIGMA^2``). The generator is seeded by
  ``(seed, crc32(id))``, so an assembly's noise does not depend on which others are evaluated.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from assembly_sim import atomic_io
from assembly_sim import pose as P
from assembly_sim.assembly import Assembly
from assembly_sim.errors import UserError

UNIT_TOLERANCE = 1e-3
SILENT_TOLERANCE = 1e-6
MAX_TRANSLATION = 1e6


@dataclass
class Prediction:
    """One assembly's prediction.

    Attributes:
        poses: ``(N, 7)`` unit-quaternion poses in the dataset's part order.
        order: predicted placement sequence, or None.
    """

    poses: np.ndarray
    order: list[int] | None = None


def _warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr)


class PredictionSource:
    """Base class: yields a :class:`Prediction` per assembly (or None to skip it)."""

    spec: str = ""

    @property
    def fingerprint(self) -> str:
        """A string that changes whenever the predictions would change."""
        raise NotImplementedError

    def ids(self) -> set[str] | None:
        """The ids this source predicts, or None for "every assembly"."""
        return None

    def check(self, dataset: Any) -> list[str]:
        """Validate against a dataset; return the dataset ids that will be skipped."""
        return []

    def predict(self, assembly: Assembly) -> Prediction | None:
        """The prediction for ``assembly``, or None when there is none."""
        raise NotImplementedError


class GroundTruthSource(PredictionSource):
    """The ground-truth poses and order."""

    spec = "gt"

    @property
    def fingerprint(self) -> str:
        return "gt"

    def predict(self, assembly: Assembly) -> Prediction:
        return Prediction(assembly.poses.copy(), list(assembly.order))


# Beyond the shape's diagonal (1 after normalisation) the noise scatters parts off the shape.
MAX_NOISE_SIGMA = 1.0


class NoisySource(PredictionSource):
    """Ground truth with seeded Gaussian pose noise (see the module docstring)."""

    def __init__(self, sigma: float, seed: int = 0) -> None:
        if not math.isfinite(sigma) or not 0 <= sigma <= MAX_NOISE_SIGMA:
            raise UserError(
                f"noise sigma must be a number in [0, {MAX_NOISE_SIGMA}] (the shape's diagonal is 1), "
                f"got {sigma}"
            )
        self.sigma = float(sigma)
        self.seed = int(seed)
        self.spec = f"noisy:{self.sigma!r}"

    @property
    def fingerprint(self) -> str:
        return f"noisy:{self.sigma!r}:seed={self.seed}"

    def predict(self, assembly: Assembly) -> Prediction:
        rng = np.random.default_rng([self.seed, zlib.crc32(assembly.id.encode("utf-8"))])
        return Prediction(noisy_poses(assembly, self.sigma, rng), list(assembly.order))


def noisy_poses(assembly: Assembly, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Ground-truth poses with translation and matching rotation noise. Returns ``(N, 7)``."""
    n = assembly.n_parts
    poses = assembly.poses.copy()
    radius = np.sqrt(np.mean(np.sum(assembly.canonical_points().astype(np.float64) ** 2, axis=-1), axis=-1))
    rot_sigma = sigma * math.sqrt(1.5) / np.maximum(radius, 1e-6)
    dt = rng.normal(scale=sigma, size=(n, 3))
    rotvec = rng.normal(size=(n, 3)) * rot_sigma[:, None]
    poses[:, :3] += dt
    poses[:, 3:] = P.normalize_quat(P.quat_multiply(P.axis_angle_to_quat(rotvec), poses[:, 3:]))
    return poses


class FileSource(PredictionSource):
    """Predictions read from a JSON file (validated on load; see the module docstring)."""

    def __init__(self, path: str | Path, warn: Callable[[str], None] = _warn) -> None:
        self.path = Path(path)
        self.spec = str(self.path)
        try:
            raw_bytes = self.path.read_bytes()
        except FileNotFoundError:
            raise UserError("predictions file not found", self.path) from None
        except IsADirectoryError:
            raise UserError("predictions path is a folder, expected a JSON file", self.path) from None
        self._sha256 = hashlib.sha256(raw_bytes).hexdigest()
        try:
            raw = json.loads(raw_bytes.decode("utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise UserError(f"malformed JSON ({err})", self.path) from None
        if not isinstance(raw, dict):
            raise UserError("expected a JSON object keyed by assembly id", self.path)
        if not raw:
            raise UserError("no predictions in file", self.path)
        self.predictions: dict[str, Prediction] = {}
        renormalised = 0
        for key, entry in raw.items():
            pred, fixed = self._parse_entry(key, entry)
            self.predictions[key] = pred
            renormalised += fixed
        if renormalised:
            warn(
                f"{self.path}: renormalised {renormalised} quaternion(s) whose norm was off by "
                f"more than {SILENT_TOLERANCE:g} (up to {UNIT_TOLERANCE:g})"
            )
        self._warn = warn

    def _parse_entry(self, key: str, entry: Any) -> tuple[Prediction, int]:
        where = f"assembly {key!r}"
        if not isinstance(entry, dict) or "poses" not in entry:
            raise UserError(f"{where}: expected an object with 'poses'", self.path)
        raw_poses = entry["poses"]
        if not isinstance(raw_poses, list) or not raw_poses:
            raise UserError(f"{where}: 'poses' must be a non-empty list of 7-number lists", self.path)
        for k, p in enumerate(raw_poses):
            if (
                not isinstance(p, list)
                or len(p) != 7
                or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in p)
            ):
                raise UserError(f"{where}: pose {k} must be 7 numbers [tx,ty,tz,qw,qx,qy,qz]", self.path)
        poses = np.asarray(raw_poses, dtype=np.float64)
        bad = np.flatnonzero(~np.all(np.isfinite(poses), axis=1))
        if bad.size:
            raise UserError(f"{where}: pose of part {int(bad[0])} contains NaN or infinity", self.path)
        far = np.flatnonzero(np.any(np.abs(poses[:, :3]) > MAX_TRANSLATION, axis=1))
        if far.size:
            raise UserError(
                f"{where}: translation of part {int(far[0])} is beyond {MAX_TRANSLATION:g} "
                "(the shape's diagonal is 1)",
                self.path,
            )
        norms = np.linalg.norm(poses[:, 3:], axis=1)
        off = np.abs(norms - 1.0)
        if np.any(off > UNIT_TOLERANCE):
            k = int(np.argmax(off))
            raise UserError(
                f"{where}: quaternion of part {k} is not unit (norm {norms[k]:.6g}; "
                f"tolerance {UNIT_TOLERANCE:g})",
                self.path,
            )
        poses[:, 3:] /= norms[:, None]
        order = entry.get("order")
        if order is not None:
            # Whether it is a permutation of the right length is checked against the dataset,
            # after the part count, so a wrong count is reported as such.
            if not isinstance(order, list) or not all(
                isinstance(v, int) and not isinstance(v, bool) for v in order
            ):
                raise UserError(f"{where}: 'order' must be a list of part indices", self.path)
            order = [int(v) for v in order]
        return Prediction(poses, order), int(np.sum(off > SILENT_TOLERANCE))

    def _check_size(self, key: str, pred: Prediction, n: int) -> None:
        if len(pred.poses) != n:
            raise UserError(
                f"assembly {key!r}: {len(pred.poses)} poses but the assembly has {n} parts", self.path
            )
        if pred.order is not None and sorted(pred.order) != list(range(n)):
            raise UserError(f"assembly {key!r}: 'order' must be a permutation of 0..{n - 1}", self.path)

    @property
    def fingerprint(self) -> str:
        return f"file:sha256={self._sha256}"

    def ids(self) -> set[str]:
        return set(self.predictions)

    def check(self, dataset: Any) -> list[str]:
        """Error on ids absent from the dataset or a wrong part count; return the skipped ids."""
        known = set(dataset.ids)
        unknown = [k for k in self.predictions if k not in known]
        if unknown:
            more = f" (and {len(unknown) - 1} more)" if len(unknown) > 1 else ""
            raise UserError(f"assembly {unknown[0]!r} is not in the dataset{more}", self.path)
        counts = {e["id"]: e.get("n_parts") for e in dataset.entries}
        for key, pred in self.predictions.items():
            n = counts.get(key)
            if n is None:
                n = dataset.get(key).n_parts
            self._check_size(key, pred, int(n))
        skipped = [k for k in dataset.ids if k not in self.predictions]
        if skipped:
            self._warn(
                f"{self.path}: no prediction for {len(skipped)} of {len(dataset)} dataset assemblies "
                f"(e.g. {skipped[0]!r}); they are skipped"
            )
        return skipped

    def predict(self, assembly: Assembly) -> Prediction | None:
        pred = self.predictions.get(assembly.id)
        if pred is not None:
            self._check_size(assembly.id, pred, assembly.n_parts)
        return pred


def open_source(spec: str, seed: int = 0, warn: Callable[[str], None] = _warn) -> PredictionSource:
    """Parse ``--predictions``: ``gt``, ``noisy:SIGMA`` or a path to a predictions JSON file."""
    if spec == "gt":
        return GroundTruthSource()
    if spec.startswith("noisy:"):
        text = spec.split(":", 1)[1]
        try:
            sigma = float(text)
        except ValueError:
            raise UserError(f"--predictions {spec!r}: expected noisy:SIGMA with SIGMA a number") from None
        return NoisySource(sigma, seed)
    return FileSource(spec, warn=warn)


def write_predictions(path: str | Path, predictions: dict[str, Prediction]) -> Path:
    """Atomically write predictions in the file-contract format (``order`` omitted when None)."""
    out: dict[str, Any] = {}
    for key, pred in predictions.items():
        entry: dict[str, Any] = {}
        if pred.order is not None:
            entry["order"] = [int(v) for v in pred.order]
        entry["poses"] = np.asarray(pred.poses, dtype=np.float64).tolist()
        out[key] = entry
    return atomic_io.write_json(path, out, indent=None)
