"""Table templates of real products' concave parts: slab-end tables (arches and windows cut out
of the ends), tables on two leg frames (welded rings or bent U-tubes), on X-frames, bent-panel
(waterfall) tables and tables whose legs carry an apron frame in one part (rectangular, or an
annulus under a round top).

Same conventions as :mod:`~assembly_sim.datasets.procedural.tables`.
"""

from __future__ import annotations

import numpy as np

from assembly_sim.datasets.procedural import shapes
from assembly_sim.datasets.procedural.benches import side_frames
from assembly_sim.datasets.procedural.builder import Builder, DoesNotFit, Template, fit_budget
from assembly_sim.datasets.procedural.components import LEG_STYLES, leg_shape
from assembly_sim.datasets.procedural.tables import add_top, table_dims
from assembly_sim.geometry import primitives as prim
from assembly_sim.geometry import solids


def leg_frames(rng: np.random.Generator, max_parts: int) -> Builder:
    """A top on two leg frames (welded rectangles, or bent U-tubes) joined by a beam under the
    top or a low stretcher."""
    c = table_dims(rng, width=(0.8, 1.8))
    b = Builder()
    if max_parts < 3:
        raise DoesNotFit(f"a leg-frame table needs 3 parts, max_parts={max_parts}")
    link = str(rng.choice(["beam", "stretcher", "none"], p=[0.4, 0.3, 0.3])) if max_parts >= 4 else "none"
    top, _ = add_top(b, rng, c, str(rng.choice(["box", "rounded"])), min(0.15, 0.3 * c.D))
    h = c.H - c.tt
    fd = c.D - 2 * rng.uniform(0.02, 0.08)
    tube = rng.random() < 0.45
    if tube and link == "stretcher" and max_parts < 5:
        link = "beam"
    if tube:
        tw = max(rng.uniform(0.03, 0.05), c.tmin)
        corner = rng.uniform(0.15, 0.3)
        r = tw / 2 + tw * rng.uniform(0.6, 2.0)
        u = fd / 2 - tw / 2
        path = np.array([[-u, 0.0], [-u, h - tw / 2], [u, h - tw / 2], [u, 0.0]])
        shape, ft = shapes.bent_tube(path, tw, tw, "yz", r, corner), tw
        flat = tw * (1 - 2 * corner) * 0.9  # the tube's flat side, where a bar can butt against it
        beam = (tw, flat)
    else:
        ft = max(rng.uniform(0.03, 0.05), c.tmin)
        s = max(rng.uniform(0.04, 0.07), c.tmin)
        rh = max(rng.uniform(0.05, 0.09), c.tmin)
        band = (0.0, max(rng.uniform(0.03, 0.06), c.tmin)) if rng.random() < 0.5 else None
        if band is None:
            z1 = rng.uniform(0.12, 0.25) * h
            band = (z1, z1 + max(rng.uniform(0.03, 0.05), c.tmin))
        outline, holes = shapes.ladder(-fd / 2, fd / 2, s, (h, h), [(h - rh, h), band])
        shape = solids.profile(outline, ft, "yz", holes)
        beam = (rh, fd - 2 * s)
    xf = c.W / 2 - rng.uniform(0.05, 0.2) - ft / 2
    frames = side_frames(b, shape, xf, "leg_frame", joins=(top,))
    inner = 2 * xf - ft
    if link == "beam":
        bh = min(max(rng.uniform(0.04, 0.07), c.tmin), beam[0])
        bd = min(max(rng.uniform(0.03, 0.06), c.tmin), beam[1])
        b.add(prim.box((inner, bd, bh)), "beam", at=(0, 0, h - bh / 2), joins=[*frames, top])
    elif link == "stretcher" and tube:
        # Front and back bars between the legs' flat inner sides.
        bar = prim.box((inner, max(flat, c.tmin), max(rng.uniform(0.025, 0.04), c.tmin)))
        z = rng.uniform(0.2, 0.45) * h
        for sy in (-1, 1):
            b.add(bar, "stretcher", at=(0, sy * u, z), joins=frames)
    elif link == "stretcher":
        # Between the frames' lower rails (a foot rail on the floor, or a rail higher up).
        bh = 0.8 * (band[1] - band[0])
        b.add(
            prim.box((inner, max(rng.uniform(0.025, 0.04), c.tmin), bh)),
            "stretcher",
            at=(0, 0, 0.5 * (band[0] + band[1])),
            joins=frames,
        )
    b.params.update(frame="tube" if tube else "ring", link=link)
    return b


def x_frames(rng: np.random.Generator, max_parts: int) -> Builder:
    """A top on two X-shaped ends joined by a stretcher through their crossings; optional second
    stretcher under the top between the X's upper arms."""
    c = table_dims(rng, width=(1.0, 1.8), height=(0.62, 0.78))
    b = Builder()
    if max_parts < 4:
        raise DoesNotFit(f"an X-frame table needs 4 parts, max_parts={max_parts}")
    top, _ = add_top(b, rng, c, str(rng.choice(["box", "rounded"])), min(0.15, 0.3 * c.D))
    h = c.H - c.tt
    ft = max(rng.uniform(0.035, 0.055), c.tmin)
    lw = max(rng.uniform(0.05, 0.08), c.tmin)
    foot = c.D * rng.uniform(0.33, 0.44)
    top_u = foot * rng.uniform(0.75, 1.0)
    xe = c.W / 2 - rng.uniform(0.08, 0.2) - ft / 2
    frames = side_frames(
        b, solids.profile(shapes.x_frame(foot, top_u, h, lw), ft, "yz"), xe, "x_frame", joins=(top,)
    )
    slope = (foot + top_u) / h
    sh = min(max(rng.uniform(0.04, 0.06), c.tmin), 0.9 * lw / (1 + slope))
    b.add(prim.box((2 * xe - ft, sh, sh)), "stretcher", at=(0, 0, h * foot / (foot + top_u)), joins=frames)
    b.params.update(foot=foot, top=top_u)
    return b


def bent(rng: np.random.Generator, max_parts: int) -> Builder:
    """A bent-panel table: top and sides (or top, one side and a foot) bent from one sheet, with
    a shelf between the sides or on the foot; optional second shelf."""
    c = table_dims(rng, width=(0.5, 1.2), depth_ratio=(0.4, 0.7), height=(0.4, 0.65))
    b = Builder()
    if max_parts < 2:
        raise DoesNotFit(f"a bent-panel table needs 2 parts, max_parts={max_parts}")
    second = rng.random() < 0.35 and max_parts >= 3
    t = max(rng.uniform(0.012, 0.025), c.tmin)
    r = t / 2 + rng.uniform(0.01, 0.06)
    u = c.W / 2 - t / 2
    c_shape = rng.random() < 0.35 and max_parts >= 3
    if c_shape:
        path = np.array([[-u, t / 2], [u, t / 2], [u, c.H - t / 2], [-u, c.H - t / 2]])
    else:
        path = np.array([[-u, 0.0], [-u, c.H - t / 2], [u, c.H - t / 2], [u, 0.0]])
    panel = b.add(shapes.bent_tube(path, t, c.D, "xz", r, 0.0), "bent_panel")
    st = max(rng.uniform(0.015, 0.025), c.tmin)
    inner = 2 * (u - t / 2)
    lo, hi = (t + 0.0, c.H - t - r - 0.05) if c_shape else (0.08, c.H - t - r - 0.05)
    zs = [rng.uniform(lo + 0.02, lo + 0.3 * (hi - lo))] if not c_shape else []
    if second or c_shape:
        zs.append(rng.uniform(lo + 0.45 * (hi - lo), hi - st))
    sd = c.D * rng.uniform(0.7, 1.0)
    if c_shape:
        # A shelf between the side and a short post standing on the foot, clear of the open end.
        pw = max(rng.uniform(0.02, 0.035), c.tmin)
        post = b.add(
            prim.box((pw, sd, zs[0] - t)),
            "post",
            at=(-u + t / 2 + pw / 2 + 0.02, 0, t + (zs[0] - t) / 2),
            joins=[panel],
        )
        x0 = -u + t / 2 + 0.02
        b.add(
            prim.box((u - t / 2 - x0, sd, st)),
            "shelf",
            at=(0.5 * (x0 + u - t / 2), 0, zs[0] + st / 2),
            joins=[panel, post],
        )
    else:
        shelf = prim.box((inner, sd, st))
        for z in zs:
            b.add(shelf, "shelf", at=(0, 0, z + st / 2), joins=[panel])
    b.params.update(shape="c" if c_shape else "u", shelves=len(zs))
    return b


def apron_frame(rng: np.random.Generator, max_parts: int) -> Builder:
    """Legs (often turned) under an apron frame in one part: a rectangular frame under a
    rectangular top, or an annulus under a round top."""
    round_top = rng.random() < 0.35 or max_parts < 6
    c = table_dims(rng, width=(0.7, 1.6), round_top=round_top)
    b = Builder()
    n = 3 if round_top and rng.random() < 0.4 else 4
    n = min(n, max_parts - 2)
    if n < 3:
        raise DoesNotFit(f"an apron-frame table needs 5 parts, max_parts={max_parts}")
    h = c.H - c.tt
    ah = rng.uniform(0.06, 0.1)
    lw = max(rng.uniform(0.045, 0.07), 1.3 * c.tmin)
    style = str(rng.choice(LEG_STYLES, p=[0.15, 0.2, 0.15, 0.15, 0.35]))
    leg = leg_shape(style, lw, lw, h - ah, rng.uniform(0.6, 0.8), profile=int(rng.integers(0, 3)))
    rw = max(lw * rng.uniform(1.0, 1.3), c.tmin)
    if round_top:
        R = c.W / 2
        top = b.add(prim.cylinder(R, c.tt, 48), "top", at=(0, 0, c.H - c.tt / 2))
        ro = R * rng.uniform(0.6, 0.8)
        frame = solids.extrude(prim.circle(ro, 40), [prim.circle(ro - rw, 40)], -ah / 2, ah / 2)
        ring = b.add(frame, "apron_frame", at=(0, 0, h - ah / 2), joins=[top])
        rho = ro - rw / 2
        for k in range(n):
            th = np.pi / 2 + 2 * np.pi * k / n
            b.add(
                leg,
                "leg",
                at=(rho * np.cos(th), rho * np.sin(th), (h - ah) / 2),
                rotation=prim.rotation_z(th),
                joins=[ring],
            )
    else:
        top, _ = add_top(b, rng, c, str(rng.choice(["box", "rounded"])), min(0.12, 0.3 * c.D))
        ov = rng.uniform(0.03, 0.1)
        lr, dr = c.W - 2 * ov, c.D - 2 * ov
        outline = solids.rectangle_ring(-lr / 2, -dr / 2, lr / 2, dr / 2)
        hole = solids.rectangle_ring(-lr / 2 + rw, -dr / 2 + rw, lr / 2 - rw, dr / 2 - rw)
        ring = b.add(
            solids.profile(outline, ah, "xy", [hole]), "apron_frame", at=(0, 0, h - ah / 2), joins=[top]
        )
        x, y = lr / 2 - rw / 2, dr / 2 - rw / 2
        for sy in (-1, 1):
            for sx in (-1, 1):
                b.add(leg, "leg", at=(sx * x, sy * y, (h - ah) / 2), joins=[ring])
    b.params.update(round_top=round_top, legs=n, leg_style=style)
    return b


def panel(rng: np.random.Generator, max_parts: int) -> Builder:
    """Slab-end table: a top on two side panels; optional modesty panel and lower shelf between them."""
    c = table_dims(rng, width=(0.8, 1.6), depth_ratio=(0.45, 0.75))
    b = Builder()
    modesty = rng.random() < 0.5
    shelf = rng.random() < 0.5
    counts = fit_budget(
        3, {"modesty": int(modesty), "shelf": int(shelf)}, [("shelf", 0), ("modesty", 0)], max_parts
    )
    top, _ = add_top(b, rng, c, str(rng.choice(["box", "rounded"])), min(0.08, 0.3 * c.D))
    pt = max(rng.uniform(0.03, 0.06), c.tmin)
    pd = c.D * rng.uniform(0.8, 1.0)
    xp = c.W / 2 - rng.uniform(0.0, 0.06) - pt / 2
    h = c.H - c.tt
    slab_end = prim.box((pt, pd, h))
    if rng.random() < 0.6:
        m, zb = rng.uniform(0.06, 0.12) * pd / 0.5, rng.uniform(0.1, 0.2) * h
        holes = [solids.rectangle_ring(-pd / 2 + m, zb, pd / 2 - m, h - rng.uniform(0.1, 0.2) * h)]
        outline = shapes.arch_end(pd, h, pd * rng.uniform(0.3, 0.6), 0.6 * zb)
        slab_end = solids.profile(outline, pt, "yz", holes).transformed(None, (0, 0, -h / 2))
    sides = [b.add(slab_end, "side_panel", at=(sx * xp, 0, h / 2), joins=[top]) for sx in (-1, 1)]
    inner = 2 * xp - pt
    mh = rng.uniform(0.2, 0.45) * h
    if counts["modesty"]:
        mt = max(rng.uniform(0.018, 0.03), c.tmin)
        ym = pd / 2 - rng.uniform(0.0, 0.1) - mt / 2
        b.add(prim.box((inner, mt, mh)), "modesty_panel", at=(0, ym, h - mh / 2), joins=[top, *sides])
    if counts["shelf"]:
        st = max(rng.uniform(0.018, 0.03), c.tmin)
        zs = rng.uniform(0.08, min(0.3, 1.0 - mh / h - 0.1)) * h
        sd = pd * rng.uniform(0.6, 0.9)
        b.add(prim.box((inner, sd, st)), "shelf", at=(0, -pd / 2 + sd / 2, zs + st / 2), joins=sides)
    b.params.update(modesty=bool(counts["modesty"]), shelf=bool(counts["shelf"]))
    return b


TEMPLATES: dict[str, Template] = {
    "panel": Template(panel, 3),
    "leg_frames": Template(leg_frames, 3),
    "x_frames": Template(x_frames, 4),
    "bent": Template(bent, 2),
    "apron_frame": Template(apron_frame, 5),
}
