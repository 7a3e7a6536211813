"""Closed triangle-mesh primitives for procedural furniture.

Every solid here is a *loft*: convex counter-clockwise rings (seen from +Z) stacked at increasing
heights, joined by side quads and closed by fan-triangulated caps. That one construction gives
boxes, prisms, tapered legs, cylinders, cones, rounded-corner slabs and sheared (tilted) pieces,
all watertight with consistent outward winding and flat, horizontal end caps (so parts can meet
face to face). Other orientations come from :meth:`Mesh.transformed`.

Face counts stay small on purpose: physics decomposes every part with CoACD and the manual
renderer rasterises every face.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

DEFAULT_SEGMENTS = 24


@dataclass(frozen=True, eq=False)
class Mesh:
    """A closed triangle mesh.

    Attributes:
        vertices: ``(V, 3)`` float64 vertex positions.
        faces: ``(F, 3)`` int64 triangles, counter-clockwise seen from outside.
    """

    vertices: np.ndarray
    faces: np.ndarray

    @property
    def bounds(self) -> np.ndarray:
        """``(2, 3)`` axis-aligned bounding box ``[min, max]``."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    def transformed(
        self, rotation: np.ndarray | None = None, translation: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0)
    ) -> Mesh:
        """This mesh rotated by ``rotation`` ``(3, 3)`` about the origin, then translated by ``(3,)``."""
        v = self.vertices if rotation is None else self.vertices @ np.asarray(rotation, dtype=np.float64).T
        return Mesh(v + np.asarray(translation, dtype=np.float64), self.faces)

    def as_tuple(self) -> tuple[np.ndarray, np.ndarray]:
        """``(vertices, faces)``, the form :func:`assembly_sim.assembly.build_assembly` takes."""
        return self.vertices, self.faces


# --------------------------------------------------------------------------- 2D rings


def rectangle(width: float, depth: float, center: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
    """``(4, 2)`` counter-clockwise rectangle of size ``width`` (x) by ``depth`` (y)."""
    _positive(width=width, depth=depth)
    cx, cy = center
    hw, hd = width / 2, depth / 2
    return np.array([[cx - hw, cy - hd], [cx + hw, cy - hd], [cx + hw, cy + hd], [cx - hw, cy + hd]])


def regular_polygon(
    sides: int,
    radius: float | None = None,
    apothem: float | None = None,
    normal_angle: float = 0.0,
    center: Sequence[float] = (0.0, 0.0),
) -> np.ndarray:
    """``(sides, 2)`` counter-clockwise regular polygon.

    Give either the circumradius ``radius`` or the ``apothem`` (centre-to-edge distance). The
    first edge's outward normal points at ``normal_angle`` (radians from +x), so parts can be
    attached flush to chosen facets.
    """
    if sides < 3:
        raise ValueError(f"a polygon needs at least 3 sides, got {sides}")
    if (radius is None) == (apothem is None):
        raise ValueError("give exactly one of radius and apothem")
    half = np.pi / sides
    r = float(radius) if radius is not None else float(apothem) / np.cos(half)
    _positive(radius=r)
    ang = normal_angle - half + 2 * np.pi * np.arange(sides) / sides
    return np.stack([center[0] + r * np.cos(ang), center[1] + r * np.sin(ang)], axis=1)


def circle(
    radius: float, segments: int = DEFAULT_SEGMENTS, center: Sequence[float] = (0.0, 0.0)
) -> np.ndarray:
    """``(segments, 2)`` polygon inscribed in a circle (a vertex at angle 0)."""
    return regular_polygon(segments, radius=radius, normal_angle=np.pi / segments, center=center)


def rounded_rectangle(
    width: float,
    depth: float,
    radius: float,
    corner_segments: int = 6,
    center: Sequence[float] = (0.0, 0.0),
) -> np.ndarray:
    """``(4 * (corner_segments + 1), 2)`` counter-clockwise rectangle with circular-arc corners."""
    _positive(width=width, depth=depth, radius=radius)
    if radius >= min(width, depth) / 2:
        raise ValueError(
            f"corner radius {radius} must be below half the smaller side {min(width, depth) / 2}"
        )
    if corner_segments < 1:
        raise ValueError("corner_segments must be >= 1")
    hw, hd = width / 2 - radius, depth / 2 - radius
    corners = [(hw, -hd, -np.pi / 2), (hw, hd, 0.0), (-hw, hd, np.pi / 2), (-hw, -hd, np.pi)]
    pts = []
    for cx, cy, start in corners:
        ang = start + np.linspace(0.0, np.pi / 2, corner_segments + 1)
        pts.append(np.stack([cx + radius * np.cos(ang), cy + radius * np.sin(ang)], axis=1))
    return np.concatenate(pts) + np.asarray(center, dtype=np.float64)


# --------------------------------------------------------------------------- 3D solids


def loft(sections: Sequence[tuple[float, np.ndarray]]) -> Mesh:
    """A closed solid through horizontal rings.

    Args:
        sections: ``(z, ring)`` pairs with strictly increasing ``z``; every ring is a convex,
            counter-clockwise ``(K, 2)`` polygon with the same ``K`` (vertex k of one ring is
            joined to vertex k of the next).
    Returns:
        A watertight mesh: ``K * len(sections)`` vertices, ``2 K (len(sections) - 1) + 2 (K - 2)`` faces.
    """
    if len(sections) < 2:
        raise ValueError("a loft needs at least two sections")
    zs = np.array([float(z) for z, _ in sections])
    rings = [np.asarray(r, dtype=np.float64) for _, r in sections]
    k = len(rings[0])
    if k < 3 or any(r.shape != (k, 2) for r in rings):
        raise ValueError("every ring must be a (K, 2) array with the same K >= 3")
    if np.any(np.diff(zs) <= 0):
        raise ValueError("section heights must strictly increase")
    for r in rings:
        _check_convex_ccw(r)
    m = len(rings)
    vertices = np.concatenate([np.column_stack([r, np.full(k, z)]) for z, r in zip(zs, rings, strict=True)])
    i = np.arange(k)
    j = (i + 1) % k
    sides = []
    for s in range(m - 1):
        a, b, c, d = s * k + i, s * k + j, (s + 1) * k + j, (s + 1) * k + i
        sides.append(np.stack([a, b, c], axis=1))
        sides.append(np.stack([a, c, d], axis=1))
    fan = np.arange(1, k - 1)
    bottom = np.stack([np.zeros_like(fan), fan + 1, fan], axis=1)
    top = (m - 1) * k + np.stack([np.zeros_like(fan), fan, fan + 1], axis=1)
    faces = np.concatenate([*sides, bottom, top]).astype(np.int64)
    return Mesh(vertices, faces)


def prism(polygon: np.ndarray, z0: float, z1: float, shift: Sequence[float] = (0.0, 0.0)) -> Mesh:
    """Extrude a convex counter-clockwise ``(K, 2)`` polygon from ``z0`` to ``z1``.

    ``shift`` ``(dx, dy)`` moves the top ring relative to the bottom one, giving a sheared
    (tilted) prism whose end caps stay horizontal.
    """
    poly = np.asarray(polygon, dtype=np.float64)
    return loft([(z0, poly), (z1, poly + np.asarray(shift, dtype=np.float64))])


def box(size: Sequence[float], center: Sequence[float] = (0.0, 0.0, 0.0)) -> Mesh:
    """An axis-aligned box of ``size`` ``(sx, sy, sz)`` centred at ``center`` (8 vertices, 12 faces)."""
    sx, sy, sz = (float(s) for s in size)
    _positive(sx=sx, sy=sy, sz=sz)
    cx, cy, cz = center
    return prism(rectangle(sx, sy, (cx, cy)), cz - sz / 2, cz + sz / 2)


def sheared_box(
    size: Sequence[float], shift: Sequence[float], center: Sequence[float] = (0.0, 0.0, 0.0)
) -> Mesh:
    """A box whose top face is moved by ``shift`` ``(dx, dy)`` relative to its bottom face.

    ``center`` is the centre of the solid (midway between the two faces); the side faces are
    parallelograms, the top and bottom faces stay horizontal.
    """
    sx, sy, sz = (float(s) for s in size)
    _positive(sx=sx, sy=sy, sz=sz)
    dx, dy = (float(s) for s in shift)
    cx, cy, cz = center
    return prism(rectangle(sx, sy, (cx - dx / 2, cy - dy / 2)), cz - sz / 2, cz + sz / 2, (dx, dy))


def tapered_box(
    top_size: Sequence[float],
    height: float,
    taper: float,
    straight: float = 0.0,
    center: Sequence[float] = (0.0, 0.0, 0.0),
) -> Mesh:
    """A tapered leg: a ``top_size`` ``(sx, sy)`` rectangle narrowing to ``taper`` times that at the bottom.

    ``straight`` keeps the top part (that height) untapered, so aprons or stretchers can butt
    flush against vertical faces there. ``center`` is the centre of the bounding box.
    """
    sx, sy = (float(s) for s in top_size)
    _positive(sx=sx, sy=sy, height=height, taper=taper)
    if not 0.0 <= straight < height:
        raise ValueError(f"straight section {straight} must be in [0, height={height})")
    cx, cy, cz = center
    z0, z1 = cz - height / 2, cz + height / 2
    top = rectangle(sx, sy, (cx, cy))
    sections = [(z0, rectangle(sx * taper, sy * taper, (cx, cy)))]
    if straight > 0:
        sections.append((z1 - straight, top))
    sections.append((z1, top))
    return loft(sections)


def cylinder(
    radius: float,
    height: float,
    segments: int = DEFAULT_SEGMENTS,
    center: Sequence[float] = (0.0, 0.0, 0.0),
    shift: Sequence[float] = (0.0, 0.0),
) -> Mesh:
    """A Z-axis cylinder (inscribed ``segments``-gon section) centred at ``center``.

    ``shift`` ``(dx, dy)`` moves the top cap relative to the bottom one (a tilted, sheared cylinder).
    """
    _positive(height=height)
    cx, cy, cz = center
    dx, dy = (float(s) for s in shift)
    return prism(
        circle(radius, segments, (cx - dx / 2, cy - dy / 2)), cz - height / 2, cz + height / 2, (dx, dy)
    )


def cone_frustum(
    bottom_radius: float,
    top_radius: float,
    height: float,
    segments: int = DEFAULT_SEGMENTS,
    center: Sequence[float] = (0.0, 0.0, 0.0),
) -> Mesh:
    """A truncated cone along Z (e.g. a turned, tapered leg), centred at its bounding-box centre."""
    _positive(height=height)
    cx, cy, cz = center
    return loft(
        [
            (cz - height / 2, circle(bottom_radius, segments, (cx, cy))),
            (cz + height / 2, circle(top_radius, segments, (cx, cy))),
        ]
    )


def rounded_slab(
    size: Sequence[float],
    radius: float,
    corner_segments: int = 6,
    center: Sequence[float] = (0.0, 0.0, 0.0),
) -> Mesh:
    """A box ``(sx, sy, sz)`` whose vertical edges are rounded with ``radius`` (e.g. a table top)."""
    sx, sy, sz = (float(s) for s in size)
    _positive(sz=sz)
    cx, cy, cz = center
    return prism(rounded_rectangle(sx, sy, radius, corner_segments, (cx, cy)), cz - sz / 2, cz + sz / 2)


# --------------------------------------------------------------------------- transforms


def rotation_z(angle: float) -> np.ndarray:
    """``(3, 3)`` rotation by ``angle`` radians about +Z."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_to_axis(axis: str) -> np.ndarray:
    """``(3, 3)`` rotation taking +Z onto the world axis ``"x"``, ``"y"`` or ``"z"`` (lay a Z solid down)."""
    if axis == "z":
        return np.eye(3)
    if axis == "x":
        return np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    if axis == "y":
        return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    raise ValueError(f"axis must be 'x', 'y' or 'z', got {axis!r}")


# --------------------------------------------------------------------------- helpers


def _positive(**values: float) -> None:
    for name, v in values.items():
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be positive, got {v}")


def _check_convex_ccw(ring: np.ndarray) -> None:
    edges = np.roll(ring, -1, axis=0) - ring
    turn = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    scale = float(np.max(np.abs(ring))) ** 2 + 1e-300
    if np.any(turn <= 1e-12 * scale):
        raise ValueError("rings must be strictly convex and counter-clockwise (seen from +Z)")
