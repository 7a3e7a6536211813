"""Furniture components shared by several templates: legs, seats, backs, arms, carcasses.

All coordinates are metres in the assembled frame: Z up, the front faces -Y, the floor is z = 0.
Each function places parts with flush, face-to-face joints and returns their indices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from assembly_sim.datasets.procedural import shapes
from assembly_sim.datasets.procedural.builder import Builder
from assembly_sim.geometry import primitives as prim
from assembly_sim.geometry import solids

LEG_STYLES = ("box", "tapered", "round", "cone", "turned")
# Legs with flat vertical faces all the way down, so stretchers can butt against them.
FLAT_LEG_STYLES = ("box",)


def leg_shape(
    style: str,
    width: float,
    depth: float,
    height: float,
    taper: float = 0.7,
    straight: float = 0.0,
    profile: int = 0,
) -> prim.Mesh:
    """A leg centred at the origin: ``box``, ``tapered`` (narrowing down), ``round``, ``cone``
    (a round leg narrowing down) or ``turned`` (lathe-turned, concave: see
    :func:`~assembly_sim.datasets.procedural.shapes.turned_leg`, ``profile`` picks its profile).

    ``straight`` keeps the top of a tapered leg untapered (for aprons); round legs use ``width`` as diameter.
    """
    if style == "box":
        return prim.box((width, depth, height))
    if style == "tapered":
        return prim.tapered_box((width, depth), height, taper, straight)
    if style == "round":
        return prim.cylinder(width / 2, height, segments=16)
    if style == "cone":
        return prim.cone_frustum(width / 2 * taper, width / 2, height, segments=16)
    if style == "turned":
        return shapes.turned_leg(width / 2, height, profile)
    raise ValueError(f"unknown leg style {style!r}")


def four(
    b: Builder, shape: prim.Mesh, label: str, x: float, y: float, z: float, joins: list[int]
) -> list[int]:
    """Place ``shape`` at ``(+-x, +-y, z)`` (front pair first) and return the four indices."""
    return [b.add(shape, label, at=(sx * x, sy * y, z), joins=joins) for sy in (-1, 1) for sx in (-1, 1)]


# Rounded corners smaller than this (metres) are drawn sharp.
MIN_CORNER = 1e-3


def slab(width: float, depth: float, height: float, corner: float = 0.0, bevel: float = 0.0) -> prim.Mesh:
    """A horizontal slab centred at the origin, with rounded vertical edges when ``corner > 0``
    and its top edges chamfered by ``bevel`` (the underside, where it rests, stays whole).

    A corner under :data:`MIN_CORNER` is left sharp: its arc's segments would be too short for
    a ring that must turn strictly at every vertex.
    """
    if corner < MIN_CORNER:
        corner = 0.0
    if bevel <= 0:
        if corner > 0:
            return prim.rounded_slab((width, depth, height), corner)
        return prim.box((width, depth, height))
    if not bevel < min(height, width / 2, depth / 2):
        raise ValueError(f"bevel {bevel} does not fit a {width} x {depth} x {height} slab")
    if corner > 0:
        ring = prim.rounded_rectangle(width, depth, corner, 6)
        inner = max(corner - bevel, 0.3 * corner)
        top = prim.rounded_rectangle(width - 2 * bevel, depth - 2 * bevel, inner, 6)
    else:
        ring, top = prim.rectangle(width, depth), prim.rectangle(width - 2 * bevel, depth - 2 * bevel)
    return prim.loft([(-height / 2, ring), (height / 2 - bevel, ring), (height / 2, top)])


def board(
    rng: np.random.Generator, width: float, depth: float, height: float, max_corner: float
) -> prim.Mesh:
    """A top or seat board: corners rounded up to ``max_corner``, a bevel on a third of them."""
    corner = rng.uniform(0.0, max_corner)
    bevel = rng.uniform(0.2, 0.4) * height if rng.random() < 0.35 else 0.0
    return slab(width, depth, height, corner, bevel)


@dataclass
class Carcass:
    """Indices and inner space of a cabinet body built by :func:`carcass`.

    The inner space is ``x in [-x_in, x_in]``, ``z in [z_lo, z_hi]``, ``y in [-depth/2, y_back]``
    (``y_back`` is the back panel's front face, or the rear edge when there is no back).
    """

    sides: list[int]
    top: int
    bottom: int
    back: int | None
    base: list[int]
    x_in: float
    z_lo: float
    z_hi: float
    y_back: float
    z_front_lo: float


def carcass(
    b: Builder,
    width: float,
    depth: float,
    height: float,
    t: float,
    back_t: float,
    base: str,
    base_height: float,
    leg_width: float,
    top_overhang: float = 0.0,
    kick_setback: float = 0.0,
) -> Carcass:
    """A cabinet body: two sides, top, bottom, optional back panel and a base.

    Args:
        width, depth, height: outer size (the top may overhang the sides by ``top_overhang`` in x).
        t: panel thickness; ``back_t``: back panel thickness (0 for no back).
        base: ``"floor"`` (sides stand on the floor, bottom between them at the floor),
            ``"plinth"`` (bottom raised by ``base_height`` on a set-back kick board) or
            ``"legs"`` (four legs of ``leg_width`` and ``base_height`` under a full-size bottom).
    """
    w2, d2 = width / 2, depth / 2
    y_back = d2 - back_t
    body_d = y_back + d2
    yc = (y_back - d2) / 2
    top = b.add(prim.box((width + 2 * top_overhang, depth, t)), "top", at=(0, 0, height - t / 2))
    base_parts: list[int] = []
    if base == "legs":
        zb = base_height
        bottom = b.add(prim.box((width, depth, t)), "bottom", at=(0, 0, zb + t / 2))
        leg = prim.box((leg_width, leg_width * 0.93, base_height))
        inset = leg_width * 0.25
        base_parts = four(
            b, leg, "leg", w2 - inset - leg_width / 2, d2 - inset - leg_width / 2, zb / 2, [bottom]
        )
        side_z0 = zb + t
        z_lo, z_front_lo = zb + t, zb
    else:
        zb = base_height if base == "plinth" else 0.0
        side_z0 = 0.0
        bottom = b.add(prim.box((width - 2 * t, body_d, t)), "bottom", at=(0, yc, zb + t / 2))
        z_lo, z_front_lo = zb + t, zb
    side_h = height - t - side_z0
    side = prim.box((t, body_d, side_h))
    sides = [
        b.add(side, "side", at=(sx * (w2 - t / 2), yc, side_z0 + side_h / 2), joins=[top]) for sx in (-1, 1)
    ]
    for s in sides:
        b.join(s, bottom)
    if base == "plinth":
        kick = prim.box((width - 2 * t, t, base_height))
        k = b.add(kick, "plinth", at=(0, -d2 + kick_setback + t / 2, base_height / 2), joins=[bottom, *sides])
        base_parts.append(k)
    back = None
    if back_t > 0:
        back_z0 = side_z0 if base == "legs" else 0.0
        back_h = height - t - back_z0
        back = b.add(
            prim.box((width, back_t, back_h)),
            "back",
            at=(0, d2 - back_t / 2, back_z0 + back_h / 2),
            joins=[top, bottom, *sides],
        )
    return Carcass(sides, top, bottom, back, base_parts, w2 - t, z_lo, height - t, y_back, z_front_lo)


def bins(
    b: Builder,
    rng: np.random.Generator,
    cells: list[tuple[int, float, float, float]],
    n: int,
    size: tuple[float, float, float],
    gap: float,
    tmin: float,
) -> list[int]:
    """Open boxes (baskets) standing in ``n`` of the equal ``cells``, drawn at random.

    ``cells`` lists ``(floor part, x, y, z)``: the part a box stands on, the cell's centre in x
    and y and its floor height; ``size`` is a cell's clear ``(width, depth, height)``. Each box
    keeps ``gap`` from the cell's walls and stands 55-85 % of its height.
    """
    w, d, h = size
    hb = h * rng.uniform(0.55, 0.85)
    shape = solids.open_box(
        (w - 2 * gap, d - 2 * gap, hb),
        max(rng.uniform(0.006, 0.01), tmin / 2),
        max(rng.uniform(0.006, 0.01), tmin),
    )
    chosen = sorted(rng.choice(len(cells), size=min(n, len(cells)), replace=False).tolist())
    return [
        b.add(shape, "bin", at=(cells[k][1], cells[k][2], cells[k][3] + hb / 2), joins=[cells[k][0]])
        for k in chosen
    ]
