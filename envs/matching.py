"""Fast exact group-aware scoring of placed parts: chamfer distances with cheap lower bounds.

The env scores every placement against the ground-truth slots of the part's equivalence group,
and at the end of an episode needs the official Hungarian matching (:mod:`assembly_sim.metrics`)
on the exact chamfer distances. Exact distances cost two k-d tree queries of 1000 points each;
most of them are never needed, because a far-off pair cannot win the assignment. So:

- every pair gets a cheap *lower bound* from a farthest-point subset of each cloud, queried
  against the other cloud's full k-d tree: each point ``a`` is represented by its subset point
  ``s(a)``, at most ``rho(s)`` away, hence ``min_b |a - b| >= max(0, min_b |s(a) - b| - rho(s(a)))``;
  averaging the squares with the subset's weights (the share of points each subset point
  represents) bounds each direction of the chamfer distance from below;
- :func:`lazy_assignment` solves the assignment on the bounds, computes the exact distance of
  the chosen pairs that are still bounds, and repeats until every chosen pair is exact. The
  result is an optimal assignment for the exact costs: its exact cost equals its bound-cost,
  which is at most any other assignment's bound-cost, itself at most that assignment's exact
  cost.

The same queries give a chamfer *estimate* (the weighted subset means without the ``rho``
margin), which the env uses to pick the slot a placement claims.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from assembly_sim.geometry import sampling

SUBSET = 128


class _Cloud:
    """One canonical cloud: its k-d tree, an FPS subset with weights and per-point radii."""

    def __init__(self, points: np.ndarray, subset: int) -> None:
        self.points = np.ascontiguousarray(points, dtype=np.float64)
        self.tree = cKDTree(self.points)
        idx = sampling.farthest_point_sampling(self.points, min(subset, len(self.points)))
        self.sub = self.points[idx]
        dist, owner = cKDTree(self.sub).query(self.points)
        self.weights = np.bincount(owner, minlength=len(self.sub)) / len(self.points)
        self.rho = np.zeros(len(self.sub))
        np.maximum.at(self.rho, owner, dist)


class PartClouds:
    """The canonical point clouds of an assembly's parts (equivalent parts share one cloud object).

    Args:
        points: per part ``(P, 3)`` canonical points; parts passing the same array object share
            all derived data.
        subset: size of the farthest-point subsets behind the bounds and estimates.
    """

    def __init__(self, points: Sequence[np.ndarray], subset: int = SUBSET) -> None:
        built: dict[int, _Cloud] = {}
        self.clouds: list[_Cloud] = []
        for pts in points:
            if id(pts) not in built:
                built[id(pts)] = _Cloud(pts, subset)
            self.clouds.append(built[id(pts)])

    def same(self, a: int, b: int) -> bool:
        """Whether parts ``a`` and ``b`` have the very same canonical points."""
        return self.clouds[a] is self.clouds[b]

    def chamfer(self, a: int, t_a: np.ndarray, b: int, t_b: np.ndarray) -> float:
        """Exact ``CD(T_a X_a, T_b X_b)`` (squared distances, both directions' means summed).

        Args:
            t_a, t_b: ``(4, 4)`` rigid transforms.
        """
        ca, cb = self.clouds[a], self.clouds[b]
        ab, ba = _relative(t_a, t_b)
        d_ab = cb.tree.query(ca.points @ ab[:3, :3].T + ab[:3, 3])[0]
        d_ba = ca.tree.query(cb.points @ ba[:3, :3].T + ba[:3, 3])[0]
        return float(np.mean(d_ab**2) + np.mean(d_ba**2))

    def bounds(self, a: int, t_a: np.ndarray, b: int, t_b: np.ndarray) -> tuple[float, float]:
        """``(lower bound, estimate)`` of ``CD(T_a X_a, T_b X_b)`` (see the module docstring)."""
        ca, cb = self.clouds[a], self.clouds[b]
        ab, ba = _relative(t_a, t_b)
        d_ab = cb.tree.query(ca.sub @ ab[:3, :3].T + ab[:3, 3])[0]
        d_ba = ca.tree.query(cb.sub @ ba[:3, :3].T + ba[:3, 3])[0]
        low = np.dot(ca.weights, np.maximum(d_ab - ca.rho, 0.0) ** 2)
        low += np.dot(cb.weights, np.maximum(d_ba - cb.rho, 0.0) ** 2)
        estimate = np.dot(ca.weights, d_ab**2) + np.dot(cb.weights, d_ba**2)
        return float(low), float(estimate)


def _relative(t_a: np.ndarray, t_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``T_b^-1 T_a`` and its inverse (rigid inverses, no general solve)."""
    inv_b = _rigid_inverse(t_b)
    ab = inv_b @ t_a
    return ab, _rigid_inverse(ab)


def _rigid_inverse(t: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = t[:3, :3].T
    out[:3, 3] = -t[:3, :3].T @ t[:3, 3]
    return out


def lazy_assignment(
    costs: np.ndarray, exact: np.ndarray, compute: Callable[[int, int], float]
) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-cost assignment on exact costs, computing only the exact costs it needs.

    Args:
        costs: ``(k, k)`` lower bounds of the costs (exact where ``exact`` is set); updated in place.
        exact: ``(k, k)`` bool, which entries of ``costs`` are exact; updated in place.
        compute: ``(row, col) -> exact cost`` (already clamped like the bounds).
    Returns:
        ``(rows, cols)`` as :func:`scipy.optimize.linear_sum_assignment` gives them.
    """
    while True:
        rows, cols = linear_sum_assignment(costs)
        todo = [(r, c) for r, c in zip(rows, cols, strict=True) if not exact[r, c]]
        if not todo:
            return rows, cols
        for r, c in todo:
            costs[r, c] = compute(int(r), int(c))
            exact[r, c] = True
