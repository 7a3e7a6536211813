"""Interpenetration of posed parts: per part pair, penetration depth and overlap volume fraction.

- Depth: the deepest hull-pair penetration depth of the :mod:`~assembly_sim.physics.proximity`
  query (the shortest translation that separates two hulls, exact, by the separating-axis test
  of :mod:`~assembly_sim.physics.separating_axis`; FCL's EPA is never run: it can abort the
  process and degenerates on touching faces).
- Overlap fraction: the exact intersection volume of the two parts' hulls (each hull pair's
  intersection is a convex polytope: the intersection of both hulls' half-spaces, by
  ``scipy.spatial.HalfspaceIntersection`` from an interior point, the mean of the ends of the
  parts of each hull's edges inside the other, with an LP as fallback; its volume by
  ``ConvexHull``), summed over hull pairs and divided by the smaller part's volume. CoACD hulls
  of one part barely overlap each other, so the sum is the union's volume to within that
  overlap; the fraction is clipped to 1.

A pair interpenetrates when depth > 0.005 or overlap fraction > 0.01 (the shape's diagonal is 1).
Flush contact (touching faces) has depth ~1e-16 and zero volume, so it is not interpenetration.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from assembly_sim.physics.proximity import DEFAULT_MARGIN, Proximity, proximity
from assembly_sim.physics.shape import Hull, PartShape, part_shapes

DEPTH_THRESHOLD = 0.005
OVERLAP_THRESHOLD = 0.01
# Below this depth an overlap is numerical noise of flush contact: its volume is taken as 0.
VOLUME_MIN_DEPTH = 1e-7


@dataclass
class PenetrationResult:
    """Interpenetration of a set of posed parts.

    Attributes:
        pairs: part pairs ``(i, j)``, ``i < j``, that interpenetrate (sorted).
        depth: per overlapping part pair, the penetration depth (> 0 only).
        overlap_fraction: per overlapping part pair, intersection volume / smaller part volume.
        max_depth: largest depth over all pairs (0 when none overlap).
        max_overlap_fraction: largest overlap fraction (0 when none overlap).
    """

    pairs: list[tuple[int, int]]
    depth: dict[tuple[int, int], float] = field(default_factory=dict)
    overlap_fraction: dict[tuple[int, int], float] = field(default_factory=dict)

    @property
    def max_depth(self) -> float:
        """Largest penetration depth (0 when no pair overlaps)."""
        return max(self.depth.values(), default=0.0)

    @property
    def max_overlap_fraction(self) -> float:
        """Largest overlap volume fraction (0 when no pair overlaps)."""
        return max(self.overlap_fraction.values(), default=0.0)

    @property
    def interpenetrating_parts(self) -> list[int]:
        """Parts in at least one interpenetrating pair."""
        return sorted({k for pair in self.pairs for k in pair})

    def depth_matrix(self, n_parts: int) -> np.ndarray:
        """``(N, N)`` symmetric matrix of penetration depths (0 where none)."""
        m = np.zeros((n_parts, n_parts))
        for (i, j), d in self.depth.items():
            m[i, j] = m[j, i] = d
        return m


def _world_equations(eq: np.ndarray, rot: np.ndarray, t: np.ndarray) -> np.ndarray:
    normals = eq[:, :3] @ rot.T
    return np.column_stack([normals, eq[:, 3] - normals @ t])


def _clipped_edge_ends(v: np.ndarray, edges: np.ndarray, halfspaces: np.ndarray) -> np.ndarray:
    """Ends ``(k, 3)`` of the parts of a hull's edges (world vertices ``v``, index pairs ``edges``)
    that lie inside the half-spaces ``[A, b]`` (``A x + b <= 0``) of another hull."""
    p, q = v[edges[:, 0]], v[edges[:, 1]]
    sp = p @ halfspaces[:, :3].T + halfspaces[:, 3]  # (E, m)
    sq = q @ halfspaces[:, :3].T + halfspaces[:, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = sp / (sp - sq)  # where the edge crosses each plane
    enter = np.where((sp > 0) & (sq <= 0), t, 0.0).max(axis=1)
    leave = np.where((sq > 0) & (sp <= 0), t, 1.0).min(axis=1)
    ok = (enter <= leave) & ~np.any((sp > 0) & (sq > 0), axis=1)
    d = q[ok] - p[ok]
    return np.concatenate([p[ok] + enter[ok, None] * d, p[ok] + leave[ok, None] * d])


def _interior_point(halfspaces: np.ndarray, guesses: np.ndarray) -> np.ndarray | None:
    """A point strictly inside ``A x + b <= 0`` (rows ``[A, b]``), or None if the set has no interior."""
    if len(guesses):
        c = guesses.mean(axis=0)
        if np.max(halfspaces[:, :3] @ c + halfspaces[:, 3]) < -1e-9:
            return c
    # Chebyshev centre: maximise r subject to A x + r |a| <= -b.
    norms = np.linalg.norm(halfspaces[:, :3], axis=1)
    a_ub = np.column_stack([halfspaces[:, :3], norms])
    res = linprog(np.r_[0.0, 0.0, 0.0, -1.0], A_ub=a_ub, b_ub=-halfspaces[:, 3],
                  bounds=[(None, None)] * 3 + [(0.0, None)], method="highs")
    if not res.success or res.x[3] < 1e-9:
        return None
    return res.x[:3]


def hull_intersection_volume(
    hull_a: Hull, eq_a: np.ndarray, pose_a: tuple[np.ndarray, np.ndarray],
    hull_b: Hull, eq_b: np.ndarray, pose_b: tuple[np.ndarray, np.ndarray],
    edges_a: np.ndarray, edges_b: np.ndarray,
) -> float | None:
    """Exact volume of the intersection of two posed convex hulls; None when the intersection
    has no interior (the hulls are apart or only touch).

    Args:
        hull_a, hull_b: ``(V (k, 3), F (m, 3))`` in their canonical frames.
        eq_a, eq_b: ``(m, 4)`` half-spaces ``n . x + d <= 0`` of each hull (canonical frame).
        pose_a, pose_b: ``(R (3, 3), t (3,))`` canonical -> world.
        edges_a, edges_b: ``(E, 2)`` vertex index pairs of each hull's edges
            (:attr:`~assembly_sim.physics.separating_axis.HullAxes.edges`).

    The half-space intersection needs a point strictly inside: the mean of the ends of the parts
    of each hull's edges inside the other hull. Those ends include every vertex of the
    intersection (each lies on an edge of one hull), so their mean is inside it whenever it has
    an interior; when that mean is too close to its boundary (a sliver), an LP finds one.
    """
    ha = _world_equations(eq_a, *pose_a)
    hb = _world_equations(eq_b, *pose_b)
    va = hull_a[0] @ pose_a[0].T + pose_a[1]
    vb = hull_b[0] @ pose_b[0].T + pose_b[1]
    halfspaces = np.concatenate([ha, hb])
    ends = np.concatenate([
        _clipped_edge_ends(va, edges_a, hb),
        _clipped_edge_ends(vb, edges_b, ha),
    ])
    if not len(ends):
        return None  # a non-empty intersection has vertices, and they are among the ends
    centre = _interior_point(halfspaces, ends)
    if centre is None:
        return None
    try:
        pts = HalfspaceIntersection(halfspaces, centre).intersections
        return float(ConvexHull(pts).volume)
    except (QhullError, ValueError):
        return 0.0  # flat intersection: no volume


def penetration_from_proximity(
    shapes: list[PartShape],
    prox: Proximity,
    depth_threshold: float = DEPTH_THRESHOLD,
    overlap_threshold: float = OVERLAP_THRESHOLD,
) -> PenetrationResult:
    """:class:`PenetrationResult` from an already computed :class:`Proximity` query."""
    result = PenetrationResult(pairs=[])
    for (i, j), entries in prox.hull_pairs.items():
        overlapping = [(a, b, -d) for a, b, d in entries if d < 0.0]
        if not overlapping:
            continue
        depth, volume = 0.0, 0.0
        pose_i = (prox.rotations[i], prox.translations[i])
        pose_j = (prox.rotations[j], prox.translations[j])
        for a, b, dep in overlapping:
            depth = max(depth, dep)
            if dep <= VOLUME_MIN_DEPTH:
                continue
            vol = hull_intersection_volume(
                shapes[i].hulls[a], shapes[i].equations(a), pose_i,
                shapes[j].hulls[b], shapes[j].equations(b), pose_j,
                shapes[i].axes(a).edges, shapes[j].axes(b).edges,
            )
            volume += vol or 0.0  # None: no interior point found although the depth is > 0
        fraction = min(1.0, volume / min(shapes[i].volume, shapes[j].volume))
        result.depth[(i, j)] = depth
        result.overlap_fraction[(i, j)] = fraction
        if depth > depth_threshold or fraction > overlap_threshold:
            result.pairs.append((i, j))
    result.pairs.sort()
    return result


def interpenetration(
    hulls_per_part: list[list[Hull]],
    poses: np.ndarray,
    indices: list[int] | np.ndarray | None = None,
    depth_threshold: float = DEPTH_THRESHOLD,
    overlap_threshold: float = OVERLAP_THRESHOLD,
) -> PenetrationResult:
    """Penetration depth and overlap fraction of every pair of the posed parts.

    Args:
        hulls_per_part: per part its convex hulls in the canonical frame.
        poses: ``(N, 7)`` world poses (wxyz).
        indices: parts to check (default all), e.g. those placed so far.
    """
    shapes = part_shapes(hulls_per_part)
    prox = proximity(shapes, poses, indices, margin=DEFAULT_MARGIN)
    return penetration_from_proximity(shapes, prox, depth_threshold, overlap_threshold)
