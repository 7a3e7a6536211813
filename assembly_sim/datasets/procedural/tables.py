"""Table templates.

Every table has a top of thickness ``tt`` whose upper face is at height ``H``; templates differ in
what carries it (legs and aprons, trestles, a pedestal, slab ends) and in its shape (rectangular,
rounded corners, planks, round).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from assembly_sim.datasets.procedural import shapes
from assembly_sim.datasets.procedural.builder import Builder, Template, fit_budget, min_thickness
from assembly_sim.datasets.procedural.components import four, leg_shape, slab
from assembly_sim.geometry import primitives as prim
from assembly_sim.geometry import solids


@dataclass
class Table:
    """Overall table dimensions (metres) and the derived thickness and clearance limits."""

    W: float
    D: float
    H: float
    tt: float
    tmin: float
    clear: float


def table_dims(
    rng: np.random.Generator,
    width: tuple[float, float] = (0.8, 1.6),
    depth_ratio: tuple[float, float] = (0.5, 0.8),
    height: tuple[float, float] = (0.45, 0.78),
    round_top: bool = False,
) -> Table:
    W = rng.uniform(*width)
    D = W if round_top else float(np.clip(W * rng.uniform(*depth_ratio), 0.45, 1.0))
    H = rng.uniform(*height)
    tmin = min_thickness(W, D, H)
    return Table(W, D, H, max(rng.uniform(0.025, 0.045), tmin), tmin, tmin)


def add_top(
    b: Builder, rng: np.random.Generator, c: Table, style: str, max_corner: float
) -> tuple[int, float]:
    corner = rng.uniform(0.03, max_corner) if style == "rounded" else 0.0
    bevel = rng.uniform(0.2, 0.4) * c.tt if rng.random() < 0.35 else 0.0
    return b.add(slab(c.W, c.D, c.tt, corner, bevel), "top", at=(0, 0, c.H - c.tt / 2)), corner


def _planks(b: Builder, c: Table, k: int) -> list[int]:
    """A top of ``k`` equal planks running front to back, each butting against the next."""
    w = c.W / k
    plank = prim.box((w, c.D, c.tt))
    idx: list[int] = []
    for j in range(k):
        idx.append(b.add(plank, "plank", at=(-c.W / 2 + (j + 0.5) * w, 0, c.H - c.tt / 2), joins=idx[-1:]))
    return idx


def _aprons(
    b: Builder,
    c: Table,
    legs: list[int],
    x: float,
    y: float,
    lw: float,
    ld: float,
    at: float,
    ai: float,
    ah: float,
) -> list[int]:
    """Four aprons between the legs, under the top, inset ``ai`` from the legs' outer faces."""
    fl, fr, bl, br = legs
    z = c.H - c.tt - ah / 2
    across = prim.box((2 * x - lw, at, ah))
    along = prim.box((at, 2 * y - ld, ah))
    yo, xo = y + ld / 2 - ai - at / 2, x + lw / 2 - ai - at / 2
    return [
        b.add(across, "apron", at=(0, -yo, z), joins=[fl, fr]),
        b.add(across, "apron", at=(0, yo, z), joins=[bl, br]),
        b.add(along, "apron", at=(-xo, 0, z), joins=[fl, bl]),
        b.add(along, "apron", at=(xo, 0, z), joins=[fr, br]),
    ]


def _leg_frames(
    b: Builder,
    c: Table,
    leg: prim.Mesh,
    x: float,
    y: float,
    ld: float,
    bars: list[prim.Mesh],
) -> list[int]:
    """Two side frames at ``x = +-x``, each a front and a back leg (``y = +-y``) joined by ``bars``
    (drawn for the right frame, relative to its legs' axis) into one part, as tables come.

    The bars reach into the legs, so each frame is one solid; the left frame is the right one
    turned about z (the same part). Returns ``[fl, fr, bl, br]``: each leg's frame.
    """
    h = c.H - c.tt
    shape = solids.union(leg.transformed(None, (0, -y, h / 2)), leg.transformed(None, (0, y, h / 2)), *bars)
    right = b.add(shape, "leg_frame", at=(x, 0, 0))
    left = b.add(shape, "leg_frame", at=(-x, 0, 0), rotation=prim.rotation_z(np.pi))
    b.params.update(leg_frames=True)
    return [left, right, left, right]


def _apron_dims(rng: np.random.Generator, c: Table) -> tuple[float, float, float]:
    at = max(rng.uniform(0.018, 0.03), c.tmin)
    return at, rng.uniform(0.0, 0.01), rng.uniform(0.06, 0.12)


def apron(rng: np.random.Generator, max_parts: int) -> Builder:
    """Four legs (box or tapered below the aprons) joined by aprons; board, rounded or plank top."""
    c = table_dims(rng)
    b = Builder()
    style = str(rng.choice(["box", "tapered"]))
    top_style = str(rng.choice(["box", "rounded", "planks"], p=[0.4, 0.25, 0.35]))
    at, ai, ah = _apron_dims(rng, c)
    lw = max(rng.uniform(0.045, 0.075), at + ai + c.clear, 1.3 * c.tmin)
    max_corner = min(0.15, 0.3 * c.D)
    ov = max(rng.uniform(0.02, 0.08), 0.4 * max_corner if top_style == "rounded" else 0.0)
    k = min(int(rng.integers(4, 10)), int(c.W // (ov + lw + c.clear)))
    if top_style == "planks" and k < 3:
        top_style = "box"
    want = k if top_style == "planks" else 1
    counts = fit_budget(8, {"top": want}, [("top", v) for v in range(want - 1, 0, -1)], max_parts)
    if counts["top"] < 2:
        top_style = "box" if top_style == "planks" else top_style
    if top_style == "planks":
        tops = _planks(b, c, counts["top"])
    else:
        tops = [add_top(b, rng, c, top_style, max_corner)[0]]
    h = c.H - c.tt
    straight = ah + rng.uniform(0.01, 0.03)
    leg = leg_shape(style, lw, lw, h, taper=rng.uniform(0.55, 0.8), straight=straight)
    x, y = c.W / 2 - ov - lw / 2, c.D / 2 - ov - lw / 2
    build = rng.random()
    if build < 0.25:
        # A welded base: the legs and all four aprons in one piece (each apron reaches into the legs).
        yo, xo = y + lw / 2 - ai - at / 2, x + lw / 2 - ai - at / 2
        pieces = [leg.transformed(None, (sx * x, sy * y, h / 2)) for sx in (-1, 1) for sy in (-1, 1)]
        pieces += [prim.box((2 * x, at, ah), center=(0, sy * yo, h - ah / 2)) for sy in (-1, 1)]
        pieces += [prim.box((at, 2 * y, ah), center=(sx * xo, 0, h - ah / 2)) for sx in (-1, 1)]
        parts = [b.add(solids.union(*pieces), "base")]
        b.params.update(base="welded")
    elif build < 0.8:
        side = prim.box((at, 2 * y, ah), center=(lw / 2 - ai - at / 2, 0, h - ah / 2))
        fl, fr, bl, br = _leg_frames(b, c, leg, x, y, lw, [side])
        across = prim.box((2 * x - lw, at, ah))
        yo = y + lw / 2 - ai - at / 2
        parts = [fl, fr] + [
            b.add(across, "apron", at=(0, sy * yo, h - ah / 2), joins=[fl, fr]) for sy in (-1, 1)
        ]
    else:
        legs = four(b, leg, "leg", x, y, h / 2, [])
        parts = legs + _aprons(b, c, legs, x, y, lw, lw, at, ai, ah)
    for p in parts:
        b.join_flush(p, tops)
    b.params.update(leg_style=style, top=top_style, planks=counts["top"] if top_style == "planks" else 0)
    return b


def lower_shelf(rng: np.random.Generator, max_parts: int) -> Builder:
    """Four box legs, side stretchers near the floor carrying a board or slatted shelf; optional aprons."""
    c = table_dims(rng, height=(0.45, 0.76))
    b = Builder()
    aprons = rng.random() < 0.65
    top_style = str(
        rng.choice(["box", "rounded", "planks"], p=[0.4, 0.25, 0.35])
        if aprons
        else rng.choice(["box", "rounded"])
    )
    slats = rng.random() < 0.5
    at, ai, ah = _apron_dims(rng, c)
    lw = max(rng.uniform(0.045, 0.075), at + ai + c.clear, 1.3 * c.tmin)
    ld = lw * rng.uniform(0.85, 1.0)
    ld = max(ld, at + ai + c.clear)
    max_corner = min(0.12, 0.3 * c.D)
    ov = max(rng.uniform(0.02, 0.08), 0.4 * max_corner if top_style == "rounded" else 0.0)
    k = min(int(rng.integers(3, 8)), int(c.W // (ov + lw + c.clear)))
    if top_style == "planks" and k < 3:
        top_style = "box"
    x, y = c.W / 2 - ov - lw / 2, c.D / 2 - ov - ld / 2
    shelf_y = 2 * (y - ld / 2 - c.clear)
    k2 = min(int(rng.integers(3, 7)), int((shelf_y + c.clear) // (c.tmin + c.clear)))
    counts = fit_budget(
        6,
        {
            "top": k if top_style == "planks" else 1,
            "aprons": 4 * aprons,
            "shelf": k2 if slats and k2 >= 2 else 1,
        },
        [("shelf", 3), ("top", 4), ("shelf", 1), ("top", 1), ("aprons", 0)],
        max_parts,
    )
    if counts["top"] < 2:
        top_style = "box" if top_style == "planks" else top_style
    tops = (
        _planks(b, c, counts["top"])
        if top_style == "planks"
        else [add_top(b, rng, c, top_style, max_corner)[0]]
    )
    h = c.H - c.tt
    sw = min(max(lw * rng.uniform(0.5, 0.8), c.tmin), lw)
    sh = max(rng.uniform(0.02, 0.035), c.tmin)
    zs = max(rng.uniform(0.1, 0.22) * h, 0.06)
    if rng.random() < 0.7:
        # Legs, side stretcher (and side apron) welded or glued into two side frames.
        bars = [prim.box((sw, 2 * y, sh), center=(0, 0, zs))]
        if counts["aprons"]:
            bars.append(prim.box((at, 2 * y, ah), center=(lw / 2 - ai - at / 2, 0, h - ah / 2)))
        legs = _leg_frames(b, c, prim.box((lw, ld, h)), x, y, ld, bars)
        parts = legs[:2]
        if counts["aprons"]:
            across = prim.box((2 * x - lw, at, ah))
            yo = y + ld / 2 - ai - at / 2
            parts += [b.add(across, "apron", at=(0, sy * yo, h - ah / 2), joins=legs[:2]) for sy in (-1, 1)]
        rails = legs[:2]
    else:
        legs = four(b, prim.box((lw, ld, h)), "leg", x, y, h / 2, [])
        parts = list(legs)
        if counts["aprons"]:
            parts += _aprons(b, c, legs, x, y, lw, ld, at, ai, ah)
        rail = prim.box((sw, 2 * y - ld, sh))
        fl, fr, bl, br = legs
        rails = [
            b.add(rail, "stretcher", at=(sx * x, 0, zs), joins=[f, r])
            for sx, f, r in ((-1, fl, bl), (1, fr, br))
        ]
    for p in parts:
        b.join_flush(p, tops)
    st = max(rng.uniform(0.018, 0.03), c.tmin)
    n = counts["shelf"]
    if n > 1 and rng.random() < 0.7:
        # The slats joined by battens underneath (between the rails): one concave part.
        bw, g = max(rng.uniform(0.02, 0.03), c.tmin), max(rng.uniform(0.01, 0.02), c.clear)
        xb = x - sw / 2 - g - bw / 2
        shelf = shapes.slatted_board(
            2 * x + lw, shelf_y, n, c.clear, st, [-xb, xb], bw, rng.uniform(0.02, 0.035)
        )
        b.add(shelf, "shelf", at=(0, 0, zs + sh / 2 + st), joins=rails)
        b.params.update(top=top_style, aprons=bool(counts["aprons"]), shelf_slats=n, shelf="one_piece")
        return b
    depth = (shelf_y - (n - 1) * c.clear) / n
    board = prim.box((2 * x + lw, depth, st))
    for j in range(n):
        yj = -shelf_y / 2 + depth / 2 + j * (depth + c.clear)
        b.add(board, "shelf", at=(0, yj, zs + sh / 2 + st / 2), joins=rails)
    b.params.update(top=top_style, aprons=bool(counts["aprons"]), shelf_slats=n)
    return b


def trestle(rng: np.random.Generator, max_parts: int) -> Builder:
    """Two trestle ends (foot, upright, optional bearer) joined by one or two stretchers."""
    c = table_dims(rng, width=(1.0, 1.8), depth_ratio=(0.45, 0.65), height=(0.62, 0.78))
    b = Builder()
    bearers = rng.random() < 0.6
    second = rng.random() < 0.4
    counts = fit_budget(
        6, {"bearers": 2 * bearers, "second": int(second)}, [("second", 0), ("bearers", 0)], max_parts
    )
    top, _ = add_top(b, rng, c, str(rng.choice(["box", "rounded"])), min(0.15, 0.3 * c.D))
    fw = max(rng.uniform(0.05, 0.09), c.tmin)
    fh = max(rng.uniform(0.04, 0.07), c.tmin)
    lf = c.D * rng.uniform(0.75, 0.95)
    xf = c.W / 2 - rng.uniform(0.1, 0.22) * c.W
    uw = min(max(rng.uniform(0.6, 1.0) * fw, c.tmin), fw)
    ud = rng.uniform(0.08, 0.2)
    bh = max(rng.uniform(0.04, 0.06), c.tmin) if counts["bearers"] else 0.0
    uh = c.H - c.tt - fh - bh
    foot = prim.box((fw, lf, fh))
    upright = prim.box((uw, ud, uh))
    bearer = prim.box((fw, c.D * rng.uniform(0.6, 0.85), bh)) if counts["bearers"] else None
    ups = []
    one_piece = rng.random() < 0.75
    if one_piece:
        # Each end one part: the upright reaches halfway into the foot (and the bearer), so the
        # union is one solid.
        z0, z1 = fh / 2, fh + uh + (bh / 2 if bearer is not None else 0.0)
        parts = [
            foot.transformed(None, (0, 0, fh / 2)),
            prim.box((uw, ud, z1 - z0), center=(0, 0, (z0 + z1) / 2)),
        ]
        if bearer is not None:
            parts.append(bearer.transformed(None, (0, 0, fh + uh + bh / 2)))
        end = solids.union(*parts)
        ups = [b.add(end, "trestle_end", at=(sx * xf, 0, 0), joins=[top]) for sx in (-1, 1)]
    for sx in (-1, 1) if not ups else ():
        f = b.add(foot, "foot", at=(sx * xf, 0, fh / 2))
        u = b.add(upright, "upright", at=(sx * xf, 0, fh + uh / 2), joins=[f])
        ups.append(u)
        if bearer is not None:
            b.add(bearer, "bearer", at=(sx * xf, 0, fh + uh + bh / 2), joins=[u, top])
        else:
            b.join(u, top)
    sd = min(max(rng.uniform(0.4, 0.8) * ud, c.tmin), ud)
    sh = max(rng.uniform(0.04, 0.07), c.tmin)
    beam = prim.box((2 * xf - uw, sd, sh))
    b.add(beam, "stretcher", at=(0, 0, fh + uh * rng.uniform(0.5, 0.7)), joins=ups)
    if counts["second"]:
        b.add(beam, "stretcher", at=(0, 0, fh + uh * rng.uniform(0.12, 0.22)), joins=ups)
    b.params.update(bearers=bool(counts["bearers"]), stretchers=1 + counts["second"], one_piece=one_piece)
    return b


def pedestal(rng: np.random.Generator, max_parts: int) -> Builder:
    """A top on one central support: a tulip base or a plinth block, or a column on a disc, a
    cross of feet or a star."""
    round_top = rng.random() < 0.5
    c = table_dims(rng, width=(0.6, 1.1), depth_ratio=(0.6, 0.95), height=(0.45, 0.76), round_top=round_top)
    b = Builder()
    plinth = rng.random() < 0.45 or max_parts < 3
    cross = rng.random() < 0.45
    plate = rng.random() < 0.5
    if round_top:
        top = b.add(prim.cylinder(c.W / 2, c.tt, 48), "top", at=(0, 0, c.H - c.tt / 2))
    else:
        top, _ = add_top(b, rng, c, str(rng.choice(["box", "rounded"])), min(0.12, 0.3 * c.D))
    h = c.H - c.tt
    if plinth and rng.random() < 0.6:
        # A tulip base: foot, stem and flared head turned as one piece.
        rb = min(c.W, c.D) * rng.uniform(0.25, 0.35)
        stem = max(rng.uniform(0.035, 0.06), c.tmin)
        head = min(c.W, c.D) * rng.uniform(0.12, 0.2)
        zs = [0.0, 0.02, 0.06, 0.2, 0.5, 0.8, 0.94, 1.0]
        rs = [rb, 0.97 * rb, 0.7 * rb, 1.2 * stem, stem, 1.3 * stem, 0.8 * head, head]
        tulip = prim.loft([((z - 0.5) * h, prim.circle(r, 32)) for z, r in zip(zs, rs, strict=True)])
        b.add(tulip, "tulip_base", at=(0, 0, h / 2), joins=[top])
        b.params.update(base="tulip", round_top=round_top)
        return b
    if plinth:
        s = rng.uniform(0.35, 0.6, size=2)
        b.add(prim.box((s[0] * c.W, s[1] * c.D, h)), "base", at=(0, 0, h / 2), joins=[top])
        b.params.update(base="plinth", round_top=round_top)
        return b
    counts = fit_budget(3, {"cross": 2 * cross, "plate": int(plate)}, [("plate", 0), ("cross", 0)], max_parts)
    rb = min(c.W, c.D) * rng.uniform(0.3, 0.42)
    rc = max(rng.uniform(0.035, 0.07), c.tmin)
    star = counts["cross"] and rng.random() < 0.6
    if star:
        fw = max(rng.uniform(0.05, 0.08), c.tmin)
        hb = max(rng.uniform(0.03, 0.05), c.tmin)
        rc = max(rc, 0.75 * fw)
        base = b.add(shapes.star_base(int(rng.choice([3, 4, 5])), rb, fw, hb, rc, 0.0), "star_base")
        feet = []
    elif counts["cross"]:
        fw = max(rng.uniform(0.05, 0.08), c.tmin)
        hb = max(rng.uniform(0.03, 0.05), c.tmin)
        base = b.add(prim.box((2 * rb, fw, hb)), "foot", at=(0, 0, hb / 2))
        half = prim.box((fw, rb - fw / 2, hb))
        feet = [b.add(half, "foot", at=(0, sy * (rb + fw / 2) / 2, hb / 2), joins=[base]) for sy in (-1, 1)]
        rc = max(rc, 0.75 * fw)
    else:
        hb = max(rng.uniform(0.025, 0.05), c.tmin)
        base = b.add(prim.cylinder(rb, hb, 32), "base", at=(0, 0, hb / 2))
        feet = []
    pt = max(rng.uniform(0.02, 0.035), c.tmin) if counts["plate"] else 0.0
    ch = h - hb - pt
    # A turned column narrows at its foot: only on a disc or a star, not across three feet.
    col = (
        shapes.turned_leg(rc, ch, int(rng.integers(0, 3)), 24)
        if rng.random() < 0.6 and not feet
        else prim.cylinder(rc, ch, 24)
    )
    column = b.add(col, "column", at=(0, 0, hb + ch / 2), joins=[base, *feet])
    if counts["plate"]:
        size = min(c.W, c.D) * rng.uniform(0.3, 0.5)
        shape = (
            prim.cylinder(size / 2, pt, 24)
            if round_top
            else prim.box((size, size * rng.uniform(0.8, 1.0), pt))
        )
        b.add(shape, "plate", at=(0, 0, hb + ch + pt / 2), joins=[column, top])
    else:
        b.join(column, top)
    b.params.update(
        base="star" if star else ("cross" if counts["cross"] else "disc"),
        round_top=round_top,
        plate=bool(counts["plate"]),
    )
    return b


def round_top(rng: np.random.Generator, max_parts: int) -> Builder:
    """A round top on three or four legs; optional radial stretchers meeting at a central hub."""
    c = table_dims(rng, width=(0.7, 1.2), height=(0.5, 0.76), round_top=True)
    b = Builder()
    n = 3 if rng.random() < 0.5 else 4
    stretch = rng.random() < 0.45
    counts = fit_budget(
        1, {"legs": n, "stretch": (n + 1) * stretch}, [("stretch", 0), ("legs", 3)], max_parts
    )
    n = counts["legs"]
    style = (
        "box"
        if counts["stretch"]
        else str(rng.choice(["round", "turned", "box", "tapered"], p=[0.2, 0.4, 0.2, 0.2]))
    )
    R = c.W / 2
    top = b.add(prim.cylinder(R, c.tt, 48), "top", at=(0, 0, c.H - c.tt / 2))
    rho = rng.uniform(0.55, 0.72) * R
    lw = max(rng.uniform(0.04, 0.07), 1.3 * c.tmin)
    lr = lw * rng.uniform(0.85, 1.0)
    h = c.H - c.tt
    leg = leg_shape(style, lr, lw, h, taper=rng.uniform(0.55, 0.8), profile=int(rng.integers(0, 3)))
    theta0 = np.pi / 4 if n == 4 else np.pi / 2
    angles = [theta0 + 2 * np.pi * k / n for k in range(n)]
    legs = [
        b.add(
            leg, "leg", at=(rho * np.cos(t), rho * np.sin(t), h / 2), rotation=prim.rotation_z(t), joins=[top]
        )
        for t in angles
    ]
    if counts["stretch"]:
        half = np.pi / (2 * n)
        ah = max(rng.uniform(0.04, 0.07), c.tmin / (0.85 * 2 * np.tan(half)))
        facet = 2 * ah * np.tan(half)
        sw = min(max(rng.uniform(0.5, 0.8) * min(facet, lw), c.tmin), 0.85 * facet, lw)
        sh = max(rng.uniform(0.025, 0.04), c.tmin)
        hh = sh + rng.uniform(0.02, 0.05)
        zs = rng.uniform(0.15, 0.3) * h
        ls = rho - lr / 2 - ah
        hub_shape = prim.prism(
            prim.regular_polygon(2 * n, apothem=ah, normal_angle=theta0), zs - hh / 2, zs + hh / 2
        )
        if rng.random() < 0.5:
            # Hub and bars in one piece (each bar reaches into the hub).
            bars = [
                prim.box((ls + ah / 2, sw, sh)).transformed(
                    prim.rotation_z(t),
                    ((ah / 2 + ls / 2 + ah / 4) * np.cos(t), (ah / 2 + ls / 2 + ah / 4) * np.sin(t), zs),
                )
                for t in angles
            ]
            b.add(solids.union(hub_shape, *bars), "stretcher_star", joins=legs)
            pairs = []
        else:
            pairs = list(zip(angles, legs, strict=True))
        hub = b.add(hub_shape, "hub") if pairs else -1
        bar = prim.box((ls, sw, sh))
        for t, lg in pairs:
            r = ah + ls / 2
            b.add(
                bar,
                "stretcher",
                at=(r * np.cos(t), r * np.sin(t), zs),
                rotation=prim.rotation_z(t),
                joins=[hub, lg],
            )
    b.params.update(legs=n, leg_style=style, stretchers=bool(counts["stretch"]))
    return b


TEMPLATES: dict[str, Template] = {
    "apron": Template(apron, 9),
    "lower_shelf": Template(lower_shelf, 8),
    "trestle": Template(trestle, 6),
    "pedestal": Template(pedestal, 2),
    "round_top": Template(round_top, 4),
}
