"""Group-aware matching of predicted parts to ground-truth parts.

Geometrically equivalent parts (a table's four legs) are interchangeable: a prediction that puts
leg 1 where leg 2 belongs is right. Before any metric, inside each equivalence group, predicted
parts are assigned to ground-truth parts by the Hungarian algorithm on the per-pair chamfer
distance ``C[j, i] = CD(R(q^_i) X_i + t^_i, R(q_j) X_j + t_j)`` (prediction ``i`` against ground
truth ``j``), clamped at 1 as the official Manual-PA code does, so a wildly wrong part costs no
more than "wrong".
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from assembly_sim import pose as P
from assembly_sim.assembly import Assembly
from assembly_sim.metrics.chamfer import chamfer_matrix

MATCH_CLAMP = 1.0


def match_points(
    pred_points: np.ndarray, gt_points: np.ndarray, groups: list[list[int]], clamp: float = MATCH_CLAMP
) -> np.ndarray:
    """Hungarian matching inside each group on the clamped chamfer-distance matrix.

    Args:
        pred_points: ``(N, P, 3)`` each part's points under its predicted pose.
        gt_points: ``(N, P, 3)`` each part's points under its ground-truth pose.
        groups: equivalence groups of part indices covering ``0..N-1``.
        clamp: upper bound applied to the pair costs.
    Returns:
        ``(N,)`` int64 ``perm`` with ``perm[i]`` the predicted part matched to ground-truth part ``i``
        (a permutation that only exchanges parts of the same group).
    """
    n = len(gt_points)
    perm = np.arange(n)
    multi = [np.asarray(g, dtype=np.int64) for g in groups if len(g) > 1]
    if not multi:
        return perm
    for g in multi:
        # cost[j, i]: ground-truth part g[j] against predicted part g[i].
        cost = np.minimum(chamfer_matrix(gt_points[g], pred_points[g]), clamp)
        rows, cols = linear_sum_assignment(cost)
        perm[g[rows]] = g[cols]
    return perm


def match_parts(assembly: Assembly, poses: np.ndarray, clamp: float = MATCH_CLAMP) -> np.ndarray:
    """Match predicted parts to ground-truth parts of ``assembly`` inside its equivalence groups.

    Args:
        assembly: the ground truth (parts, poses, groups).
        poses: ``(N, 7)`` predicted poses in the assembly's part order.
    Returns:
        ``(N,)`` ``perm``: ground-truth part ``i`` is matched to predicted part ``perm[i]``.
    """
    poses = np.asarray(poses, dtype=np.float64)
    canonical = assembly.canonical_points()
    return match_points(
        P.apply_pose(poses, canonical), P.apply_pose(assembly.poses, canonical), assembly.groups, clamp
    )
