"""Geometric queries on one part surface, with libigl's trees built once per surface.

The judge's :class:`~assembly_sim.physics.surface.PartSurface` answers distances and inside
tests by building libigl's trees on every call; the refinement asks the same surface thousands
of times, so :func:`queries` keeps the trees (an AABB tree for distances and rays, a fast
winding-number tree for inside tests), memoised per process by the surface's content hash.
The answers are the judge's: the same winding-number rule (exact for small meshes, the fast
approximation otherwise), the same ``|w| > 0.5`` inside test.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from assembly_sim.physics.surface import EXACT_WINDING_FACES, PartSurface

_MEMO_SIZE = 512


class SurfaceQueries:
    """Cached libigl trees of one surface (canonical frame).

    Attributes:
        surface: the surface.
        face_normals: ``(F, 3)`` its unit outward face normals.
    """

    def __init__(self, surface: PartSurface) -> None:
        import igl

        self.surface = surface
        self.face_normals = surface.face_normals()
        self._aabb = igl.AABB()
        self._aabb.init(surface.vertices, surface.faces)
        self._wn = None
        if len(surface.faces) > EXACT_WINDING_FACES:  # the judge's choice, for the same answers
            self._wn = igl.FastWindingNumberBVH()
            self._wn.init(surface.vertices, surface.faces)

    def closest(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Distance ``(Q,)``, nearest face ``(Q,)`` and nearest surface point ``(Q, 3)`` of ``q``."""
        s = self.surface
        d2, face, closest = self._aabb.squared_distance(s.vertices, s.faces, np.ascontiguousarray(q))
        return np.sqrt(np.maximum(d2, 0.0)), np.asarray(face, dtype=np.int64), np.asarray(closest)

    def ray_exit(self, origins: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """``(Q,)`` distance from each origin along the unit ``direction`` ``(3,)`` to the surface
        (inf: it meets none)."""
        if not len(origins):
            return np.zeros(0)
        s = self.surface
        dirs = np.ascontiguousarray(np.broadcast_to(direction, origins.shape))
        face, dist, _ = self._aabb.intersect_ray_first(
            s.vertices, s.faces, np.ascontiguousarray(origins), dirs)
        return np.where(np.asarray(face) >= 0, np.asarray(dist), np.inf)

    def inside(self, q: np.ndarray) -> np.ndarray:
        """``(Q,)`` bool: strictly inside the surface (``|w| > 0.5``)."""
        if self._wn is None:
            return self.surface.inside(q)
        return np.abs(self._wn.winding_number(np.ascontiguousarray(q))) > 0.5


_MEMO: OrderedDict[str, SurfaceQueries] = OrderedDict()


def queries(surface: PartSurface) -> SurfaceQueries:
    """The (memoised, per process) :class:`SurfaceQueries` of ``surface``."""
    found = _MEMO.get(surface.key)
    if found is None:
        found = _MEMO[surface.key] = SurfaceQueries(surface)
        if len(_MEMO) > _MEMO_SIZE:
            _MEMO.popitem(last=False)
    else:
        _MEMO.move_to_end(surface.key)
    return found
