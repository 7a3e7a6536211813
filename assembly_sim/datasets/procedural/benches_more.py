"""Bench templates (the other five): slab-end benches, legged benches, cubby benches, A-frame
trestle benches and park benches of separate slats on cast side frames.

Same conventions as :mod:`~assembly_sim.datasets.procedural.benches`.
"""

from __future__ import annotations

import numpy as np

from assembly_sim.datasets.procedural import shapes
from assembly_sim.datasets.procedural.benches import add_slats, dims, side_frames, slat_layout
from assembly_sim.datasets.procedural.builder import Builder, DoesNotFit, Template
from assembly_sim.datasets.procedural.components import board, four, leg_shape, slab
from assembly_sim.geometry import primitives as prim
from assembly_sim.geometry import solids


def slab_ends(rng: np.random.Generator, max_parts: int) -> Builder:
    """A seat board on two slab ends standing on feet (an arch cut out below); optional aprons
    under the seat and a shelf between the ends."""
    c = dims(rng, length=(0.8, 1.6), depth=(0.28, 0.4), height=(0.42, 0.48))
    b = Builder()
    n_ap = int(rng.choice([0, 1, 2], p=[0.25, 0.35, 0.4]))
    shelf = rng.random() < 0.4
    while 3 + n_ap + shelf > max_parts:
        if shelf:
            shelf = False
        elif n_ap:
            n_ap -= 1
        else:
            raise DoesNotFit(f"a slab-end bench needs 3 parts, max_parts={max_parts}")
    st = max(rng.uniform(0.025, 0.045), c.tmin)
    et = max(rng.uniform(0.03, 0.05), c.tmin)
    ed = c.D * rng.uniform(0.85, 1.0)
    he = c.H - st
    ah = rng.uniform(0.05, 0.1)
    rise = rng.uniform(0.3, 0.55) * he
    end = shapes.arch_end(ed, he, ed * rng.uniform(0.5, 0.8), rise)
    xe = c.L / 2 - rng.uniform(0.04, 0.18) - et / 2
    ends = side_frames(b, solids.profile(end, et, "yz"), xe, "end")
    seat = b.add(board(rng, c.L, c.D, st, 0.02), "seat", at=(0, 0, c.H - st / 2), joins=ends)
    inner = 2 * xe - et
    if n_ap:
        at = max(rng.uniform(0.018, 0.025), c.tmin)
        ya = ed / 2 - rng.uniform(0.0, 0.03) - at / 2
        apron = prim.box((inner, at, ah))
        for sy in (-1, 1)[2 - n_ap :]:
            b.add(apron, "apron", at=(0, sy * ya, he - ah / 2), joins=[*ends, seat])
    lo, hi = rise + 0.03, he - ah - 0.06
    if shelf and hi > lo:
        sh = max(rng.uniform(0.018, 0.025), c.tmin)
        zs = rng.uniform(lo, hi)
        b.add(prim.box((inner, ed * rng.uniform(0.6, 0.9), sh)), "shelf", at=(0, 0, zs + sh / 2), joins=ends)
    b.params.update(aprons=n_ap, shelf=shelf and hi > lo)
    return b


def legged(rng: np.random.Generator, max_parts: int) -> Builder:
    """Four legs under a seat board, on an apron ring (one part) or between four aprons; box legs
    may carry side stretchers and a slatted shelf on them."""
    c = dims(rng, length=(0.8, 1.4), depth=(0.3, 0.42), height=(0.42, 0.5))
    b = Builder()
    ring = rng.random() < 0.55
    style = str(rng.choice(["box", "tapered", "turned", "round"] if ring else ["box", "tapered"]))
    lower = style == "box" and rng.random() < 0.7
    base = 5 + (1 if ring else 4)
    if base > max_parts:
        ring, style = True, ("box" if style == "tapered" else style)
        base = 6
    if base > max_parts:
        raise DoesNotFit(f"a legged bench needs 6 parts, max_parts={max_parts}")
    lower = lower and base + 3 <= max_parts
    st = max(rng.uniform(0.025, 0.04), c.tmin)
    lw = max(rng.uniform(0.035, 0.055), 1.3 * c.tmin)
    ov = rng.uniform(0.01, 0.06)
    ah = rng.uniform(0.05, 0.09)
    top = b.add(board(rng, c.L, c.D, st, 0.015), "seat", at=(0, 0, c.H - st / 2))
    if ring:
        lr, dr = c.L - 2 * ov, c.D - 2 * ov
        rw = max(lw * rng.uniform(1.0, 1.3), c.tmin)
        outline = solids.rectangle_ring(-lr / 2, -dr / 2, lr / 2, dr / 2)
        hole = solids.rectangle_ring(-lr / 2 + rw, -dr / 2 + rw, lr / 2 - rw, dr / 2 - rw)
        z_ring = c.H - st - ah
        frame = b.add(
            solids.profile(outline, ah, "xy", [hole]), "apron_frame", at=(0, 0, z_ring + ah / 2), joins=[top]
        )
        h = z_ring
        x, y = lr / 2 - rw / 2, dr / 2 - rw / 2
        shape = (
            shapes.turned_leg(lw / 2, h, int(rng.integers(0, 3)))
            if style == "turned"
            else leg_shape(style, lw, lw, h, taper=rng.uniform(0.6, 0.8))
        )
        legs = four(b, shape, "leg", x, y, h / 2, [frame])
    else:
        h = c.H - st
        at = max(rng.uniform(0.018, 0.025), c.tmin)
        x, y = c.L / 2 - ov - lw / 2, c.D / 2 - ov - lw / 2
        straight = ah + rng.uniform(0.01, 0.03)
        legs = four(
            b, leg_shape(style, lw, lw, h, rng.uniform(0.6, 0.8), straight), "leg", x, y, h / 2, [top]
        )
        z = h - ah / 2
        yo, xo = y + lw / 2 - at / 2, x + lw / 2 - at / 2
        fl, fr, bl, br = legs
        across, along = prim.box((2 * x - lw, at, ah)), prim.box((at, 2 * y - lw, ah))
        for shape, at_, joins in (
            (across, (0, -yo, z), [fl, fr]),
            (across, (0, yo, z), [bl, br]),
            (along, (-xo, 0, z), [fl, bl]),
            (along, (xo, 0, z), [fr, br]),
        ):
            b.add(shape, "apron", at=at_, joins=[*joins, top])
    if lower:
        sw = max(lw * rng.uniform(0.5, 0.8), c.tmin)
        sh = max(rng.uniform(0.02, 0.03), c.tmin)
        zs = rng.uniform(0.1, 0.2)
        fl, fr, bl, br = legs
        rail = prim.box((sw, 2 * y - lw, sh))
        rails = [
            b.add(rail, "stretcher", at=(sx * x, 0, zs), joins=[f, r])
            for sx, f, r in ((-1, fl, bl), (1, fr, br))
        ]
        g = max(rng.uniform(0.01, 0.02), c.clear)
        depth = 2 * y - lw - 2 * g
        n, _, gap = slat_layout(rng, c, depth, int(rng.integers(3, 6)))
        thk = max(rng.uniform(0.016, 0.022), c.tmin)
        bw = max(rng.uniform(0.02, 0.03), c.tmin)
        xb = x - sw / 2 - g - bw / 2
        shelf = shapes.slatted_board(2 * x + sw, depth, n, gap, thk, [-xb, xb], bw, rng.uniform(0.02, 0.035))
        b.add(shelf, "shelf", at=(0, 0, zs + sh / 2 + thk), joins=rails)
    b.params.update(leg_style=style, apron="frame" if ring else "aprons", shelf=lower)
    return b


def cubby(rng: np.random.Generator, max_parts: int) -> Builder:
    """Entry bench: a box of sides, bottom, dividers and seat top with open bins in its cubbies;
    optional back panel and cushion."""
    c = dims(rng, length=(0.8, 1.4), depth=(0.32, 0.45), height=(0.42, 0.5))
    b = Builder()
    t = max(rng.uniform(0.016, 0.025), c.tmin)
    nd = int(rng.integers(1, 5))
    back, cushion = rng.random() < 0.4, rng.random() < 0.3
    n_bins = int(rng.integers(max(1, nd - 1), nd + 2))
    while 4 + nd + n_bins + back + cushion > max_parts:
        if cushion:
            cushion = False
        elif back:
            back = False
        elif n_bins > 0:
            n_bins -= 1
        elif nd > 0:
            nd -= 1
        else:
            raise DoesNotFit(f"a cubby bench needs 4 parts, max_parts={max_parts}")
    ch = max(rng.uniform(0.04, 0.07), c.tmin) if cushion else 0.0
    H = c.H - ch
    bt = max(rng.uniform(0.006, 0.012), c.tmin) if back else 0.0
    body_d = c.D - bt
    yc = -bt / 2
    side = prim.box((t, body_d, H - t))
    sides = [b.add(side, "side", at=(sx * (c.L / 2 - t / 2), yc, (H - t) / 2)) for sx in (-1, 1)]
    bottom = b.add(prim.box((c.L - 2 * t, body_d, t)), "bottom", at=(0, yc, t / 2), joins=sides)
    cw = (c.L - 2 * t - nd * t) / (nd + 1)
    walls = [sides[0]]
    divider = prim.box((t, body_d, H - 2 * t))
    for j in range(1, nd + 1):
        x = -c.L / 2 + t + j * cw + (j - 1) * t + t / 2
        walls.append(b.add(divider, "divider", at=(x, yc, H / 2), joins=[bottom]))
    walls.append(sides[1])
    top = b.add(prim.box((c.L, body_d, t)), "top", at=(0, yc, H - t / 2), joins=walls)
    g = max(rng.uniform(0.01, 0.025), c.clear)
    hb = (H - 2 * t) * rng.uniform(0.55, 0.85)
    bin_shape = solids.open_box(
        (cw - 2 * g, body_d - 2 * g, hb),
        max(rng.uniform(0.006, 0.01), c.tmin / 2),
        max(rng.uniform(0.006, 0.01), c.tmin),
    )
    slots = sorted(rng.choice(nd + 1, size=n_bins, replace=False).tolist())
    for j in slots:
        x = -c.L / 2 + t + j * (cw + t) + cw / 2
        b.add(bin_shape, "bin", at=(x, yc, t + hb / 2), joins=[bottom])
    if back:
        bk = b.add(prim.box((c.L, bt, H)), "back", at=(0, c.D / 2 - bt / 2, H / 2))
        b.join_flush(bk, [*sides, bottom, top, *walls[1:-1]])
    if cushion:
        m = rng.uniform(0.0, 0.03)
        b.add(
            slab(c.L - 2 * m, body_d - 2 * m, ch, rng.uniform(0.01, 0.03)),
            "cushion",
            at=(0, yc, c.H - ch / 2),
            joins=[top],
        )
    b.params.update(dividers=nd, bins=n_bins, back=back, cushion=cushion)
    return b


def a_frame(rng: np.random.Generator, max_parts: int) -> Builder:
    """Trestle bench: a top (one or two planks) on two A-shaped ends joined by a stretcher at
    their cross bars; optional beam under the top."""
    c = dims(rng, length=(0.9, 1.8), depth=(0.25, 0.38), height=(0.42, 0.48))
    b = Builder()
    planks = 2 if rng.random() < 0.35 else 1
    beam = rng.random() < 0.4
    while 3 + planks + beam > max_parts:
        if beam:
            beam = False
        elif planks == 2:
            planks = 1
        else:
            raise DoesNotFit(f"an A-frame bench needs 4 parts, max_parts={max_parts}")
    st = max(rng.uniform(0.03, 0.045), c.tmin)
    he = c.H - st
    ft = max(rng.uniform(0.03, 0.045), c.tmin)
    lw = max(rng.uniform(0.035, 0.05), c.tmin)
    tw = max(c.D * rng.uniform(0.35, 0.7), 2 * lw + 0.03)
    bw = c.D * rng.uniform(0.9, 1.15)
    tb = max(rng.uniform(0.04, 0.07), c.tmin)
    z0 = he * rng.uniform(0.25, 0.45)
    bh = max(rng.uniform(0.04, 0.06), c.tmin)
    outline, holes = shapes.a_frame(bw, tw, he, lw, (z0, z0 + bh), tb)
    xe = c.L / 2 - rng.uniform(0.08, 0.2) - ft / 2
    ends = side_frames(b, solids.profile(outline, ft, "yz", holes), xe, "a_frame")
    if planks == 1:
        tops = [b.add(board(rng, c.L, c.D, st, 0.02), "top", at=(0, 0, c.H - st / 2), joins=ends)]
    else:
        tops = add_slats(b, c.L, c.D, 2, max(rng.uniform(0.005, 0.015), c.clear), st, c.H, ends, "plank")
    inner = 2 * xe - ft
    sd = max(rng.uniform(0.02, 0.04), c.tmin)
    b.add(prim.box((inner, sd, bh * rng.uniform(0.6, 1.0))), "stretcher", at=(0, 0, z0 + bh / 2), joins=ends)
    if beam:
        sh = min(max(rng.uniform(0.03, 0.05), c.tmin), tb)
        bd = min(max(rng.uniform(0.03, 0.06), c.tmin), tw)
        b.add(prim.box((inner, bd, sh)), "beam", at=(0, 0, he - sh / 2), joins=[*ends, *tops])
    b.params.update(planks=planks, beam=beam)
    return b


def park(rng: np.random.Generator, max_parts: int) -> Builder:
    """Park bench: separate seat and back slats on two cast side frames (legs, seat rail, arm and
    back post in one part); optional low stretcher."""
    c = dims(rng, length=(1.1, 1.8), depth=(0.45, 0.58), height=(0.4, 0.46), total_height=1.0)
    b = Builder()
    ha = c.H + rng.uniform(0.18, 0.25)
    hb = ha + rng.uniform(0.16, 0.3)
    ft = max(rng.uniform(0.035, 0.05), c.tmin)
    s = max(rng.uniform(0.045, 0.065), c.tmin)
    st = max(rng.uniform(0.022, 0.032), c.tmin)
    rh = max(rng.uniform(0.04, 0.06), c.tmin)
    ah = max(rng.uniform(0.035, 0.05), c.tmin)
    bt = min(max(rng.uniform(0.018, 0.028), c.tmin), 0.6 * s)
    fd = c.D
    g = max(rng.uniform(0.01, 0.02), c.clear)
    stretch = rng.random() < 0.6
    lh = max(rng.uniform(0.03, 0.05), c.tmin)
    z1 = rng.uniform(0.08, 0.15)
    rails = [(c.H - st - rh, c.H - st), (ha - ah, ha)] + ([(z1, z1 + lh)] if stretch else [])
    outline, holes = shapes.ladder(-fd / 2, fd / 2, s, (ha, hb), rails)
    xf = c.L / 2 - rng.uniform(0.06, 0.16) - ft / 2
    frames = side_frames(b, solids.profile(outline, ft, "yz", holes), xf, "side_frame")
    if max_parts < 4:
        raise DoesNotFit(f"a park bench needs 4 parts, max_parts={max_parts}")
    # Back slats stand in front of the back posts, above the seat, clear of the arm rail: the
    # seat's own slats turned upright, or shorter ones (a slat of another shape would come out a
    # near twin of the seat's).
    same = rng.random() < 0.5 and st <= 0.6 * s
    bt = st if same else bt
    y_lo, y_hi = -fd / 2 + s + g, fd / 2 - s - bt - g
    n_seat, w, gap = slat_layout(rng, c, y_hi - y_lo, min(int(rng.integers(4, 10)), max_parts - 3))
    kh = w if same else max(rng.uniform(0.05, 0.09), c.tmin)
    bg = max(rng.uniform(0.015, 0.04), c.clear)
    bands, z_top, z0 = [], hb, c.H + rng.uniform(0.05, 0.09)
    while z_top - kh >= z0 and len(bands) < 6:
        lo = z_top - kh
        if lo < ha + g and z_top > ha - ah - g:
            z_top = ha - ah - g
            continue
        bands.append(lo)
        z_top = lo - bg
    stretch = stretch and 2 + n_seat + 1 + 1 <= max_parts
    n_back = min(len(bands), max_parts - 2 - n_seat - stretch)
    seat_slat = prim.box((c.L, w, st))
    for k in range(n_seat):
        b.add(seat_slat, "slat", at=(0, y_lo + w / 2 + k * (w + gap), c.H - st / 2), joins=frames)
    if same:
        back_slat, turn = seat_slat, np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    else:
        shrink = rng.uniform(0.3, 0.9) * (c.L / 2 - xf - ft / 2)
        back_slat, turn = prim.box((c.L - 2 * shrink, bt, kh)), None
    yb = fd / 2 - s - bt / 2
    for lo in bands[:n_back]:
        b.add(
            back_slat, "slat" if same else "back_slat", at=(0, yb, lo + kh / 2), rotation=turn, joins=frames
        )
    if stretch:
        b.add(
            prim.box((2 * xf - ft, max(rng.uniform(0.02, 0.04), c.tmin), lh * rng.uniform(0.6, 1.0))),
            "stretcher",
            at=(0, 0, z1 + lh / 2),
            joins=frames,
        )
    b.params.update(seat_slats=n_seat, back_slats=n_back, stretcher=stretch)
    return b


TEMPLATES: dict[str, Template] = {
    "slab_ends": Template(slab_ends, 3),
    "legged": Template(legged, 6),
    "cubby": Template(cubby, 4),
    "a_frame": Template(a_frame, 4),
    "park": Template(park, 4),
}
