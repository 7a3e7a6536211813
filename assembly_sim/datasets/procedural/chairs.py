"""Chair templates.

Every chair has a seat with its top at ``Hs`` and a back rising ``Hb`` above it at the rear
(+Y); the front faces -Y. Templates differ in what holds the seat up and how the back is made.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from assembly_sim.datasets.procedural import shapes
from assembly_sim.datasets.procedural.builder import Builder, Template, fit_budget, min_thickness
from assembly_sim.datasets.procedural.components import LEG_STYLES, four, leg_shape, slab
from assembly_sim.geometry import primitives as prim
from assembly_sim.geometry import solids

TILT_MAX = np.deg2rad(12.0)
# How often each of LEG_STYLES (box, tapered, round, cone, turned) is drawn for legs under a seat.
LEG_WEIGHTS = (0.2, 0.2, 0.15, 0.15, 0.3)
Range = tuple[float, float]


@dataclass
class Chair:
    """Overall chair dimensions (metres) and the derived thickness and clearance limits."""

    W: float
    D: float
    Hs: float
    Hb: float
    st: float
    tmin: float
    clear: float


def chair_dims(
    rng: np.random.Generator,
    width: Range = (0.40, 0.56),
    depth: Range = (0.38, 0.52),
    seat: Range = (0.42, 0.50),
) -> Chair:
    W, D, Hs = rng.uniform(*width), rng.uniform(*depth), rng.uniform(*seat)
    Hb = rng.uniform(0.32, 0.52)
    tmin = min_thickness(W, D + 0.1, Hs + Hb)
    st = max(rng.uniform(0.03, 0.055), tmin)
    return Chair(W, D, Hs, Hb, st, tmin, tmin)


def add_seat(b: Builder, rng: np.random.Generator, c: Chair, max_corner: float = 0.05) -> tuple[int, float]:
    corner = rng.uniform(0.015, max_corner) if rng.random() < 0.4 else 0.0
    bevel = rng.uniform(0.15, 0.3) * c.st if rng.random() < 0.3 else 0.0
    seat = b.add(slab(c.W, c.D, c.st, corner, bevel), "seat", at=(0, 0, c.Hs - c.st / 2))
    return seat, corner


def add_legs(
    b: Builder, rng: np.random.Generator, c: Chair, seat: int, style: str, corner: float
) -> tuple[list[int], tuple[float, float, float, float]]:
    """Four legs under the seat; returns their indices (front pair first) and ``(lw, ld, x, y)``."""
    lw = max(rng.uniform(0.032, 0.05), 1.3 * c.tmin)
    ld = lw if style in ("round", "cone", "turned") else lw * rng.uniform(0.85, 1.0)
    ld = max(ld, 1.3 * c.tmin)
    inset = max(rng.uniform(0.005, 0.035), 0.4 * corner)
    h = c.Hs - c.st
    shape = leg_shape(style, lw, ld, h, taper=rng.uniform(0.55, 0.8), profile=int(rng.integers(0, 3)))
    x, y = c.W / 2 - inset - lw / 2, c.D / 2 - inset - ld / 2
    b.params.update(leg_style=style)
    return four(b, shape, "leg", x, y, h / 2, [seat]), (lw, ld, x, y)


def add_stretchers(
    b: Builder,
    rng: np.random.Generator,
    c: Chair,
    legs: list[int],
    geom: tuple[float, float, float, float],
    kind: int,
) -> None:
    """``kind`` 2: side stretchers; 3: side + middle cross (H); 4: side + front + back (box)."""
    if kind == 0:
        return
    lw, ld, x, y = geom
    sh = max(rng.uniform(0.018, 0.03), 1.2 * c.tmin)
    sw = min(max(min(lw, ld) * rng.uniform(0.5, 0.75), c.tmin), min(lw, ld))
    z1 = rng.uniform(0.10, 0.20)
    side = prim.box((sw, 2 * y - ld, sh))
    fl, fr, bl, br = legs
    if kind == 3 and rng.random() < 0.5:
        # An H of stretchers in one piece (the cross bar reaches into the side bars).
        cd = max(rng.uniform(0.015, 0.025), c.tmin)
        yc = rng.uniform(-0.1, 0.1) * y
        h_frame = solids.union(
            side.transformed(None, (-x, 0, 0)),
            side.transformed(None, (x, 0, 0)),
            prim.box((2 * x, cd, max(0.85 * sh, c.tmin)), center=(0, yc, 0)),
        )
        b.add(h_frame, "stretcher_frame", at=(0, 0, z1), joins=legs)
        b.params.update(stretchers=kind, stretcher_frame=True)
        return
    sides = [
        b.add(side, "stretcher", at=(sx * x, 0, z1), joins=[f, r]) for sx, f, r in ((-1, fl, bl), (1, fr, br))
    ]
    if kind == 3:
        cd = max(rng.uniform(0.015, 0.025), c.tmin)
        cross = prim.box((2 * x - sw, cd, max(0.85 * sh, c.tmin)))
        b.add(cross, "stretcher", at=(0, rng.uniform(-0.1, 0.1) * y, z1), joins=sides)
    elif kind == 4:
        z2 = z1 + rng.uniform(0.05, 0.09)
        across = prim.box((2 * x - lw, sw, sh))
        b.add(across, "stretcher", at=(0, -y, z2), joins=[fl, fr])
        b.add(across, "stretcher", at=(0, y, z2), joins=[bl, br])
    b.params.update(stretchers=kind)


def add_back(
    b: Builder,
    c: Chair,
    seat: int,
    width: float,
    bt: float,
    y_rear: float,
    tilt: float,
    rng: np.random.Generator | None = None,
    min_side: float = 0.0,
) -> int:
    """A back standing on the seat, its bottom rear edge at ``y_rear``, leaning back by ``tilt``.

    Without ``rng`` a plain board; with it a board, a frame, slats, spindles or a board with a
    hand hole (:func:`~assembly_sim.datasets.procedural.shapes.back_panel`), side borders at
    least ``min_side`` wide.
    """
    y1 = y_rear - bt
    b.params.update(back_tilt_deg=float(np.rad2deg(tilt)))
    style = "panel" if rng is None else str(rng.choice(shapes.BACK_STYLES, p=[0.2, 0.25, 0.25, 0.15, 0.15]))
    if rng is None:
        dy = c.Hb * np.tan(tilt)
        back = prim.sheared_box((width, bt, c.Hb), (0, dy), center=(0, bt / 2 + dy / 2, c.Hb / 2))
    else:
        back = shapes.back_panel(style, rng, width, bt, c.Hb, c.tmin, min_side)
        back = shapes.sheared(back.transformed(None, (0, bt / 2, 0)), (0.0, np.tan(tilt)))
        b.params.update(back=style)
    return b.add(back, "back", at=(0, y1, c.Hs), joins=[seat])


def add_arms(
    b: Builder,
    rng: np.random.Generator,
    c: Chair,
    seat: int,
    backs: tuple[int, int],
    y_back: float,
    xc: float,
    aw: float,
    ha: float,
    rt: float,
    posts: int,
    corner: float,
) -> None:
    """Two armrests at ``x = +-xc`` (width ``aw``) on posts standing on the seat.

    Their rear ends butt against the front face ``y = y_back`` of a vertical back, or of the
    left/right back posts ``backs``.
    """
    pd = max(rng.uniform(0.025, 0.04), c.tmin)
    y_post = -c.D / 2 + max(0.005 + 0.4 * corner, 0.0) + rng.uniform(0.0, 0.02)
    front = y_post - rng.uniform(0.0, 0.04)
    rest = prim.box((aw, y_back - front, rt))
    post = prim.box((aw, pd, ha))
    ys = [y_post + pd / 2]
    if posts == 2:
        ys.append(0.5 * (y_post + y_back))
    if posts == 1 and rng.random() < 0.7:
        # One bent piece: the post reaches into the rest, so the union is one solid.
        arm = solids.union(
            rest.transformed(None, (0, 0.5 * (front + y_back), c.Hs + ha + rt / 2)),
            prim.box((aw, pd, ha + rt / 2), center=(0, ys[0], c.Hs + (ha + rt / 2) / 2)),
        )
        for sx, back in zip((-1, 1), backs, strict=True):
            b.add(arm, "arm", at=(sx * xc, 0, 0), joins=[seat, back])
        b.params.update(arm_posts=posts, arms="one_piece")
        return
    for sx, back in zip((-1, 1), backs, strict=True):
        r = b.add(rest, "armrest", at=(sx * xc, 0.5 * (front + y_back), c.Hs + ha + rt / 2), joins=[back])
        for yp in ys:
            b.add(post, "arm_post", at=(sx * xc, yp, c.Hs + ha / 2), joins=[seat, r])
    b.params.update(arm_posts=posts)


def arm_dims(rng: np.random.Generator, c: Chair) -> tuple[float, float, float]:
    aw = max(rng.uniform(0.04, 0.065), c.tmin)
    ha = rng.uniform(0.17, 0.24)
    rt = max(rng.uniform(0.022, 0.035), c.tmin)
    return aw, ha, rt


def back_thickness(rng: np.random.Generator, c: Chair) -> float:
    return max(rng.uniform(0.02, 0.035), c.tmin)


def four_leg(rng: np.random.Generator, max_parts: int) -> Builder:
    """Seat on four legs (box, tapered, round, cone or turned) with a back; optional cushion."""
    c = chair_dims(rng)
    b = Builder()
    style = str(rng.choice(LEG_STYLES, p=LEG_WEIGHTS))
    cushion = rng.random() < 0.35
    counts = fit_budget(6, {"cushion": int(cushion)}, [("cushion", 0)], max_parts)
    seat, corner = add_seat(b, rng, c)
    add_legs(b, rng, c, seat, style, corner)
    bt, e = back_thickness(rng, c), rng.uniform(0.0, 0.02)
    back_w = c.W - 2 * rng.uniform(0.0, 0.04)
    add_back(b, c, seat, back_w, bt, c.D / 2 - e, rng.uniform(0.0, TILT_MAX), rng)
    if counts["cushion"]:
        m = rng.uniform(0.01, 0.03)
        ch = max(rng.uniform(0.04, 0.07), c.tmin)
        y0, y1 = -c.D / 2 + m, c.D / 2 - e - bt - c.clear
        shape = slab(c.W - 2 * m, y1 - y0, ch, rng.uniform(0.01, 0.025))
        b.add(shape, "cushion", at=(0, 0.5 * (y0 + y1), c.Hs + ch / 2), joins=[seat])
    return b


def stretcher(rng: np.random.Generator, max_parts: int) -> Builder:
    """Four box legs tied by side, H or box stretchers; panel back."""
    c = chair_dims(rng)
    b = Builder()
    kind = int(rng.choice([2, 3, 4]))
    counts = fit_budget(6, {"stretchers": kind}, [("stretchers", 3), ("stretchers", 2)], max_parts)
    seat, corner = add_seat(b, rng, c)
    legs, geom = add_legs(b, rng, c, seat, "box", corner)
    add_stretchers(b, rng, c, legs, geom, counts["stretchers"])
    bt, e = back_thickness(rng, c), rng.uniform(0.0, 0.02)
    add_back(b, c, seat, c.W - 2 * rng.uniform(0.0, 0.03), bt, c.D / 2 - e, rng.uniform(0.0, TILT_MAX), rng)
    return b


def armchair(rng: np.random.Generator, max_parts: int) -> Builder:
    """Four legs, a vertical full-width back and two armrests on posts; optional side stretchers."""
    c = chair_dims(rng, width=(0.48, 0.62))
    b = Builder()
    style = str(rng.choice(LEG_STYLES, p=LEG_WEIGHTS))
    posts = int(rng.choice([1, 2], p=[0.65, 0.35]))
    stretch = 2 if style == "box" and rng.random() < 0.5 else 0
    counts = fit_budget(
        8, {"posts": 2 * posts, "stretchers": stretch}, [("stretchers", 0), ("posts", 2)], max_parts
    )
    aw, ha, rt = arm_dims(rng, c)
    c.Hb = max(c.Hb, ha + rt + 0.08)
    seat, corner = add_seat(b, rng, c, max_corner=0.03)
    legs, geom = add_legs(b, rng, c, seat, style, corner)
    add_stretchers(b, rng, c, legs, geom, counts["stretchers"])
    bt, e = back_thickness(rng, c), rng.uniform(0.0, 0.02)
    back = add_back(b, c, seat, c.W, bt, c.D / 2 - e, 0.0, rng, min_side=aw)
    y_back = c.D / 2 - e - bt
    add_arms(
        b, rng, c, seat, (back, back), y_back, c.W / 2 - aw / 2, aw, ha, rt, counts["posts"] // 2, corner
    )
    return b


def slatted_back(rng: np.random.Generator, max_parts: int) -> Builder:
    """Back of two posts, a top rail and horizontal slats or vertical spindles; optional stretchers, arms."""
    c = chair_dims(rng)
    b = Builder()
    arms = rng.random() < 0.35
    kind = int(rng.choice([0, 2, 4], p=[0.4, 0.3, 0.3]))
    style = "box" if kind else str(rng.choice(LEG_STYLES, p=LEG_WEIGHTS))
    vertical = rng.random() < 0.4
    k = int(rng.integers(3, 8))
    counts = fit_budget(
        8,
        {"slats": k, "stretchers": kind, "arms": 4 * arms},
        [
            ("slats", 5),
            ("stretchers", 2),
            ("slats", 4),
            ("arms", 0),
            ("slats", 3),
            ("stretchers", 0),
            ("slats", 2),
        ],
        max_parts,
    )
    tilt = 0.0 if counts["arms"] else rng.uniform(0.0, TILT_MAX)
    tan = np.tan(tilt)
    pw = max(rng.uniform(0.03, 0.045), c.tmin)
    pd = max(rng.uniform(0.03, 0.045), 1.3 * c.tmin)
    m, e = rng.uniform(0.0, 0.015), rng.uniform(0.0, 0.015)
    rh = max(rng.uniform(0.04, 0.08), c.tmin)
    aw, ha, rt = arm_dims(rng, c)
    if counts["arms"]:
        c.Hb = max(c.Hb, ha + rt + rh + 0.05)
    hp = c.Hb - rh
    seat, corner = add_seat(b, rng, c, max_corner=0.03)
    legs, geom = add_legs(b, rng, c, seat, style, corner)
    add_stretchers(b, rng, c, legs, geom, counts["stretchers"])
    y0 = c.D / 2 - e - pd
    xo = c.W / 2 - m
    # A flat-pack ladder back often comes glued up in one piece: then every piece reaches into
    # its neighbours (posts into the rail, slats into the posts) and they are unioned.
    one_piece = rng.random() < 0.4
    pieces: list[prim.Mesh] = []

    def put(shape: prim.Mesh, label: str, at: tuple[float, float, float], joins: list[int]) -> int:
        if one_piece:
            pieces.append(shape.transformed(None, at))
            return -1
        return b.add(shape, label, at=at, joins=joins)

    reach = rh / 2 if one_piece else 0.0
    hq = hp + reach
    post = prim.sheared_box((pw, pd, hq), (0, hq * tan))
    posts = [
        put(post, "back_post", (sx * (xo - pw / 2), y0 + pd / 2 + hq * tan / 2, c.Hs + hq / 2), [seat])
        for sx in (-1, 1)
    ]
    rail = prim.sheared_box((2 * xo, pd, rh), (0, rh * tan))
    top = put(rail, "top_rail", (0, y0 + hp * tan + pd / 2 + rh * tan / 2, c.Hs + hp + rh / 2), posts)
    xi = xo - pw
    n = counts["slats"]
    if vertical:
        r = min(max(rng.uniform(0.008, 0.014), c.tmin / 2), pd / 2)
        n = max(1, min(n, int((2 * xi - c.clear) // (2 * r + c.clear))))
        spindle = prim.cylinder(r, hq, segments=12, shift=(0, hq * tan))
        for j in range(n):
            x = -xi + (j + 1) * 2 * xi / (n + 1)
            put(spindle, "spindle", (x, y0 + pd / 2 + hq * tan / 2, c.Hs + hq / 2), [seat, top])
    else:
        lo = rng.uniform(0.06, 0.14)
        band = hp - lo - c.clear
        sh = max(rng.uniform(0.03, 0.06), c.tmin)
        n = max(1, min(n, int((band + c.clear) // (c.tmin + c.clear))))
        sh = max(min(sh, (band - (n - 1) * c.clear) / n), c.tmin)
        pitch = (band - sh) / (n - 1) if n > 1 else 0.0
        sd = min(max(pd * rng.uniform(0.5, 0.8), c.tmin), pd)
        slat = prim.sheared_box((2 * xi + (pw if one_piece else 0.0), sd, sh), (0, sh * tan))
        for j in range(n):
            z = lo + j * pitch + sh / 2
            put(slat, "slat", (0, y0 + (pd - sd) / 2 + sd / 2 + z * tan, c.Hs + z), posts)
    if one_piece:
        back = b.add(solids.union(*pieces), "back", joins=[seat])
        posts = [back, back]
    b.params.update(back="spindles" if vertical else "slats", slats=n, one_piece_back=one_piece)
    if counts["arms"]:
        aw = min(max(pw * rng.uniform(0.85, 1.0), c.tmin), pw)
        add_arms(b, rng, c, seat, (posts[0], posts[1]), y0, xo - pw / 2, aw, ha, rt, 1, corner)
    return b


TEMPLATES: dict[str, Template] = {
    "four_leg": Template(four_leg, 6),
    "stretcher": Template(stretcher, 8),
    "armchair": Template(armchair, 10),
    "slatted_back": Template(slatted_back, 10),
}
