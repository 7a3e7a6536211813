"""Where predicted poses come from: a predictions file, the ground truth, or noisy ground truth.

Predictions file (DESIGN "File contracts"): read and validated by
:func:`assembly_sim.predictions_file.read_predictions` (its rules are listed there). Against the
dataset, :class:`FileSource` adds:

- an id that is not in the dataset: error (a typo must not silently shrink the evaluation);
- a dataset id without a prediction: skipped with a warning; the count is reported;
- the wrong number of poses, or an ``order`` that is not a permutation of the part indices:
  error up front where the dataset's index gives the part count; otherwise (read-only layouts,
  whose part counts are known only once an assembly is loaded) when that assembly is evaluated,
  so the error costs that assembly, not the run, and no assembly is loaded twice.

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

import math
import sys
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from assembly_sim import pose as P
from assembly_sim.assembly import Assembly
from assembly_sim.errors import UserError
from assembly_sim.predictions_file import Prediction, check_fits, read_predictions, write_predictions

__all__ = [
    "FileSource",
    "GroundTruthSource",
    "NoisySource",
    "Prediction",
    "PredictionSource",
    "noisy_poses",
    "open_source",
    "write_predictions",
]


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
        file = read_predictions(path, warn)
        self.path = file.path
        self.spec = str(self.path)
        self._sha256 = file.sha256
        self.predictions = file.predictions
        self._warn = warn

    @property
    def fingerprint(self) -> str:
        return f"file:sha256={self._sha256}"

    def ids(self) -> set[str]:
        return set(self.predictions)

    def check(self, dataset: Any) -> list[str]:
        """Error on ids absent from the dataset or a wrong part count the index shows; return
        the skipped ids. Loads no assembly: those the index gives no count for are checked by
        :meth:`predict`."""
        known = set(dataset.ids)
        unknown = [k for k in self.predictions if k not in known]
        if unknown:
            more = f" (and {len(unknown) - 1} more)" if len(unknown) > 1 else ""
            raise UserError(f"assembly {unknown[0]!r} is not in the dataset{more}", self.path)
        counts = {e["id"]: e.get("n_parts") for e in dataset.entries}
        for key, pred in self.predictions.items():
            if counts.get(key) is not None:
                check_fits(key, pred, int(counts[key]), self.path)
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
            check_fits(assembly.id, pred, assembly.n_parts, self.path)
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
