"""Chair templates on other bases: sled runners (or two ring frames), an office chair's star
base (spokes, or a one-piece star) and lounge blocks (or arched side panels).

Same conventions as :mod:`~assembly_sim.datasets.procedural.chairs`.
"""

from __future__ import annotations

import numpy as np

from assembly_sim.datasets.procedural import shapes
from assembly_sim.datasets.procedural.builder import Builder, Template, fit_budget
from assembly_sim.datasets.procedural.chairs import (
    TILT_MAX,
    add_arms,
    add_back,
    add_seat,
    arm_dims,
    back_thickness,
    chair_dims,
)
from assembly_sim.datasets.procedural.components import slab
from assembly_sim.geometry import primitives as prim
from assembly_sim.geometry import solids


def sled(rng: np.random.Generator, max_parts: int) -> Builder:
    """Seat on uprights standing on two floor runners (a sled base); optional cross bar; panel back."""
    c = chair_dims(rng)
    b = Builder()
    pairs = rng.random() < 0.6
    cross = rng.random() < 0.6
    counts = fit_budget(
        4, {"uprights": 4 if pairs else 2, "cross": int(cross)}, [("cross", 0), ("uprights", 2)], max_parts
    )
    seat, _ = add_seat(b, rng, c)
    rw = max(rng.uniform(0.025, 0.04), c.tmin)
    rh = max(rng.uniform(0.025, 0.04), c.tmin)
    xr = c.W / 2 - rng.uniform(0.0, 0.04) - rw / 2
    lr, yr = c.D * rng.uniform(0.95, 1.15), rng.uniform(-0.02, 0.02)
    uh = c.Hs - c.st - rh
    if counts["uprights"] == 4:
        ud = max(rng.uniform(0.025, 0.04), c.tmin)
        yf = max(yr - lr / 2 + rng.uniform(0.02, 0.06), -c.D / 2) + ud / 2
        yb = min(yr + lr / 2 - rng.uniform(0.02, 0.06), c.D / 2) - ud / 2
        ys = [yf, yb]
    else:
        ud = c.D * rng.uniform(0.25, 0.5)
        ys = [0.0]
    if len(ys) == 2 and rng.random() < 0.7:
        # Each side one welded sled frame: runner, two uprights and a top rail under the seat.
        hf, th = c.Hs - c.st, max(rng.uniform(0.02, 0.035), c.tmin)
        y0, y1 = yr - lr / 2, yr + lr / 2
        outline = np.array(
            [
                [y0, 0.0],
                [y1, 0.0],
                [y1, rh],
                [yb + ud / 2, rh],
                [yb + ud / 2, hf],
                [yf - ud / 2, hf],
                [yf - ud / 2, rh],
                [y0, rh],
            ]
        )
        hole = solids.rectangle_ring(yf + ud / 2, rh, yb - ud / 2, hf - th)
        frame = solids.profile(outline, rw, "yz", [hole])
        runners = [b.add(frame, "sled_frame", at=(sx * xr, 0, 0), joins=[seat]) for sx in (-1, 1)]
        b.params.update(base="frames")
    else:
        runner = prim.box((rw, lr, rh))
        runners = [b.add(runner, "runner", at=(sx * xr, yr, rh / 2)) for sx in (-1, 1)]
        upright = prim.box((rw, ud, uh))
        for sx, rn in zip((-1, 1), runners, strict=True):
            for y in ys:
                b.add(upright, "upright", at=(sx * xr, y, rh + uh / 2), joins=[rn, seat])
        b.params.update(base="runners")
    if counts["cross"]:
        # Between the upright pairs, or behind a single wide upright: never under an upright,
        # whose inner face is flush with the runner's and would meet the bar along an edge.
        cd = max(rng.uniform(0.02, 0.035), c.tmin)
        if len(ys) == 2:
            yc = 0.5 * (ys[0] + ys[1])
        else:
            yc = 0.5 * (ud / 2 + yr + lr / 2)
        b.add(prim.box((2 * xr - rw, cd, rh)), "cross_bar", at=(0, yc, rh / 2), joins=runners)
    bt, e = back_thickness(rng, c), rng.uniform(0.0, 0.02)
    add_back(b, c, seat, c.W - 2 * rng.uniform(0.0, 0.03), bt, c.D / 2 - e, rng.uniform(0.0, TILT_MAX), rng)
    return b


def swivel(rng: np.random.Generator, max_parts: int) -> Builder:
    """Office chair: star base (hub and 4-5 spokes), column, optional seat plate and arms."""
    c = chair_dims(rng, width=(0.44, 0.56))
    b = Builder()
    n = 5 if rng.random() < 0.75 else 4
    plate = rng.random() < 0.6
    arms = rng.random() < 0.4
    counts = fit_budget(
        4,
        {"spokes": n, "plate": int(plate), "arms": 4 * arms},
        [("arms", 0), ("plate", 0), ("spokes", 4)],
        max_parts,
    )
    n = counts["spokes"]
    half = np.pi / (2 * n)
    a = max(rng.uniform(0.04, 0.055), c.tmin / (0.85 * 2 * np.tan(half)))
    facet = 2 * a * np.tan(half)
    hh = rng.uniform(0.06, 0.09)
    sw = min(max(rng.uniform(0.55, 0.8) * facet, c.tmin), 0.85 * facet)
    sh = min(max(rng.uniform(0.03, 0.045), c.tmin), hh - 0.015)
    ls = rng.uniform(0.2, 0.28)
    theta0 = -np.pi / 2
    if rng.random() < 0.6:
        star = shapes.star_base(n, a + ls, sw, hh, a, theta0, arm_height=sh)
        hub = b.add(star, "star_base")
        n_spokes = 0
    else:
        hub = b.add(prim.prism(prim.regular_polygon(2 * n, apothem=a, normal_angle=theta0), 0.0, hh), "hub")
        n_spokes = n
    spoke = prim.box((ls, sw, sh))
    for k in range(n_spokes):
        th = theta0 + 2 * np.pi * k / n
        r = a + ls / 2
        b.add(
            spoke,
            "spoke",
            at=(r * np.cos(th), r * np.sin(th), sh / 2),
            rotation=prim.rotation_z(th),
            joins=[hub],
        )
    rc = min(max(rng.uniform(0.55, 0.8) * a, c.tmin / 2), 0.9 * a)
    pt = max(rng.uniform(0.015, 0.03), c.tmin) if counts["plate"] else 0.0
    col_h = c.Hs - c.st - hh - pt
    column = b.add(prim.cylinder(rc, col_h, 24), "column", at=(0, 0, hh + col_h / 2), joins=[hub])
    under = column
    if counts["plate"]:
        size = rng.uniform(0.15, 0.25, size=2)
        under = b.add(
            prim.box((size[0], size[1], pt)), "plate", at=(0, 0, hh + col_h + pt / 2), joins=[column]
        )
    seat, corner = add_seat(b, rng, c, max_corner=0.04)
    b.join(seat, under)
    bt, e = back_thickness(rng, c), rng.uniform(0.0, 0.02)
    if counts["arms"]:
        aw, ha, rt = arm_dims(rng, c)
        c.Hb = max(c.Hb, ha + rt + 0.08)
        back = add_back(b, c, seat, c.W, bt, c.D / 2 - e, 0.0, rng, min_side=aw)
        add_arms(b, rng, c, seat, (back, back), c.D / 2 - e - bt, c.W / 2 - aw / 2, aw, ha, rt, 1, corner)
    else:
        add_back(
            b, c, seat, c.W - 2 * rng.uniform(0.0, 0.04), bt, c.D / 2 - e, rng.uniform(0.0, TILT_MAX), rng
        )
    b.params.update(spokes=n, star="one_piece" if n_spokes == 0 else "spokes")
    return b


def block(rng: np.random.Generator, max_parts: int) -> Builder:
    """Lounge chair: a solid seat block (or a seat between two side panels), a back, optional arm blocks."""
    c = chair_dims(rng, width=(0.5, 0.75), depth=(0.5, 0.7), seat=(0.36, 0.45))
    b = Builder()
    panels = rng.random() < 0.35
    arms = (not panels) and rng.random() < 0.4
    counts = fit_budget(2, {"panels": 2 * panels, "arms": 2 * arms}, [("arms", 0), ("panels", 0)], max_parts)
    bt = max(rng.uniform(0.04, 0.1), c.tmin)
    if counts["panels"]:
        pt = max(rng.uniform(0.04, 0.07), c.tmin)
        ha = rng.uniform(0.12, 0.22)
        st = max(rng.uniform(0.06, 0.12), c.tmin)
        panel = prim.box((pt, c.D, c.Hs + ha))
        if rng.random() < 0.6:
            rise = rng.uniform(0.4, 0.8) * (c.Hs - st - 0.03)
            panel = solids.profile(
                shapes.arch_end(c.D, c.Hs + ha, c.D * rng.uniform(0.5, 0.8), rise), pt, "yz"
            )
            panel = panel.transformed(None, (0, 0, -(c.Hs + ha) / 2))
        sides = [
            b.add(panel, "side_panel", at=(sx * (c.W / 2 - pt / 2), 0, (c.Hs + ha) / 2)) for sx in (-1, 1)
        ]
        seat = b.add(prim.box((c.W - 2 * pt, c.D, st)), "seat", at=(0, 0, c.Hs - st / 2), joins=sides)
        back = prim.box((c.W - 2 * pt, bt, c.Hb))
        b.add(back, "back", at=(0, c.D / 2 - bt / 2, c.Hs + c.Hb / 2), joins=[seat, *sides])
        b.params.update(base="panels")
        return b
    corner = rng.uniform(0.02, 0.06) if rng.random() < 0.4 else 0.0
    seat = b.add(slab(c.W, c.D, c.Hs, corner), "seat", at=(0, 0, c.Hs / 2))
    behind = rng.random() < 0.5
    if behind:
        back = b.add(
            prim.box((c.W, bt, c.Hs + c.Hb)),
            "back",
            at=(0, c.D / 2 + bt / 2, (c.Hs + c.Hb) / 2),
            joins=[seat],
        )
        y_back = c.D / 2
    else:
        tilt = 0.0 if counts["arms"] else rng.uniform(0.0, TILT_MAX)
        back = add_back(b, c, seat, c.W, bt, c.D / 2, tilt, rng, min_side=0.13 if counts["arms"] else 0.0)
        y_back = c.D / 2 - bt
    if counts["arms"]:
        aw = rng.uniform(0.07, 0.13)
        ha = rng.uniform(0.12, min(0.2, c.Hb - 0.05))
        arm = slab(aw, y_back + c.D / 2, ha)
        for sx in (-1, 1):
            b.add(
                arm,
                "arm",
                at=(sx * (c.W / 2 - aw / 2), 0.5 * (y_back - c.D / 2), c.Hs + ha / 2),
                joins=[seat, back],
            )
    b.params.update(base="block", back="behind" if behind else "on_seat")
    return b


TEMPLATES: dict[str, Template] = {
    "sled": Template(sled, 6),
    "swivel": Template(swivel, 8),
    "block": Template(block, 2),
}
