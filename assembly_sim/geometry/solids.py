"""Concave closed solids: extruded profiles with holes, planar sweeps (bent tubes) and booleans.

Real furniture parts are rarely convex: side frames, slatted panels, panels with holes, drawer
boxes, bent tubes, curved shells. :mod:`~assembly_sim.geometry.primitives` lofts convex rings;
this module adds the shapes that need more:

- :func:`extrude` / :func:`profile`: a polygon with holes (any simple polygons, convex or not)
  extruded into a prism with flat, parallel faces; drawn in one of the world planes, so a side
  frame is drawn in its side view (``"yz"``) and a slatted back in its front view (``"xz"``).
- :func:`sweep`: a ring swept along a planar path whose corners :func:`fillet` rounds: bent
  tubes and flat bars. Rings with flat sides (rectangles, rounded rectangles) keep flat faces on
  the straight stretches, where other parts meet them face to face.
- :func:`union`, :func:`difference` (manifold3d, exact in double precision): anything else,
  e.g. :func:`open_box` (a drawer box or tray) or a panel minus its holes.

Every result is a closed, consistently outward-wound :class:`~assembly_sim.geometry.primitives.Mesh`
whose vertices are exactly where the inputs put them (flush contacts stay flush).
"""

from __future__ import annotations

from collections.abc import Sequence

import manifold3d
import numpy as np

from assembly_sim.geometry.primitives import Mesh, box

# Local (u, v, w) -> world axes for a profile drawn in a world plane and extruded along w.
# Columns are the images of u, v and w; each is a proper rotation (determinant +1).
_PLANES = {
    "xy": np.eye(3),
    "xz": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
    "yz": np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
}


def plane_rotation(plane: str) -> np.ndarray:
    """``(3, 3)`` rotation taking a profile's local ``(u, v, w)`` to the world for ``plane``.

    ``"xy"``: u = x, v = y, w = z (a plan view); ``"xz"``: u = x, v = z, w = -y (a front view);
    ``"yz"``: u = y, v = z, w = x (a side view).
    """
    if plane not in _PLANES:
        raise ValueError(f"plane must be one of {', '.join(_PLANES)}, got {plane!r}")
    return _PLANES[plane]


def signed_area(ring: np.ndarray) -> float:
    """Signed area of a 2D polygon ``(K, 2)``: positive when counter-clockwise."""
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def extrude(outline: np.ndarray, holes: Sequence[np.ndarray] = (), z0: float = 0.0, z1: float = 1.0) -> Mesh:
    """A prism: the polygon ``outline`` ``(K, 2)`` less ``holes`` (each ``(K_h, 2)``), from ``z0`` to ``z1``.

    The polygons must be simple, the holes inside the outline and apart from it and from each
    other; their orientation does not matter. The caps are triangulated with manifold3d.
    """
    if not z1 > z0:
        raise ValueError(f"extrusion needs z1 > z0, got {z0}, {z1}")
    rings = [_oriented(outline, ccw=True)] + [_oriented(h, ccw=False) for h in holes]
    pts = np.concatenate(rings)
    n = len(pts)
    tri = np.asarray(manifold3d.triangulate(rings), dtype=np.int64)
    if len(tri) != n - 2 + 2 * len(holes):
        raise ValueError("the outline and holes do not form a valid polygon with holes")
    vertices = np.concatenate(
        [np.column_stack([pts, np.full(n, z0)]), np.column_stack([pts, np.full(n, z1)])]
    )
    walls = []
    start = 0
    for r in rings:
        i = start + np.arange(len(r))
        j = start + (np.arange(len(r)) + 1) % len(r)
        walls += [np.stack([i, j, j + n], axis=1), np.stack([i, j + n, i + n], axis=1)]
        start += len(r)
    faces = np.concatenate([tri + n, tri[:, ::-1], *walls])
    return Mesh(vertices, faces)


def profile(
    outline: np.ndarray,
    thickness: float,
    plane: str,
    holes: Sequence[np.ndarray] = (),
    offset: float = 0.0,
) -> Mesh:
    """A flat part drawn in ``plane`` (see :func:`plane_rotation`), ``thickness`` thick.

    The outline's 2D coordinates are the plane's world coordinates (``"yz"``: ``(y, z)``); the
    part spans ``offset +- thickness / 2`` along the third axis.
    """
    _positive(thickness=thickness)
    mesh = extrude(outline, holes, -thickness / 2, thickness / 2)
    rot = plane_rotation(plane)
    return mesh.transformed(rot, rot[:, 2] * offset * (1 if plane != "xz" else -1))


def rectangle_ring(u0: float, v0: float, u1: float, v1: float) -> np.ndarray:
    """``(4, 2)`` counter-clockwise rectangle with corners ``(u0, v0)`` and ``(u1, v1)``."""
    if not (u1 > u0 and v1 > v0):
        raise ValueError(f"empty rectangle ({u0}, {v0}) - ({u1}, {v1})")
    return np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]], dtype=np.float64)


def fillet(points: np.ndarray, radius: float | Sequence[float], segments: int = 4) -> np.ndarray:
    """The 2D polyline ``points`` ``(N, 2)`` with each interior corner rounded by a circular arc.

    ``radius`` (one value, or one per interior corner) is the arc's radius; an arc never uses
    more than half of either neighbouring segment. Straight corners are kept as they are.
    """
    pts = np.asarray(points, dtype=np.float64)
    radii = np.broadcast_to(np.asarray(radius, dtype=np.float64), (max(len(pts) - 2, 0),))
    out = [pts[0]]
    for k in range(1, len(pts) - 1):
        a, p, c = pts[k - 1], pts[k], pts[k + 1]
        d0, d1 = p - a, c - p
        l0, l1 = np.linalg.norm(d0), np.linalg.norm(d1)
        d0, d1 = d0 / l0, d1 / l1
        turn = np.arccos(np.clip(np.dot(d0, d1), -1.0, 1.0))
        if turn < 1e-9 or radii[k - 1] <= 0:
            out.append(p)
            continue
        back = min(radii[k - 1] * np.tan(turn / 2), l0 / 2, l1 / 2)
        r = back / np.tan(turn / 2)
        start = p - d0 * back
        side = np.sign(d0[0] * d1[1] - d0[1] * d1[0])
        normal = side * np.array([-d0[1], d0[0]])
        centre = start + normal * r
        a0 = np.arctan2(*(start - centre)[::-1])
        for t in np.linspace(0.0, turn, segments + 1):
            ang = a0 + side * t
            out.append(centre + r * np.array([np.cos(ang), np.sin(ang)]))
    out.append(pts[-1])
    out = np.array(out)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(out, axis=0), axis=1) > 1e-12])
    return out[keep]


def sweep(path: np.ndarray, ring: np.ndarray, plane: str, offset: float = 0.0) -> Mesh:
    """A ring swept along a planar path: a bent tube or bar, open ends capped flat.

    Args:
        path: ``(N, 2)`` centre line in ``plane``'s coordinates (see :func:`profile`), e.g. from
            :func:`fillet`; consecutive points distinct.
        ring: ``(K, 2)`` convex cross-section: first coordinate across the path within the
            plane (to the left of the direction of travel), second along the plane's normal.
            Its sides stay flat along straight stretches; corners are mitred.
        offset: position of the path's plane along the plane's normal axis.
    """
    path = np.asarray(path, dtype=np.float64)
    ring = _oriented(np.asarray(ring, dtype=np.float64), ccw=True)
    if len(path) < 2 or np.any(np.linalg.norm(np.diff(path, axis=0), axis=1) <= 0):
        raise ValueError("a sweep path needs at least two distinct consecutive points")
    seg = np.diff(path, axis=0)
    seg /= np.linalg.norm(seg, axis=1, keepdims=True)
    tangents = np.concatenate([seg[:1], seg[:-1] + seg[1:], seg[-1:]])
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    left = np.stack([-tangents[:, 1], tangents[:, 0]], axis=1)
    # Mitre: across-path offsets grow by 1 / cos(half the turn), so straight stretches keep their width.
    seg_left = np.stack([-seg[:, 1], seg[:, 0]], axis=1)
    cos_half = np.ones(len(path))
    cos_half[1:-1] = np.einsum("ij,ij->i", left[1:-1], seg_left[1:])
    if np.any(cos_half < 0.2):
        raise ValueError("a sweep path turns too sharply at a vertex (fillet its corners)")
    k, m = len(ring), len(path)
    across = path[:, None, :] + (ring[None, :, 0, None] / cos_half[:, None, None]) * left[:, None, :]
    v = np.concatenate([across.reshape(-1, 2), np.repeat(ring[None, :, 1], m, axis=0).reshape(-1, 1)], axis=1)
    i = np.arange(k)
    j = (i + 1) % k
    sides = []
    for s in range(m - 1):
        a, b, c, d = s * k + i, s * k + j, (s + 1) * k + j, (s + 1) * k + i
        sides += [np.stack([a, c, b], axis=1), np.stack([a, d, c], axis=1)]
    fan = np.arange(1, k - 1)
    first = np.stack([np.zeros_like(fan), fan, fan + 1], axis=1)
    last = (m - 1) * k + np.stack([np.zeros_like(fan), fan + 1, fan], axis=1)
    faces = np.concatenate([*sides, first, last]).astype(np.int64)
    if _signed_volume(v, faces) < 0:
        faces = faces[:, ::-1].copy()
    rot = plane_rotation(plane)
    sign = -1.0 if plane == "xz" else 1.0
    return Mesh(v, faces).transformed(rot, rot[:, 2] * offset * sign)


def union(*meshes: Mesh) -> Mesh:
    """The union of closed meshes as one closed mesh (they should overlap, not merely touch)."""
    if not meshes:
        raise ValueError("union of nothing")
    return _from_manifold(
        manifold3d.Manifold.batch_boolean([_to_manifold(m) for m in meshes], manifold3d.OpType.Add)
    )


def difference(mesh: Mesh, *cutters: Mesh) -> Mesh:
    """``mesh`` less the union of ``cutters``, as one closed mesh."""
    result = _to_manifold(mesh)
    if cutters:
        result = manifold3d.Manifold.batch_boolean(
            [result, *(_to_manifold(c) for c in cutters)], manifold3d.OpType.Subtract
        )
    return _from_manifold(result)


def open_box(size: Sequence[float], wall: float, bottom: float | None = None) -> Mesh:
    """A box ``(sx, sy, sz)`` centred at the origin, hollowed out from the top: a drawer box or tray.

    ``wall`` is the side walls' thickness, ``bottom`` the floor's (default ``wall``).
    """
    sx, sy, sz = (float(s) for s in size)
    bottom = wall if bottom is None else bottom
    _positive(wall=wall, bottom=bottom)
    if not (2 * wall < min(sx, sy) and bottom < sz):
        raise ValueError(f"walls {wall} / bottom {bottom} leave no inside in a {sx} x {sy} x {sz} box")
    inner = box((sx - 2 * wall, sy - 2 * wall, sz), center=(0.0, 0.0, bottom))
    return difference(box((sx, sy, sz)), inner)


def convexity(mesh: Mesh) -> float:
    """Volume of ``mesh`` over the volume of its convex hull (1 for a convex solid)."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(mesh.vertices)
    return _signed_volume(mesh.vertices, mesh.faces) / float(hull.volume)


# --------------------------------------------------------------------------- helpers


def _oriented(ring: np.ndarray, ccw: bool) -> np.ndarray:
    ring = np.asarray(ring, dtype=np.float64)
    if ring.ndim != 2 or ring.shape[1] != 2 or len(ring) < 3:
        raise ValueError("a polygon must be a (K, 2) array with K >= 3")
    area = signed_area(ring)
    if area == 0 or not np.isfinite(area):
        raise ValueError("a polygon must enclose some area")
    return ring if (area > 0) == ccw else ring[::-1].copy()


def _signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    t = vertices[faces]
    return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6.0)


def _to_manifold(mesh: Mesh) -> manifold3d.Manifold:
    m = manifold3d.Manifold(
        manifold3d.Mesh64(
            vert_properties=np.ascontiguousarray(mesh.vertices, dtype=np.float64),
            tri_verts=np.ascontiguousarray(mesh.faces, dtype=np.uint32),
        )
    )
    if m.status() != manifold3d.Error.NoError:
        raise ValueError(f"not a closed mesh: {m.status()}")
    return m


def _from_manifold(m: manifold3d.Manifold) -> Mesh:
    out = m.to_mesh64()
    v = np.asarray(out.vert_properties, dtype=np.float64)[:, :3].copy()
    f = np.asarray(out.tri_verts, dtype=np.int64).copy()
    if len(f) == 0:
        raise ValueError("the boolean result is empty")
    return Mesh(v, f)


def _positive(**values: float) -> None:
    for name, v in values.items():
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be positive, got {v}")
