"""The paper's geometric metrics for one predicted assembly, and their aggregation over a dataset.

After group-aware matching (:mod:`assembly_sim.metrics.matching`) ground-truth part ``i`` is
paired with predicted part ``[i] = perm[i]``, and, as in the paper's supplement, the matched
*predicted pose* is applied to ground-truth part ``i``'s own canonical points ``X_i``:

- part distance ``CD_i = CD(R(q^_[i]) X_i + t^_[i], R(q_i) X_i + t_i)``;
- PA: fraction of parts with ``CD_i <= 0.01``; SR: 1 when every part passes, else 0;
- SCD: CD between the unions ``U_i (R(q^_[i]) X_i + t^_[i])`` and ``U_i (R(q_i) X_i + t_i)``,
  reported x 1e3;
- KT: Kendall's tau-b between the predicted and ground-truth step of each part, after the same
  matching (DESIGN: "before any metric, predicted parts are matched"): ground-truth part ``i``
  gets the predicted step of its matched part ``[i]``. Equivalent parts are indistinguishable
  (identical points), so only the matching says which leg a prediction placed where; compared
  index by index, two identical legs placed correctly but named in swapped order would lower KT.
  ``kendall_tau(order, assembly.order)`` gives that unmatched, index-by-index variant.

Mode ``"image_pa"`` changes only the per-part distance and the PA test to Image-PA's
convention (unsquared nearest-neighbour distances, the two directions averaged, strict
``CD_i < threshold``); matching and SCD stay as above so SCD is comparable across modes.

Dataset figures average per shape: PA, SR, SCD and KT are means of the per-assembly values.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from scipy.stats import kendalltau

from assembly_sim import pose as P
from assembly_sim.assembly import Assembly
from assembly_sim.metrics.chamfer import MODES, chamfer
from assembly_sim.metrics.matching import match_points

PA_THRESHOLD = 0.01
SCD_SCALE = 1e3
GEOMETRY_KEYS = ("scd", "pa", "sr", "kt")


def kendall_tau(pred_order: Sequence[int], gt_order: Sequence[int]) -> float | None:
    """Kendall's tau-b between the steps that two placement orders give each part.

    Args:
        pred_order: predicted placement sequence (a permutation of ``0..N-1``).
        gt_order: ground-truth placement sequence.
    Returns:
        tau-b in ``[-1, 1]``, or None when it is undefined (fewer than two parts).
    """
    n = len(gt_order)
    _check_order(pred_order, n)
    _check_order(gt_order, n)
    if n < 2:
        return None
    pred_steps = np.empty(n, dtype=np.int64)
    pred_steps[np.asarray(pred_order)] = np.arange(n)
    gt_steps = np.empty(n, dtype=np.int64)
    gt_steps[np.asarray(gt_order)] = np.arange(n)
    tau = kendalltau(pred_steps, gt_steps, variant="b").statistic
    return None if not np.isfinite(tau) else float(tau)


def matched_kendall_tau(pred_order: Sequence[int], perm: np.ndarray, gt_order: Sequence[int]) -> float | None:
    """KT after matching: ground-truth part ``i`` takes the predicted step of part ``perm[i]``.

    Args:
        pred_order: predicted placement sequence of predicted part indices.
        perm: ``(N,)`` matching, ``perm[i]`` = predicted part matched to ground-truth part ``i``.
        gt_order: ground-truth placement sequence.
    """
    n = len(gt_order)
    _check_order(pred_order, n)
    pred_steps = np.empty(n, dtype=np.int64)
    pred_steps[np.asarray(pred_order)] = np.arange(n)
    return kendall_tau(np.argsort(pred_steps[np.asarray(perm)], kind="stable").tolist(), gt_order)


def _check_order(order: Sequence[int], n: int) -> None:
    if sorted(int(k) for k in order) != list(range(n)):
        raise ValueError(f"order must be a permutation of 0..{n - 1}, got {list(order)}")


def assembly_metrics(
    assembly: Assembly,
    poses: np.ndarray,
    order: Sequence[int] | None = None,
    mode: str = "manual_pa",
    threshold: float = PA_THRESHOLD,
) -> dict[str, Any]:
    """SCD, PA, SR, KT and the per-part distances of one prediction.

    Args:
        assembly: the ground truth.
        poses: ``(N, 7)`` predicted poses in the assembly's part order.
        order: predicted placement sequence (of predicted part indices), or None (KT is then None).
        mode: ``"manual_pa"`` or ``"image_pa"`` (see the module docstring).
        threshold: the PA distance threshold.
    Returns:
        ``{"scd": float (x 1e3), "pa": float, "sr": float, "kt": float | None,
        "part_cd": [N floats, in the mode's convention, indexed by ground-truth part]}``.
    """
    if mode not in MODES:
        raise ValueError(f"unknown metrics mode {mode!r}; expected one of {MODES}")
    poses = np.asarray(poses, dtype=np.float64)
    problem = P.validate_poses(poses, assembly.n_parts)
    if problem:
        raise ValueError(problem)
    canonical = assembly.canonical_points()
    gt_points = P.apply_pose(assembly.poses, canonical)
    perm = match_points(P.apply_pose(poses, canonical), gt_points, assembly.groups)
    # The matched predicted pose goes onto ground-truth part i's own points.
    matched_points = P.apply_pose(poses[perm], canonical)
    part_cd = chamfer(matched_points, gt_points, mode=mode)
    ok = part_cd <= threshold if mode == "manual_pa" else part_cd < threshold
    scd = float(chamfer(matched_points.reshape(-1, 3), gt_points.reshape(-1, 3))) * SCD_SCALE
    kt = None if order is None else matched_kendall_tau(order, perm, assembly.order)
    return {
        "scd": scd,
        "pa": float(ok.mean()),
        "sr": float(ok.all()),
        "kt": kt,
        "part_cd": [float(d) for d in part_cd],
    }


def aggregate(records: Iterable[dict[str, Any]]) -> dict[str, Any]:
    """Dataset figures: the mean of each geometric metric over shapes.

    Args:
        records: per-assembly geometry dicts as returned by :func:`assembly_metrics` (or full
            evaluation records holding one under ``"geometry"``).
    Returns:
        ``{"n": count, "scd", "pa", "sr", "kt", "n_kt"}``; a mean is None when no record has the
        metric (KT of shapes without a predicted order, or with one part, is left out of its mean).
    """
    values: dict[str, list[float]] = {k: [] for k in GEOMETRY_KEYS}
    n = 0
    for rec in records:
        geo = rec.get("geometry", rec) if isinstance(rec, dict) else rec
        n += 1
        for k in GEOMETRY_KEYS:
            v = geo.get(k)
            if v is not None:
                values[k].append(float(v))
    out: dict[str, Any] = {"n": n}
    for k in GEOMETRY_KEYS:
        out[k] = float(np.mean(values[k])) if values[k] else None
    out["n_kt"] = len(values["kt"])
    return out
