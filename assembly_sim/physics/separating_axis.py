"""Exact penetration depth of two overlapping convex hulls by the separating-axis test, without EPA.

The penetration depth of convex polytopes A and B (the shortest translation that separates them)
is the distance from the origin to the boundary of their Minkowski difference A - B, reached on a
face of A - B. Every face of A - B has as its normal either a face normal of A, a face normal of
B, or the cross product of an edge of A and an edge of B; and along any unit axis ``u`` the
overlap of the two projected intervals is an upper bound of the depth (moving B by that overlap
along ``u`` separates the two). So the smallest interval overlap over the face normals of both
hulls and the edge-edge cross products is the exact depth, and a non-positive overlap along one
of them means the hulls are apart (the separating-axis theorem).

Edge pairs are pruned on the Gauss map (D. Gregorius, "The Separating Axis Test between Convex
Polyhedra", GDC 2013): an edge pair spans a face of A - B only when the arcs of their two face
normals cross on the unit sphere. The test is loosened by a small tolerance, so it can only keep
extra axes (each still an upper bound), never drop a face of A - B: the answer stays exact and
the cost is about the number of edges of the two hulls, not its product, in axes projected.

This replaces FCL's signed distance (GJK + EPA), whose EPA can abort the whole process
(``validateNearestFeatureOfPolytopeBeingEdge``, fcl issues #390/#445) on nearly flush contact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

# Two adjacent hull triangles whose normals agree this well are one face: their edge is no edge.
_COPLANAR_COS = 1.0 - 1e-12
# Slack of the Gauss-map arc crossing test (products of unit-scale dot products).
_ARC_TOL = 1e-10
# Below this overlap along the face normals the pair is flush: that overlap is returned as is (the
# exact depth lies between 0 and it), sparing the edge axes for the most common case, resting parts.
FLUSH = 1e-12
# Edge pairs whose cross product is shorter than this (relative) are parallel: they span no face.
_PARALLEL = 1e-12


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of ``(n, 3)`` arrays (``np.cross`` costs ten times more on small arrays)."""
    return np.stack([
        a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
        a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
        a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
    ], axis=1)


@dataclass(frozen=True)
class HullAxes:
    """The candidate separating axes of one convex hull (canonical frame, or posed by :meth:`turned`).

    Attributes:
        face_normals: ``(F, 3)`` unit face normals, one per distinct face plane (opposite faces
            both kept: they cost little and keep the code free of sign conventions).
        edge_normals: ``(E, 2, 3)`` the outward unit normals ``(n1, n2)`` of the two faces meeting
            at each real edge (one between non-coplanar faces).
        edge_dirs: ``(E, 3)`` ``n2 x n1``, along each edge.
        edges: ``(E, 2)`` the vertex indices of each edge's ends (rows of the hull's vertices).
    """

    face_normals: np.ndarray
    edge_normals: np.ndarray
    edge_dirs: np.ndarray
    edges: np.ndarray

    def turned(self, rot: np.ndarray) -> HullAxes:
        """These axes rotated by ``rot`` ``(3, 3)`` (canonical -> world)."""
        rt = rot.T
        return HullAxes(self.face_normals @ rt, self.edge_normals @ rt, self.edge_dirs @ rt, self.edges)


def hull_axes(vertices: np.ndarray) -> HullAxes:
    """:class:`HullAxes` of the convex hull of ``vertices`` ``(k, 3)``."""
    v = np.asarray(vertices, dtype=np.float64)
    try:
        hull = ConvexHull(v)
    except QhullError:
        hull = ConvexHull(v, qhull_options="QJ")
    normals = hull.equations[:, :3] / np.linalg.norm(hull.equations[:, :3], axis=1, keepdims=True)
    # Triangles of one merged qhull facet share its plane: keep one normal per plane.
    _, first = np.unique(np.round(normals, 12), axis=0, return_index=True)
    faces = normals[np.sort(first)]
    # neighbors[f, k] is the triangle across the edge opposite vertex k of triangle f.
    own = np.repeat(np.arange(len(normals)), 3)
    opposite = np.tile(np.arange(3), len(normals))
    other = hull.neighbors.ravel()
    once = own < other
    n1, n2 = normals[own[once]], normals[other[once]]
    real = np.einsum("ij,ij->i", n1, n2) < _COPLANAR_COS
    tri, k = own[once][real], opposite[once][real]
    ends = np.stack([hull.simplices[tri, (k + 1) % 3], hull.simplices[tri, (k + 2) % 3]], axis=1)
    n1, n2 = n1[real], n2[real]
    return HullAxes(faces, np.stack([n1, n2], axis=1), _cross(n2, n1), ends.astype(np.int64))


def _edge_axes(a: HullAxes, b: HullAxes) -> np.ndarray:
    """Unit normals ``(K, 3)`` of the faces of A - B spanned by an edge of A and an edge of B
    (both posed in the same frame)."""
    if not len(a.edge_dirs) or not len(b.edge_dirs):
        return np.zeros((0, 3))
    na1, na2 = a.edge_normals[:, 0], a.edge_normals[:, 1]
    # B's Gauss map is mirrored in A - B: its arcs run between -n1 and -n2, with (-n2) x (-n1) = n2 x n1.
    nb1, nb2 = -b.edge_normals[:, 0], -b.edge_normals[:, 1]
    cba = nb1 @ a.edge_dirs.T  # (Eb, Ea)
    dba = nb2 @ a.edge_dirs.T
    adc = b.edge_dirs @ na1.T
    bdc = b.edge_dirs @ na2.T
    crossing = (cba * dba < _ARC_TOL) & (adc * bdc < _ARC_TOL) & (cba * bdc > -_ARC_TOL)
    jb, ia = np.nonzero(crossing)
    da, db = a.edge_dirs[ia], b.edge_dirs[jb]
    axes = _cross(da, db)
    length = np.sqrt(np.einsum("ij,ij->i", axes, axes))
    scale = np.sqrt(np.einsum("ij,ij->i", da, da) * np.einsum("ij,ij->i", db, db))
    keep = length > _PARALLEL * scale
    return axes[keep] / length[keep, None]


def _min_overlap(va: np.ndarray, vb: np.ndarray, axes: np.ndarray) -> float:
    """Smallest overlap of the projections of two point sets on the unit ``axes`` ``(K, 3)``."""
    if not len(axes):
        return np.inf
    pa, pb = va @ axes.T, vb @ axes.T
    return float(np.minimum(pa.max(axis=0) - pb.min(axis=0), pb.max(axis=0) - pa.min(axis=0)).min())


def penetration_depth(va: np.ndarray, axes_a: HullAxes, vb: np.ndarray, axes_b: HullAxes) -> float:
    """Penetration depth of two posed convex hulls (0 when a separating axis exists; within
    :data:`FLUSH` of the exact depth when that is below :data:`FLUSH`, exact otherwise).

    Args:
        va, vb: ``(k, 3)`` world vertices of each hull.
        axes_a, axes_b: each hull's :class:`HullAxes`, posed like its vertices (:meth:`HullAxes.turned`).
    """
    faces = _min_overlap(va, vb, np.concatenate([axes_a.face_normals, axes_b.face_normals]))
    if faces <= FLUSH:  # a face plane separates them, or they rest on each other
        return max(0.0, faces)
    return float(max(0.0, min(faces, _min_overlap(va, vb, _edge_axes(axes_a, axes_b)))))
