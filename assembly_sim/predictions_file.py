"""The predictions file (DESIGN "File contracts"): its one reader, its one writer and their one rule.

One JSON object keyed by assembly id::

    {"<id>": {"order": [part indices in placement sequence], "poses": [[tx, ty, tz, qw, qx, qy, qz], ...]}}

poses in the dataset's part order and world frame; ``order`` may be omitted or null (KT is then not
reported). Other keys of an entry are ignored. ``assembly-sim predict`` writes it
(:func:`write_predictions`); ``evaluate``, ``report`` and ``rollout`` read it
(:func:`read_predictions`); the env's Manual-PA agent applies the same rule to a dict
(:func:`parse_entry`). Validation (every problem is a one-line :class:`UserError` naming the file):

- malformed JSON, a top level that is not an object, no entry, an entry without ``poses``: error;
- a pose that is not 7 numbers, NaN or infinity: error;
- a translation beyond 1e6 (the shape's diagonal is 1): error; squared distances of such poses
  overflow, and a metric that cannot be computed would silently drop out of the means;
- a quaternion whose norm is off by more than 1e-3: error. Within 1e-3 it is renormalised
  (float32 round-off and printing to few digits are normal); a warning counts those off by more
  than 1e-6;
- an ``order`` that is not a list of integers: error.

Against an assembly (:func:`check_fits`, once its part count is known): the wrong number of poses,
or an ``order`` that is not a permutation of the part indices, is an error.
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from assembly_sim import atomic_io
from assembly_sim.errors import UserError
from assembly_sim.pose import UNIT_TOLERANCE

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


@dataclass
class PredictionsFile:
    """A predictions file as read.

    Attributes:
        path: where it was read from.
        sha256: hash of its bytes (what an evaluation's fingerprint records).
        predictions: the validated predictions by assembly id, in file order.
        renormalised: quaternions renormalised because their norm was off by more than
            ``SILENT_TOLERANCE`` (at most ``UNIT_TOLERANCE``).
    """

    path: Path
    sha256: str
    predictions: dict[str, Prediction]
    renormalised: int


def _warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr)


def parse_entry(key: str, entry: Any, source: str | Path | None = None) -> tuple[Prediction, int]:
    """One entry under the file's rule: the prediction and how many quaternions were renormalised
    beyond ``SILENT_TOLERANCE``. Problems raise :class:`UserError` naming ``source``."""
    where = f"assembly {key!r}"
    if not isinstance(entry, Mapping) or "poses" not in entry:
        raise UserError(f"{where}: expected an object with 'poses'", source)
    raw_poses = entry["poses"]
    if not isinstance(raw_poses, list) or not raw_poses:
        raise UserError(f"{where}: 'poses' must be a non-empty list of 7-number lists", source)
    for k, p in enumerate(raw_poses):
        if (
            not isinstance(p, list)
            or len(p) != 7
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in p)
        ):
            raise UserError(f"{where}: pose {k} must be 7 numbers [tx,ty,tz,qw,qx,qy,qz]", source)
    poses = np.asarray(raw_poses, dtype=np.float64)
    bad = np.flatnonzero(~np.all(np.isfinite(poses), axis=1))
    if bad.size:
        raise UserError(f"{where}: pose of part {int(bad[0])} contains NaN or infinity", source)
    far = np.flatnonzero(np.any(np.abs(poses[:, :3]) > MAX_TRANSLATION, axis=1))
    if far.size:
        raise UserError(
            f"{where}: translation of part {int(far[0])} is beyond {MAX_TRANSLATION:g} "
            "(the shape's diagonal is 1)",
            source,
        )
    norms = np.linalg.norm(poses[:, 3:], axis=1)
    off = np.abs(norms - 1.0)
    if np.any(off > UNIT_TOLERANCE):
        k = int(np.argmax(off))
        raise UserError(
            f"{where}: quaternion of part {k} is not unit (norm {norms[k]:.6g}; "
            f"tolerance {UNIT_TOLERANCE:g})",
            source,
        )
    poses[:, 3:] /= norms[:, None]
    order = entry.get("order")
    if order is not None:
        # Whether it is a permutation of the right length is checked against the assembly
        # (check_fits), after the part count, so a wrong count is reported as such.
        if not isinstance(order, list) or not all(
            isinstance(v, int) and not isinstance(v, bool) for v in order
        ):
            raise UserError(f"{where}: 'order' must be a list of part indices", source)
        order = [int(v) for v in order]
    return Prediction(poses, order), int(np.sum(off > SILENT_TOLERANCE))


def check_fits(key: str, prediction: Prediction, n_parts: int, source: str | Path | None = None) -> None:
    """Raise :class:`UserError` when ``prediction`` does not fit an assembly of ``n_parts`` parts."""
    if len(prediction.poses) != n_parts:
        raise UserError(
            f"assembly {key!r}: {len(prediction.poses)} poses but the assembly has {n_parts} parts", source
        )
    if prediction.order is not None and sorted(prediction.order) != list(range(n_parts)):
        raise UserError(f"assembly {key!r}: 'order' must be a permutation of 0..{n_parts - 1}", source)


def parse_predictions(raw: Any, source: str | Path | None = None) -> tuple[dict[str, Prediction], int]:
    """A whole file's decoded JSON under the rule: predictions by id and the renormalised count."""
    if not isinstance(raw, Mapping):
        raise UserError("expected a JSON object keyed by assembly id", source)
    if not raw:
        raise UserError("no predictions in file", source)
    predictions: dict[str, Prediction] = {}
    renormalised = 0
    for key, entry in raw.items():
        predictions[str(key)], fixed = parse_entry(str(key), entry, source)
        renormalised += fixed
    return predictions, renormalised


def read_predictions(path: str | Path, warn: Callable[[str], None] = _warn) -> PredictionsFile:
    """Read and validate a predictions file (see the module docstring); ``warn`` gets the
    renormalisation count when there is one."""
    path = Path(path)
    try:
        raw_bytes = path.read_bytes()
    except FileNotFoundError:
        raise UserError("predictions file not found", path) from None
    except IsADirectoryError:
        raise UserError("predictions path is a folder, expected a JSON file", path) from None
    try:
        raw = json.loads(raw_bytes.decode("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise UserError(f"malformed JSON ({err})", path) from None
    predictions, renormalised = parse_predictions(raw, path)
    if renormalised:
        warn(
            f"{path}: renormalised {renormalised} quaternion(s) whose norm was off by "
            f"more than {SILENT_TOLERANCE:g} (up to {UNIT_TOLERANCE:g})"
        )
    return PredictionsFile(path, hashlib.sha256(raw_bytes).hexdigest(), predictions, renormalised)


def entry_json(prediction: Prediction) -> dict[str, Any]:
    """One entry in the file's form (``order`` omitted when None)."""
    entry: dict[str, Any] = {}
    if prediction.order is not None:
        entry["order"] = [int(v) for v in prediction.order]
    entry["poses"] = np.asarray(prediction.poses, dtype=np.float64).tolist()
    return entry


def write_predictions(path: str | Path, predictions: Mapping[str, Prediction]) -> Path:
    """Atomically write ``predictions`` as a predictions file.

    Each entry is first held to the reader's rule, so no file is written that
    :func:`read_predictions` would refuse (a pose with NaN is a :class:`UserError` naming ``path``).
    """
    out = {str(key): entry_json(pred) for key, pred in predictions.items()}
    parse_predictions(out, path)
    return atomic_io.write_json(path, out)
