"""Desk templates (the other five): desks on I-shaped legs, writing desks with a drawer,
trestle desks, desks on two open cubes and desks on a one-piece welded base.

Same conventions as :mod:`~assembly_sim.datasets.procedural.desks`.
"""

from __future__ import annotations

import numpy as np

from assembly_sim.datasets.procedural import shapes
from assembly_sim.datasets.procedural.benches import side_frames
from assembly_sim.datasets.procedural.builder import Builder, DoesNotFit, Template
from assembly_sim.datasets.procedural.components import board, four, leg_shape
from assembly_sim.datasets.procedural.desks import dims, side_frame
from assembly_sim.geometry import primitives as prim
from assembly_sim.geometry import solids

# Turns an open box's opening (local +z) to the front (world -y); its local y becomes world z.
_OPEN_FRONT = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def i_leg(rng: np.random.Generator, max_parts: int) -> Builder:
    """Top on two I-shaped legs (foot, column and arm in one part) joined by one or two bars
    between the columns, or by a beam under the top."""
    c = dims(rng)
    b = Builder()
    n_bars = int(rng.choice([1, 2], p=[0.6, 0.4]))
    if max_parts < 4:
        raise DoesNotFit(f"an I-leg desk needs 4 parts, max_parts={max_parts}")
    n_bars = min(n_bars, max_parts - 3)
    top = b.add(board(rng, c.W, c.D, c.tt, 0.02), "top", at=(0, 0, c.H - c.tt / 2))
    h = c.H - c.tt
    fl = c.D * rng.uniform(0.75, 0.95)
    al = c.D * rng.uniform(0.6, 0.9)
    cw = max(rng.uniform(0.06, 0.12), c.tmin)
    fh = max(rng.uniform(0.03, 0.06), c.tmin)
    ah = max(rng.uniform(0.03, 0.06), c.tmin)
    lt = max(rng.uniform(0.04, 0.07), c.tmin)
    outline = np.array(
        [
            [-fl / 2, 0.0],
            [fl / 2, 0.0],
            [fl / 2, fh],
            [cw / 2, fh],
            [cw / 2, h - ah],
            [al / 2, h - ah],
            [al / 2, h],
            [-al / 2, h],
            [-al / 2, h - ah],
            [-cw / 2, h - ah],
            [-cw / 2, fh],
            [-fl / 2, fh],
        ]
    )
    xl = c.W / 2 - rng.uniform(0.05, 0.15) - lt / 2
    legs = side_frames(b, solids.profile(outline, lt, "yz"), xl, "leg", joins=(top,))
    inner = 2 * xl - lt
    beam = rng.random() < 0.35
    if beam:
        bd = min(max(rng.uniform(0.04, 0.08), c.tmin), al)
        b.add(prim.box((inner, bd, ah)), "beam", at=(0, 0, h - ah / 2), joins=[*legs, top])
    else:
        bh = max(rng.uniform(0.04, 0.07), c.tmin)
        bd = min(max(rng.uniform(0.02, 0.04), c.tmin), cw)
        bar = prim.box((inner, bd, bh))
        zs = [rng.uniform(0.5, 0.75) * h] + ([rng.uniform(0.12, 0.25) * h] if n_bars == 2 else [])
        for z in zs:
            b.add(bar, "bar", at=(0, 0, z), joins=legs)
    b.params.update(bars=0 if beam else n_bars, beam=beam)
    return b


def writing(rng: np.random.Generator, max_parts: int) -> Builder:
    """Writing desk: four legs, back and side aprons, and a drawer (open box on two runners along
    the side aprons, a front between the front legs, optional handle) under the top."""
    c = dims(rng, width=(0.9, 1.3), depth=(0.5, 0.65))
    b = Builder()
    handle = rng.random() < 0.6 and max_parts >= 13
    if max_parts < 12:
        raise DoesNotFit(f"a writing desk needs 12 parts, max_parts={max_parts}")
    ov = rng.uniform(0.01, 0.05)
    lw = max(rng.uniform(0.045, 0.065), 1.3 * c.tmin)
    at = max(rng.uniform(0.018, 0.024), c.tmin)
    ah = rng.uniform(0.11, 0.15)
    h = c.H - c.tt
    top = b.add(board(rng, c.W, c.D, c.tt, 0.02), "top", at=(0, 0, c.H - c.tt / 2))
    x, y = c.W / 2 - ov - lw / 2, c.D / 2 - ov - lw / 2
    style = str(rng.choice(["box", "tapered"]))
    leg = leg_shape(style, lw, lw, h, rng.uniform(0.6, 0.8), straight=ah + rng.uniform(0.01, 0.03))
    fl, fr, bl, br = four(b, leg, "leg", x, y, h / 2, [top])
    xo, yo = x + lw / 2 - at / 2, y + lw / 2 - at / 2
    z = h - ah / 2
    b.add(prim.box((2 * x - lw, at, ah)), "apron", at=(0, yo, z), joins=[bl, br, top])
    along = prim.box((at, 2 * y - lw, ah))
    aprons = [
        b.add(along, "apron", at=(sx * xo, 0, z), joins=[f, r, top])
        for sx, f, r in ((-1, fl, bl), (1, fr, br))
    ]
    # Runners along the side aprons' inner faces, from the front legs to the back legs.
    rw = min(max(rng.uniform(0.012, 0.02), c.tmin), lw - at - 0.002)
    rh = max(rng.uniform(0.015, 0.022), c.tmin)
    xi = xo - at / 2
    runner = prim.box((rw, 2 * y - lw, rh))
    runners = [
        b.add(runner, "runner", at=(sx * (xi - rw / 2), 0, h - ah + rh / 2), joins=[a, f, r])
        for sx, a, f, r in ((-1, aprons[0], fl, bl), (1, aprons[1], fr, br))
    ]
    gap = max(0.45 * c.tmin, 0.004)
    zb = h - ah + rh
    hb = h - gap - zb
    box = solids.open_box((2 * xi, 2 * y - lw, hb), max(rng.uniform(0.008, 0.012), c.tmin / 2))
    d = b.add(box, "drawer_box", at=(0, 0, zb + hb / 2), joins=[*runners, *aprons])
    tf = max(rng.uniform(0.016, 0.022), c.tmin)
    fw = 2 * (x - lw / 2 - gap)
    front = b.add(
        prim.box((fw, tf, zb + hb - (h - ah))),
        "drawer_front",
        at=(0, -(y - lw / 2) - tf / 2, 0.5 * (h - ah + zb + hb)),
        joins=[d],
    )
    if handle:
        bar = max(rng.uniform(0.01, 0.014), c.tmin)
        hl = min(rng.uniform(0.08, 0.14), 0.3 * fw)
        b.add(
            shapes.bar_handle(hl, max(0.025, 1.6 * bar), bar),
            "handle",
            at=(0, -(y - lw / 2) - tf, 0.5 * (h - ah + zb + hb)),
            joins=[front],
        )
    b.params.update(leg_style=style, handle=handle)
    return b


def trestle(rng: np.random.Generator, max_parts: int) -> Builder:
    """Top on two trestles (A-frames, or X-frames) joined by a stretcher."""
    c = dims(rng, width=(1.1, 1.7))
    b = Builder()
    if max_parts < 4:
        raise DoesNotFit(f"a trestle desk needs 4 parts, max_parts={max_parts}")
    top = b.add(board(rng, c.W, c.D, c.tt, 0.02), "top", at=(0, 0, c.H - c.tt / 2))
    h = c.H - c.tt
    ft = max(rng.uniform(0.03, 0.045), c.tmin)
    lw = max(rng.uniform(0.035, 0.055), c.tmin)
    kind = str(rng.choice(["a", "x"]))
    if kind == "a":
        bw = c.D * rng.uniform(0.75, 0.95)
        tw = max(c.D * rng.uniform(0.35, 0.6), 2 * lw + 0.04)
        z0 = h * rng.uniform(0.2, 0.4)
        bh = max(rng.uniform(0.04, 0.07), c.tmin)
        outline, holes = shapes.a_frame(bw, tw, h, lw, (z0, z0 + bh), max(rng.uniform(0.04, 0.07), c.tmin))
        zs, sh = z0 + bh / 2, bh * rng.uniform(0.6, 1.0)
    else:
        foot = c.D * rng.uniform(0.35, 0.45)
        top_u = foot * rng.uniform(0.8, 1.0)
        outline, holes = shapes.x_frame(foot, top_u, h, lw), []
        # Through the X's crossing: the bars' centre lines meet there and a square of side
        # lw / (1 + slope) around that point is inside both bars.
        zs = h * foot / (foot + top_u)
        sh = min(max(rng.uniform(0.04, 0.06), c.tmin), 0.9 * lw / (1 + (foot + top_u) / h))
    xe = c.W / 2 - rng.uniform(0.08, 0.2) - ft / 2
    frames = side_frames(b, solids.profile(outline, ft, "yz", holes), xe, "trestle", joins=(top,))
    sd = sh if kind == "x" else max(rng.uniform(0.025, 0.045), c.tmin)
    b.add(prim.box((2 * xe - ft, sd, sh)), "stretcher", at=(0, 0, zs), joins=frames)
    b.params.update(trestle=kind)
    return b


def cubes(rng: np.random.Generator, max_parts: int) -> Builder:
    """Top on two open cubes standing on the floor (openings to the front); optional shelf in
    each cube and modesty panel between them at the back."""
    c = dims(rng, width=(1.0, 1.6))
    b = Builder()
    shelves = rng.random() < 0.5
    modesty = rng.random() < 0.5
    while 3 + 2 * shelves + modesty > max_parts:
        if modesty:
            modesty = False
        elif shelves:
            shelves = False
        else:
            raise DoesNotFit(f"a cube desk needs 3 parts, max_parts={max_parts}")
    top = b.add(board(rng, c.W, c.D, c.tt, 0.02), "top", at=(0, 0, c.H - c.tt / 2))
    h = c.H - c.tt
    cw = rng.uniform(0.3, 0.45)
    dc = c.D - rng.uniform(0.0, 0.06)
    t = max(rng.uniform(0.016, 0.022), c.tmin)
    cube = solids.open_box((cw, h, dc), t).transformed(_OPEN_FRONT)
    xc = c.W / 2 - rng.uniform(0.0, 0.04) - cw / 2
    yc = c.D / 2 - dc / 2 - rng.uniform(0.0, 0.02)
    boxes = [b.add(cube, "cube", at=(sx * xc, yc, h / 2), joins=[top]) for sx in (-1, 1)]
    if shelves:
        st = max(rng.uniform(0.016, 0.022), c.tmin)
        sd = (dc - t) * rng.uniform(0.7, 1.0)
        shelf = prim.box((cw - 2 * t, sd, st))
        zs = h * rng.uniform(0.35, 0.6)
        for sx, bx in zip((-1, 1), boxes, strict=True):
            b.add(shelf, "shelf", at=(sx * xc, yc + dc / 2 - t - sd / 2, zs), joins=[bx])
    if modesty:
        mt = max(rng.uniform(0.016, 0.022), c.tmin)
        mh = rng.uniform(0.2, 0.35) * h
        b.add(
            prim.box((2 * xc - cw, mt, mh)),
            "modesty_panel",
            at=(0, yc + dc / 2 - mt / 2, h - mh / 2),
            joins=[*boxes, top],
        )
    b.params.update(shelves=shelves, modesty=modesty)
    return b


def welded(rng: np.random.Generator, max_parts: int) -> Builder:
    """Top on a one-piece welded base (two side frames and a rear cross bar); optional monitor
    riser (a board on two blocks) on the top."""
    c = dims(rng)
    b = Builder()
    riser = rng.random() < 0.45 and max_parts >= 5
    if max_parts < 2:
        raise DoesNotFit(f"a welded desk needs 2 parts, max_parts={max_parts}")
    top = b.add(board(rng, c.W, c.D, c.tt, 0.03), "top", at=(0, 0, c.H - c.tt / 2))
    h = c.H - c.tt
    style = str(rng.choice(["ring", "c_tube"]))
    f = side_frame(rng, c, c.D - 2 * rng.uniform(0.0, 0.05), h, style)
    xf = c.W / 2 - rng.uniform(0.02, 0.12) - f.thickness / 2
    y0, y1, z0, z1 = f.back
    bd = min(max(rng.uniform(0.02, 0.04), c.tmin), y1 - y0)
    bh = max(rng.uniform(0.03, 0.06), c.tmin)
    zb = rng.uniform(z0 + bh, z1 - bh)
    bar = prim.box((2 * xf, bd, bh), center=(0.0, 0.5 * (y0 + y1), zb))
    base = solids.union(f.shape.transformed(None, (-xf, 0, 0)), f.shape.transformed(None, (xf, 0, 0)), bar)
    b.add(base, "base", joins=[top])
    if riser:
        bw = max(rng.uniform(0.04, 0.08), c.tmin)
        rd = rng.uniform(0.18, 0.25)
        rh = rng.uniform(0.06, 0.12)
        rt = max(rng.uniform(0.016, 0.022), c.tmin)
        rl = rng.uniform(0.5, 0.8) * c.W
        yr = c.D / 2 - rd / 2 - rng.uniform(0.0, 0.03)
        block = prim.box((bw, rd, rh))
        blocks = [
            b.add(block, "riser_block", at=(sx * (rl / 2 - bw / 2), yr, c.H + rh / 2), joins=[top])
            for sx in (-1, 1)
        ]
        b.add(prim.box((rl, rd, rt)), "riser", at=(0, yr, c.H + rh + rt / 2), joins=blocks)
    b.params.update(frame=style, riser=riser)
    return b


TEMPLATES: dict[str, Template] = {
    "i_leg": Template(i_leg, 4),
    "writing": Template(writing, 12),
    "trestle": Template(trestle, 4),
    "cubes": Template(cubes, 3),
    "welded": Template(welded, 2),
}
