"""Which hulls of which parts are near each other, and how near: the query behind both the
interpenetration check and the contact graph.

Broadphase: one ``fcl.Box`` per part (its canonical bounding box, grown by the query margin,
posed in the world, i.e. an oriented box) in an ``fcl.DynamicAABBTreeCollisionManager``; its
self-collision query yields the part pairs whose grown boxes overlap (box-box is FCL's dedicated
box test, no GJK). Midphase: world AABBs of the hulls of such a pair, grown by the margin.
Narrowphase: the unsigned distance of each remaining hull pair, ``fcl.distance`` with
``enable_signed_distance=False`` on ``fcl.Convex`` (libccd GJK; it returns -1 for overlapping
hulls). The penetration depth of an overlapping pair comes from
:func:`~assembly_sim.physics.separating_axis.penetration_depth` (exact: the smallest interval
overlap over both hulls' face normals and their edge-edge axes).

FCL is never asked for a signed distance: its EPA (run on overlapping pairs) aborts the whole
process on nearly flush faces (``std::logic_error`` from
``validateNearestFeatureOfPolytopeBeingEdge``, fcl issues #390/#445; python-fcl cannot pick the
other GJK solver) and returned degenerate depths on flush contact (-0.18 for a shelf plank
resting on an apron). The unsigned query runs GJK only: ``ccdGJKDist2`` returns -1 as soon as
GJK finds the origin inside the Minkowski difference, before any EPA.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import fcl
import numpy as np

from assembly_sim import pose as P
from assembly_sim.physics.separating_axis import HullAxes, penetration_depth
from assembly_sim.physics.shape import PartShape

if TYPE_CHECKING:
    from assembly_sim.physics.surface import PartSurface

DEFAULT_MARGIN = 0.005


@dataclass
class Proximity:
    """Result of :func:`proximity`.

    Attributes:
        indices: the parts that took part in the query (sorted).
        margin: hull pairs farther apart than this were not measured.
        rotations: ``(N, 3, 3)`` world rotation per part (all parts).
        translations: ``(N, 3)`` world translation per part.
        lowest_z: ``(N,)`` lowest world z of each part's hulls (NaN for parts not queried).
        hull_pairs: per part pair ``(i, j)``, ``i < j``, the hull pairs within ``margin``:
            ``[(hull of i, hull of j, signed distance), ...]`` (negative: minus the penetration
            depth; 0 for hulls that GJK finds touching but no axis finds overlapping).
    """

    indices: list[int]
    margin: float
    rotations: np.ndarray
    translations: np.ndarray
    lowest_z: np.ndarray
    hull_pairs: dict[tuple[int, int], list[tuple[int, int, float]]] = field(default_factory=dict)

    def min_distance(self, i: int, j: int) -> float:
        """Smallest signed hull distance between parts ``i`` and ``j`` (inf when beyond the margin)."""
        key = (i, j) if i < j else (j, i)
        entries = self.hull_pairs.get(key)
        return min(d for _, _, d in entries) if entries else float("inf")


def _world_vertices(shape: PartShape, rot: np.ndarray, t: np.ndarray) -> np.ndarray:
    return shape.stacked @ rot.T + t


def _hull_boxes(shape: PartShape, world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.minimum.reduceat(world, shape.starts, axis=0), np.maximum.reduceat(world, shape.starts, axis=0)


def _hull_rows(shape: PartShape, k: int) -> slice:
    return slice(int(shape.starts[k]), int(shape.starts[k]) + len(shape.hulls[k][0]))


def candidate_part_pairs(
    shapes: list[PartShape] | list[PartSurface],
    rotations: np.ndarray,
    translations: np.ndarray,
    indices: list[int],
    margin: float,
) -> list[tuple[int, int]]:
    """Part pairs ``(i, j)``, ``i < j``, whose oriented bounding boxes grown by ``margin`` overlap.

    ``shapes``: per part anything with its canonical box corners ``lo``, ``hi`` ``(3,)`` (hull
    shapes, or the surfaces the judge queries).
    """
    if len(indices) < 2:
        return []
    objects, owner = [], {}
    for i in indices:
        s = shapes[i]
        box = fcl.Box(*(s.hi - s.lo + 2.0 * margin))
        owner[id(box)] = i
        centre = rotations[i] @ (0.5 * (s.lo + s.hi)) + translations[i]
        objects.append(fcl.CollisionObject(box, fcl.Transform(rotations[i], centre)))
    manager = fcl.DynamicAABBTreeCollisionManager()
    manager.registerObjects(objects)
    manager.setup()
    request = fcl.CollisionRequest(num_max_contacts=1, enable_contact=True)
    found: list[tuple[int, int]] = []

    def on_pair(o1: fcl.CollisionObject, o2: fcl.CollisionObject, out: list) -> bool:
        result = fcl.CollisionResult()
        if fcl.collide(o1, o2, request, result) and result.contacts:
            # The callback's objects are fresh wrappers; the contact names the geometries we made.
            a, b = owner[id(result.contacts[0].o1)], owner[id(result.contacts[0].o2)]
            out.append((min(a, b), max(a, b)))
        return False

    manager.collide(found, on_pair)
    return sorted(set(found))


def proximity(
    shapes: list[PartShape],
    poses: np.ndarray,
    indices: list[int] | np.ndarray | None = None,
    margin: float = DEFAULT_MARGIN,
) -> Proximity:
    """Signed distances of all hull pairs of different parts that are within ``margin``.

    Distances of apart hulls come from FCL's GJK, depths of overlapping ones from the
    separating-axis test; FCL's EPA is never run, so no pose can abort the process.

    Args:
        shapes: per part collision shape (:func:`assembly_sim.physics.shape.part_shapes`).
        poses: ``(N, 7)`` world poses (wxyz).
        indices: the parts to consider (default all), e.g. the parts placed so far.
        margin: distance up to which hull pairs are measured.
    """
    poses = np.asarray(poses, dtype=np.float64)
    n = len(shapes)
    idx = sorted(int(i) for i in (range(n) if indices is None else indices))
    rotations = P.quat_to_matrix(poses[:, 3:])
    translations = poses[:, :3].copy()
    lowest = np.full(n, np.nan)
    world: dict[int, np.ndarray] = {}
    boxes: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for i in idx:
        world[i] = _world_vertices(shapes[i], rotations[i], translations[i])
        boxes[i] = _hull_boxes(shapes[i], world[i])
        lowest[i] = boxes[i][0][:, 2].min()
    result = Proximity(idx, margin, rotations, translations, lowest)
    # Unsigned on purpose: a signed request runs EPA on overlapping pairs (see the module docstring).
    request = fcl.DistanceRequest(enable_nearest_points=False, enable_signed_distance=False)
    objects: dict[int, list[fcl.CollisionObject]] = {}
    posed_axes: dict[tuple[int, int], HullAxes] = {}

    def axes(i: int, k: int) -> HullAxes:
        if (i, k) not in posed_axes:
            posed_axes[(i, k)] = shapes[i].axes(k).turned(rotations[i])
        return posed_axes[(i, k)]

    def objs(i: int) -> list[fcl.CollisionObject]:
        if i not in objects:
            tf = fcl.Transform(rotations[i], translations[i])
            objects[i] = [fcl.CollisionObject(g, tf) for g in shapes[i].geoms]
        return objects[i]

    for i, j in candidate_part_pairs(shapes, rotations, translations, idx, margin):
        lo_i, hi_i = boxes[i]
        lo_j, hi_j = boxes[j]
        near = np.all((lo_i[:, None] - margin <= hi_j[None]) & (lo_j[None] - margin <= hi_i[:, None]), axis=2)
        entries = []
        for a, b in zip(*np.nonzero(near), strict=True):
            a, b = int(a), int(b)
            d = float(fcl.distance(objs(i)[a], objs(j)[b], request, fcl.DistanceResult()))
            if d < 0.0:  # GJK found them overlapping (or touching within its tolerance)
                va, vb = world[i][_hull_rows(shapes[i], a)], world[j][_hull_rows(shapes[j], b)]
                d = -penetration_depth(va, axes(i, a), vb, axes(j, b))
            if d <= margin:
                entries.append((a, b, d))
        if entries:
            result.hull_pairs[(i, j)] = entries
    return result
