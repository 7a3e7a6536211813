"""Concave furniture parts: frames, slatted panels, shaped ends, bent tubes, shells, turned legs.

Real products are made of these (IKEA's benches, desks and shelves: welded or bent side frames,
slatted seats, panels with cut-outs, drawer boxes). Each function returns a closed
:class:`~assembly_sim.geometry.primitives.Mesh` (or the 2D outline and holes of a flat part) in
the coordinates the caller gives, so a template can place it with flush face contacts.

Flat parts are drawn as 2D outlines in the plane of their largest face (``u, v``: see
:func:`assembly_sim.geometry.solids.plane_rotation`) and extruded with
:func:`~assembly_sim.geometry.solids.profile`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from assembly_sim.geometry import primitives as prim
from assembly_sim.geometry import solids

Band = tuple[float, float]


def ladder(
    u0: float,
    u1: float,
    stiles: float | tuple[float, float],
    tops: tuple[float, float],
    rails: Sequence[Band],
    v0: float = 0.0,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Outline and holes of a frame: two stiles joined by rails, as one flat part.

    The stiles span ``[u0, u0 + sl]`` and ``[u1 - sr, u1]`` from ``v0`` up to ``tops``
    ``(left, right)``; each rail is a band ``(v_lo, v_hi)`` between them (within both stiles).
    Below the lowest rail the stiles stand free (legs), above the highest they rise free (posts);
    between rails the frame is open. This is a chair or bench side frame (legs and rails), a
    ladder shelf end, a slatted back (posts and slats) or a slatted seat (battens and slats).
    """
    sl, sr = (stiles, stiles) if np.isscalar(stiles) else stiles
    hl, hr = tops
    a, b = u0 + sl, u1 - sr
    rails = sorted(rails)
    if not rails or not (u0 < a < b < u1):
        raise ValueError("a ladder needs at least one rail and stiles narrower than half its width")
    lo, hi = rails[0][0], rails[-1][1]
    if lo < v0 - 1e-12 or hi > min(hl, hr) + 1e-12 or any(r0 >= r1 for r0, r1 in rails):
        raise ValueError(f"rails {rails} must lie within the stiles ({v0} to {min(hl, hr)})")
    pts = [(u0, v0)]
    if lo > v0:
        pts += [(a, v0), (a, lo), (b, lo), (b, v0)]
    pts += [(u1, v0), (u1, hr)]
    if hi < hr:
        pts += [(b, hr), (b, hi)]
    if hi < hl:
        pts += [(a, hi), (a, hl)]
    pts += [(u0, hl)]
    holes = [
        solids.rectangle_ring(a, r0[1], b, r1[0])
        for r0, r1 in zip(rails[:-1], rails[1:], strict=True)
        if r1[0] > r0[1]
    ]
    return clean(np.array(pts, dtype=np.float64)), holes


def slatted_board(
    length: float,
    depth: float,
    slats: int,
    gap: float,
    thickness: float,
    battens: Sequence[float],
    batten_width: float,
    batten_height: float,
    batten_depth: float | None = None,
) -> prim.Mesh:
    """A slatted seat or shelf as one part: ``slats`` slats along x on battens across them beneath.

    The slats (``length`` long, ``thickness`` thick, ``gap`` apart) fill ``depth`` in y centred on
    ``y = 0`` with their top face on ``z = 0``; the battens (``batten_width`` in x, centred at the
    ``battens`` x positions, ``batten_depth`` long in y, default ``depth``) hang ``batten_height``
    below the slats' underside, so the part's lowest face is ``z = -(thickness + batten_height)``.
    """
    w = (depth - (slats - 1) * gap) / slats
    if w <= 0 or slats < 1:
        raise ValueError(f"{slats} slats with gap {gap} do not fit in depth {depth}")
    bd = depth if batten_depth is None else batten_depth
    parts = [
        prim.box((length, w, thickness), center=(0.0, -depth / 2 + w / 2 + k * (w + gap), -thickness / 2))
        for k in range(slats)
    ]
    # Battens reach halfway into the slats, so the union is one solid (not boxes that merely touch).
    zb = -thickness - batten_height
    size = (batten_width, bd, batten_height + thickness / 2)
    parts += [prim.box(size, center=(x, 0.0, zb + size[2] / 2)) for x in battens]
    return solids.union(*parts)


def arch_end(depth: float, height: float, notch: float, rise: float, segments: int = 10) -> np.ndarray:
    """Outline (in ``(u, v)``) of a slab end ``[-depth/2, depth/2] x [0, height]`` standing on two feet.

    A half-elliptic arch ``notch`` wide and ``rise`` high is cut out of its bottom edge.
    """
    if not (0 < notch < depth and 0 < rise < height):
        raise ValueError("the arch must fit inside the slab end")
    t = np.linspace(np.pi, 0.0, segments + 1)
    arch = np.stack([notch / 2 * np.cos(t), rise * np.sin(t)], axis=1)
    pts = [[-depth / 2, 0.0], *arch, [depth / 2, 0.0], [depth / 2, height], [-depth / 2, height]]
    return clean(np.array(pts, dtype=np.float64))


def a_frame(
    bottom: float, top: float, height: float, leg: float, bar: Band, top_band: float
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Outline and hole of an A-shaped trestle end in ``(u, v)``, symmetric about ``u = 0``.

    Two legs ``leg`` wide (measured horizontally) splay from ``top`` wide at ``height`` to
    ``bottom`` wide on the floor; a cross bar fills ``bar`` ``(v_lo, v_hi)`` between them and the
    top ``top_band`` is solid (the top rests on it).
    """
    slope = (bottom - top) / 2 / height

    def inner(v: float) -> float:
        return bottom / 2 - leg - slope * v

    if inner(height) <= 0 or not (0 < bar[0] < bar[1] < height - top_band):
        raise ValueError("the A-frame's legs, bar and top do not fit")
    outline = np.array(
        [
            [-bottom / 2, 0.0],
            [-inner(0.0), 0.0],
            [-inner(bar[0]), bar[0]],
            [inner(bar[0]), bar[0]],
            [inner(0.0), 0.0],
            [bottom / 2, 0.0],
            [top / 2, height],
            [-top / 2, height],
        ]
    )
    v1 = height - top_band
    hole = np.array([[-inner(bar[1]), bar[1]], [inner(bar[1]), bar[1]], [inner(v1), v1], [-inner(v1), v1]])
    return outline, [hole]


def x_frame(foot: float, top: float, height: float, bar: float) -> np.ndarray:
    """Outline of an X of two bars ``bar`` wide (horizontally), feet at ``u = +-foot``, tops at ``+-top``.

    The feet are cut flat on ``v = 0`` and the tops on ``v = height``.
    """
    h = bar / 2
    # Bar 1 runs from (-foot, 0) up to (top, height), bar 2 mirrors it; edges as point pairs.
    l1 = ((-foot - h, 0.0), (top - h, height))
    r1 = ((-foot + h, 0.0), (top + h, height))
    l2 = ((foot - h, 0.0), (-top - h, height))
    r2 = ((foot + h, 0.0), (-top + h, height))
    if foot - h <= -foot + h or top - h <= -top + h:
        raise ValueError("the X's bars are too wide for its feet and tops")
    pts = [
        l1[0],
        r1[0],
        _cross(r1, l2),
        l2[0],
        r2[0],
        _cross(r2, r1),
        r1[1],
        l1[1],
        _cross(l1, r2),
        r2[1],
        l2[1],
        _cross(l2, l1),
    ]
    return np.array(pts, dtype=np.float64)


def bent_tube(
    path: np.ndarray,
    width: float,
    depth: float,
    plane: str,
    radius: float,
    corner: float = 0.3,
    offset: float = 0.0,
    segments: int = 5,
) -> prim.Mesh:
    """A bent rectangular tube (rounded corners ``corner`` times its smaller side) along ``path``.

    ``path`` ``(N, 2)`` is the centre line with sharp corners, rounded here with bend ``radius``
    (measured on the centre line; at least ``width / 2`` larger than zero). ``width`` is the
    tube's size across the path within ``plane``, ``depth`` along the plane's normal.
    """
    if radius <= width / 2:
        raise ValueError(f"bend radius {radius} must exceed half the tube width {width / 2}")
    r = corner * min(width, depth)
    ring = prim.rounded_rectangle(width, depth, r, 2) if r > 0 else prim.rectangle(width, depth)
    return solids.sweep(solids.fillet(path, radius, segments), ring, plane, offset)


def bar_handle(length: float, standoff: float, bar: float, vertical: bool = False) -> prim.Mesh:
    """A U-shaped bar handle on two square mounting pads ending on ``y = 0``; the grip is at ``y < 0``.

    ``length`` is its extent between the feet's outer faces (along x, or z when ``vertical``),
    ``standoff`` how far it stands out (to -y), ``bar`` the square bar's side. The pads (2.4 bars
    square, 0.4 bars thick) give the handle a real face contact with the door or front it is on.
    Centred on the origin along its length.
    """
    if not (length > 3 * bar and standoff > 1.5 * bar):
        raise ValueError("a bar handle needs length > 3 bars and standoff > 1.5 bars")
    c = length / 2 - bar / 2
    s = standoff - bar / 2
    p, pt = 2.4 * bar, 0.4 * bar
    if vertical:
        path = np.array([[0.0, -c], [-s, -c], [-s, c], [0.0, c]])
        u = bent_tube(path, bar, bar, "yz", 0.75 * bar, 0.25, segments=3)
        pads = [prim.box((p, pt, p), center=(0.0, -pt / 2, z)) for z in (-c, c)]
    else:
        path = np.array([[-c, 0.0], [-c, -s], [c, -s], [c, 0.0]])
        u = bent_tube(path, bar, bar, "xy", 0.75 * bar, 0.25, segments=3)
        pads = [prim.box((p, pt, p), center=(x, -pt / 2, 0.0)) for x in (-c, c)]
    return solids.union(u, *pads)


def turned_leg(radius: float, height: float, style: int, segments: int = 16) -> prim.Mesh:
    """A lathe-turned leg ``height`` tall, at most ``radius`` thick, with flat ends (centred).

    ``style`` 0: a baluster (a bulb low down, a neck, a collar under the top); 1: beads and
    coves (rings along a slender shaft); 2: a spindle swelling in the middle and tapering to
    both ends with a collar at the top. All are concave (the silhouette curves inwards).
    """
    profiles = {
        0: (
            [0.0, 0.04, 0.1, 0.2, 0.32, 0.5, 0.72, 0.8, 0.86, 0.9, 1.0],
            [0.55, 0.55, 0.45, 0.8, 0.7, 0.42, 0.5, 0.45, 0.95, 1.0, 1.0],
        ),
        1: (
            [0.0, 0.06, 0.1, 0.16, 0.3, 0.36, 0.42, 0.62, 0.68, 0.74, 0.88, 0.92, 1.0],
            [0.6, 0.6, 0.4, 0.4, 0.42, 0.85, 0.42, 0.45, 0.85, 0.45, 0.5, 1.0, 1.0],
        ),
        2: ([0.0, 0.08, 0.45, 0.8, 0.86, 0.9, 1.0], [0.5, 0.45, 0.85, 0.5, 0.5, 1.0, 1.0]),
    }
    zs, rs = profiles[style % len(profiles)]
    return prim.loft(
        [((z - 0.5) * height, prim.circle(r * radius, segments)) for z, r in zip(zs, rs, strict=True)]
    )


def star_base(
    arms: int,
    reach: float,
    arm_width: float,
    height: float,
    hub: float,
    angle: float,
    arm_height: float | None = None,
) -> prim.Mesh:
    """A one-piece star base standing on ``z = 0``: a hub of apothem ``hub`` and ``height`` and
    ``arms`` arms (``arm_width`` wide, ``arm_height`` tall, default ``height``) reaching ``reach``
    from the centre, the first at ``angle``."""
    ah = height if arm_height is None else arm_height
    hub_ring = prim.regular_polygon(2 * arms, apothem=hub, normal_angle=angle)
    parts = [prim.prism(hub_ring, 0.0, height)]
    length = reach - 0.5 * hub
    for k in range(arms):
        th = angle + 2 * np.pi * k / arms
        arm = prim.box((length, arm_width, ah)).transformed(prim.rotation_z(th))
        r = reach - length / 2
        parts.append(arm.transformed(None, (np.cos(th) * r, np.sin(th) * r, ah / 2)))
    return solids.union(*parts)


def shell(path: np.ndarray, thickness: float, width: float, radius: float, plane: str = "yz") -> prim.Mesh:
    """A curved shell: a board ``thickness`` thick and ``width`` wide bent along ``path`` (e.g. a
    chair's seat curving up into its back), its corners rounded with bend ``radius``."""
    ring = prim.rounded_rectangle(thickness, width, 0.45 * thickness, 2)
    return solids.sweep(solids.fillet(path, radius, 8), ring, plane)


BACK_STYLES = ("panel", "frame", "slats", "spindles", "cutout")


def back_panel(
    style: str,
    rng: np.random.Generator,
    width: float,
    thickness: float,
    height: float,
    tmin: float,
    min_side: float = 0.0,
) -> prim.Mesh:
    """A chair back ``width`` x ``thickness`` x ``height`` standing on ``z = 0``, centred in x and y.

    ``style``: ``panel`` (a plain board), ``frame`` (a border around an opening), ``slats``
    (two stiles and horizontal slats), ``spindles`` (top and bottom rails and vertical bars) or
    ``cutout`` (a board with a hand hole near its top). Every bar is at least ``tmin`` wide and
    the side borders at least ``min_side`` (where arms butt against the back).
    """
    w2 = width / 2
    side = max(rng.uniform(0.12, 0.2) * width, tmin, min_side)
    if style == "panel" or side >= 0.4 * width:
        return prim.box((width, thickness, height), center=(0.0, 0.0, height / 2))
    outline = solids.rectangle_ring(-w2, 0.0, w2, height)
    rail = max(rng.uniform(0.1, 0.2) * height, tmin)
    if style == "frame":
        holes = [solids.rectangle_ring(-w2 + side, rail, w2 - side, height - rail)]
    elif style == "slats":
        k = int(rng.integers(2, 5))
        sh = max(rng.uniform(0.08, 0.14) * height, tmin)
        lo = rng.uniform(0.15, 0.35) * height
        pitch = (height - lo - sh) / (k - 1)
        rails = [(lo + j * pitch, lo + j * pitch + sh) for j in range(k - 1)] + [(height - sh, height)]
        outline, holes = ladder(-w2, w2, side, (height, height), rails)
    elif style == "spindles":
        k = int(rng.integers(3, 7))
        bar = max(rng.uniform(0.02, 0.035), tmin)
        open_w = 2 * (w2 - side)
        k = max(1, min(k, int((open_w - bar) // (2 * bar))))
        gap = (open_w - k * bar) / (k + 1)
        holes = [
            solids.rectangle_ring(
                -w2 + side + j * (gap + bar), rail, -w2 + side + j * (gap + bar) + gap, height - rail
            )
            for j in range(k + 1)
        ]
    elif style == "cutout":
        hw, hh = rng.uniform(0.3, 0.5) * width, max(rng.uniform(0.08, 0.14) * height, tmin)
        zc = height - rail - hh / 2
        slot = prim.rounded_rectangle(hw, hh, 0.49 * hh, 4, center=(0.0, zc))
        holes = [slot]
    else:
        raise ValueError(f"unknown back style {style!r}")
    return solids.profile(outline, thickness, "xz", holes)


def recessed_panel(width: float, thickness: float, height: float, border: float, depth: float) -> prim.Mesh:
    """A door or drawer front ``width`` x ``thickness`` x ``height`` (centred) whose front face
    (-y) has a recessed field inside a ``border`` wide frame, ``depth`` deep (a shaker door)."""
    if not (0 < depth < thickness and 0 < 2 * border < min(width, height)):
        raise ValueError("the recess must fit inside the panel")
    cut = prim.box((width - 2 * border, 2 * depth, height - 2 * border), center=(0.0, -thickness / 2, 0.0))
    return solids.difference(prim.box((width, thickness, height)), cut)


def sheared(mesh: prim.Mesh, shift: tuple[float, float]) -> prim.Mesh:
    """``mesh`` sheared so that each point moves by ``shift`` ``(dx, dy)`` per unit of height.

    Horizontal faces stay horizontal (a leaning back still stands flat on the seat).
    """
    v = mesh.vertices.copy()
    v[:, 0] += shift[0] * v[:, 2]
    v[:, 1] += shift[1] * v[:, 2]
    return prim.Mesh(v, mesh.faces)


def clean(poly: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """``poly`` without repeated vertices and without vertices in the middle of a straight edge."""
    pts = [p for k, p in enumerate(poly) if np.linalg.norm(p - poly[k - 1]) > tol]
    out = []
    n = len(pts)
    for k in range(n):
        a, p, c = pts[k - 1], pts[k], pts[(k + 1) % n]
        cross = (p[0] - a[0]) * (c[1] - p[1]) - (p[1] - a[1]) * (c[0] - p[0])
        if abs(cross) > tol:
            out.append(p)
    return np.array(out, dtype=np.float64)


def _cross(e: tuple, f: tuple) -> tuple[float, float]:
    """Intersection point of the lines through edges ``e`` and ``f`` (point pairs)."""
    p, r = np.asarray(e[0]), np.subtract(e[1], e[0])
    q, s = np.asarray(f[0]), np.subtract(f[1], f[0])
    t = ((q[0] - p[0]) * s[1] - (q[1] - p[1]) * s[0]) / (r[0] * s[1] - r[1] * s[0])
    x = p + t * r
    return float(x[0]), float(x[1])
