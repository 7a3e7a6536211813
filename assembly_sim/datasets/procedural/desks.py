"""Desk templates (the first five): desks on side frames, on a drawer pedestal, on slab ends with
windows, corner (L-shaped) desks and desks with a hutch.

A desk's top is ``W`` wide (x), ``D`` deep (y), its upper face at ``H``; the user sits at the
front (-Y). Side frames are single concave parts: a welded rectangular frame (legs, top and foot
rails) or a C of bent square tube (foot, upright at the back, arm under the top). The other desk
templates are in :mod:`~assembly_sim.datasets.procedural.desks_more`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from assembly_sim.datasets.procedural import shapes
from assembly_sim.datasets.procedural.benches import side_frames
from assembly_sim.datasets.procedural.builder import Builder, DoesNotFit, Template, min_thickness
from assembly_sim.datasets.procedural.components import board
from assembly_sim.geometry import primitives as prim
from assembly_sim.geometry import solids


@dataclass
class Desk:
    """Overall desk dimensions (metres) and the derived thickness and clearance limits."""

    W: float
    D: float
    H: float
    tt: float
    tmin: float
    clear: float


def dims(
    rng: np.random.Generator,
    width: tuple[float, float] = (1.0, 1.6),
    depth: tuple[float, float] = (0.5, 0.75),
    height: tuple[float, float] = (0.72, 0.76),
    total_height: float = 0.0,
) -> Desk:
    """Random desk dimensions; ``total_height`` (a hutch's top) sizes the thickness limit."""
    W, D, H = rng.uniform(*width), rng.uniform(*depth), rng.uniform(*height)
    tmin = min_thickness(W, D, max(H, total_height))
    return Desk(W, D, H, max(rng.uniform(0.018, 0.035), tmin), tmin, tmin)


@dataclass
class Frame:
    """A desk side frame as built by :func:`side_frame`.

    Attributes:
        shape: the part, drawn at x = 0.
        thickness: its extent in x.
        back: ``(y_lo, y_hi, z_lo, z_hi)`` of its flat rear upright, where a modesty panel or a
            cross bar can butt against its inner face.
        style: ``"ring"`` or ``"c_tube"``.
    """

    shape: prim.Mesh
    thickness: float
    back: tuple[float, float, float, float]
    style: str


def side_frame(rng: np.random.Generator, c: Desk, depth: float, height: float, style: str) -> Frame:
    """A side frame ``depth`` deep (y, centred) and ``height`` tall standing on the floor."""
    if style == "ring":
        ft = max(rng.uniform(0.025, 0.045), c.tmin)
        s = max(rng.uniform(0.035, 0.06), c.tmin)
        rh = max(rng.uniform(0.04, 0.07), c.tmin)
        rails = [(height - rh, height)]
        if rng.random() < 0.7:
            rails.append((0.0, max(rng.uniform(0.03, 0.06), c.tmin)))
        outline, holes = shapes.ladder(-depth / 2, depth / 2, s, (height, height), rails)
        return Frame(
            solids.profile(outline, ft, "yz", holes), ft, (depth / 2 - s, depth / 2, 0.0, height), style
        )
    tw = max(rng.uniform(0.03, 0.05), c.tmin)
    r = tw / 2 + tw * rng.uniform(0.5, 1.5)
    corner = rng.uniform(0.15, 0.3)
    u = depth / 2 - tw / 2
    path = np.array([[-u, tw / 2], [u, tw / 2], [u, height - tw / 2], [-u, height - tw / 2]])
    flat = tw * (1 - 2 * corner) / 2 * 0.999
    back = (u - flat, u + flat, tw + r, height - tw - r)
    return Frame(shapes.bent_tube(path, tw, tw, "yz", r, corner), tw, back, style)


def connector(
    b: Builder, rng: np.random.Generator, c: Desk, f: Frame, xf: float, frames: list[int], top: int
) -> int:
    """A modesty panel (or a cross bar) between two frames at ``x = +-xf``, against their rear uprights."""
    y0, y1, z0, z1 = f.back
    inner = 2 * xf - f.thickness
    mt = min(max(rng.uniform(0.015, 0.022), c.tmin), y1 - y0)
    y = y1 - mt / 2 - rng.uniform(0.0, y1 - y0 - mt)
    if rng.random() < 0.6:
        h = min(rng.uniform(0.2, 0.4), z1 - z0 - 0.05)
        zt = z1 - rng.uniform(0.0, 0.05) if f.style == "c_tube" else c.H - c.tt
        joins = frames + ([top] if abs(zt - (c.H - c.tt)) < 1e-12 else [])
        return b.add(prim.box((inner, mt, h)), "modesty_panel", at=(0, y, zt - h / 2), joins=joins)
    h = max(rng.uniform(0.03, 0.06), c.tmin)
    z = rng.uniform(z0 + h, z1 - h)
    return b.add(prim.box((inner, mt, h)), "cross_bar", at=(0, y, z), joins=frames)


def frame(rng: np.random.Generator, max_parts: int) -> Builder:
    """Top on two side frames (welded rings or bent C tubes) joined by a modesty panel or bar."""
    c = dims(rng)
    b = Builder()
    if max_parts < 4:
        raise DoesNotFit(f"a frame desk needs 4 parts, max_parts={max_parts}")
    style = str(rng.choice(["ring", "c_tube"]))
    top = b.add(board(rng, c.W, c.D, c.tt, 0.03), "top", at=(0, 0, c.H - c.tt / 2))
    depth = c.D - 2 * rng.uniform(0.0, 0.05)
    f = side_frame(rng, c, depth, c.H - c.tt, style)
    xf = c.W / 2 - rng.uniform(0.02, 0.12) - f.thickness / 2
    frames = side_frames(b, f.shape, xf, joins=(top,))
    connector(b, rng, c, f, xf, frames, top)
    b.params.update(frame=style)
    return b


def drawer_cabinet(
    b: Builder,
    rng: np.random.Generator,
    c: Desk,
    x0: float,
    x1: float,
    depth: float,
    height: float,
    k: int,
    handles: bool,
) -> int:
    """A cabinet of ``k`` drawers on the floor in ``[x0, x1]``, ``depth`` deep from the front
    ``y = -depth/2``; returns its top panel (a desk top at ``height`` rests on it).

    Open drawer boxes rest on the bottom and on rails; their fronts overlay the sides halfway
    and stop a gap short of the rails, which stay visible between them.
    """
    t = max(rng.uniform(0.016, 0.022), c.tmin)
    w = x1 - x0
    xc = 0.5 * (x0 + x1)
    side = prim.box((t, depth, height - t))
    sides = [b.add(side, "side", at=(x, 0, (height - t) / 2)) for x in (x0 + t / 2, x1 - t / 2)]
    cab_top = b.add(prim.box((w, depth, t)), "cabinet_top", at=(xc, 0, height - t / 2), joins=sides)
    bottom = b.add(prim.box((w - 2 * t, depth, t)), "bottom", at=(xc, 0, t / 2), joins=sides)
    g = c.clear
    free = height - 2 * t - (k - 1) * t
    heights = free * np.ones(k) / k
    rail = prim.box((w - 2 * t, depth - g, t))
    wall = max(rng.uniform(0.008, 0.012), c.tmin / 2)
    tf = max(rng.uniform(0.016, 0.022), c.tmin)
    bar = max(rng.uniform(0.01, 0.014), c.tmin)
    handle = shapes.bar_handle(min(rng.uniform(0.08, 0.14), 0.4 * w), max(0.025, 1.6 * bar), bar)
    below, z = bottom, t
    for j in range(k):
        hb = heights[j] - g
        box = solids.open_box((w - 2 * t - 2 * g, depth - g, hb), wall)
        d = b.add(box, "drawer_box", at=(xc, -g / 2, z + hb / 2), joins=[below])
        z0, z1 = z + g, z + heights[j] - g
        front = b.add(
            prim.box((w - t, tf, z1 - z0)),
            "drawer_front",
            at=(xc, -depth / 2 - tf / 2, 0.5 * (z0 + z1)),
            joins=[d, *sides],
        )
        if handles:
            b.add(handle, "handle", at=(xc, -depth / 2 - tf, 0.5 * (z0 + z1)), joins=[front])
        if j < k - 1:
            below = b.add(rail, "rail", at=(xc, -g / 2, z + heights[j] + t / 2), joins=sides)
        z += heights[j] + t
    return cab_top


def pedestal(rng: np.random.Generator, max_parts: int) -> Builder:
    """Top on a drawer cabinet at one end and a side frame (or a slab end) at the other."""
    c = dims(rng, width=(1.0, 1.5))
    b = Builder()
    k = int(rng.integers(2, 5))
    handles = rng.random() < 0.5
    while 1 + 4 + 3 * k - 1 + k * handles + 1 > max_parts:
        if handles:
            handles = False
        elif k > 1:
            k -= 1
        else:
            raise DoesNotFit(f"a pedestal desk needs 8 parts, max_parts={max_parts}")
    top = b.add(board(rng, c.W, c.D, c.tt, 0.02), "top", at=(0, 0, c.H - c.tt / 2))
    h = c.H - c.tt
    cw = rng.uniform(0.35, 0.45)
    depth = c.D - rng.uniform(0.02, 0.08)
    right = rng.random() < 0.5
    x_out = c.W / 2 - rng.uniform(0.0, 0.03)
    x0, x1 = (x_out - cw, x_out) if right else (-x_out, -x_out + cw)
    b.join(drawer_cabinet(b, rng, c, x0, x1, depth, h, k, handles), top)
    sign = -1 if right else 1
    if rng.random() < 0.6:
        f = side_frame(rng, c, c.D - 2 * rng.uniform(0.0, 0.05), h, "ring")
        xf = c.W / 2 - rng.uniform(0.02, 0.1) - f.thickness / 2
        b.add(f.shape, "side_frame", at=(sign * xf, 0, 0), joins=[top])
    else:
        et = max(rng.uniform(0.02, 0.035), c.tmin)
        end = shapes.arch_end(depth, h, depth * rng.uniform(0.4, 0.7), h * rng.uniform(0.05, 0.2))
        b.add(solids.profile(end, et, "yz"), "end_panel", at=(sign * (x_out - et / 2), 0, 0), joins=[top])
    b.params.update(drawers=k, handles=handles, cabinet="right" if right else "left")
    return b


def panel(rng: np.random.Generator, max_parts: int) -> Builder:
    """Top (optionally with a cable hole) on two slab ends with a window cut out of each; modesty
    panel and optional shelf between them."""
    c = dims(rng)
    b = Builder()
    shelf = rng.random() < 0.4 and max_parts >= 5
    if max_parts < 4:
        raise DoesNotFit(f"a panel desk needs 4 parts, max_parts={max_parts}")
    top_shape = board(rng, c.W, c.D, c.tt, 0.02)
    if rng.random() < 0.5:
        r = rng.uniform(0.025, 0.04)
        hole = prim.cylinder(r, 2 * c.tt, 24, center=(c.W / 2 - rng.uniform(0.1, 0.25), c.D / 2 - 0.08, 0.0))
        top_shape = solids.difference(top_shape, hole)
    top = b.add(top_shape, "top", at=(0, 0, c.H - c.tt / 2))
    h = c.H - c.tt
    et = max(rng.uniform(0.025, 0.04), c.tmin)
    ed = c.D - 2 * rng.uniform(0.0, 0.03)
    m = rng.uniform(0.06, 0.12)
    zb = rng.uniform(0.08, 0.2)
    zt = h - rng.uniform(0.08, 0.2)
    window = solids.rectangle_ring(-ed / 2 + m, zb, ed / 2 - m, zt)
    xe = c.W / 2 - rng.uniform(0.0, 0.06) - et / 2
    ends = side_frames(
        b,
        solids.profile(shapes.arch_end(ed, h, ed * rng.uniform(0.3, 0.6), zb * 0.6), et, "yz", [window]),
        xe,
        "end_panel",
        joins=(top,),
    )
    inner = 2 * xe - et
    mt = max(rng.uniform(0.016, 0.022), c.tmin)
    mh = rng.uniform(0.2, 0.35) * h
    ym = ed / 2 - rng.uniform(0.0, m - mt) - mt / 2
    b.add(prim.box((inner, mt, mh)), "modesty_panel", at=(0, ym, h - mh / 2), joins=[*ends, top])
    if shelf:
        st = max(rng.uniform(0.016, 0.022), c.tmin)
        zs = rng.uniform(zb * 0.6 + 0.02, max(zb * 0.6 + 0.03, 0.2))
        b.add(
            prim.box((inner, ym - mt / 2 - c.clear + ed / 2, st)),
            "shelf",
            at=(0, (ym - mt / 2 - c.clear - ed / 2) / 2, zs + st / 2),
            joins=ends,
        )
    b.params.update(shelf=shelf)
    return b


def l_desk(rng: np.random.Generator, max_parts: int) -> Builder:
    """Corner desk: an L-shaped top on a side frame at each wing's end and a corner leg;
    optional modesty panel at the back."""
    c = dims(rng, width=(1.2, 1.7), depth=(0.55, 0.7))
    b = Builder()
    modesty = rng.random() < 0.5 and max_parts >= 5
    if max_parts < 4:
        raise DoesNotFit(f"an L desk needs 4 parts, max_parts={max_parts}")
    d2 = c.D if rng.random() < 0.5 else c.D * rng.uniform(0.75, 0.9)
    ret = rng.uniform(0.5, 0.9)
    x_in = c.W / 2 - d2
    outline = np.array(
        [
            [-c.W / 2, -c.D / 2],
            [x_in, -c.D / 2],
            [x_in, -c.D / 2 - ret],
            [c.W / 2, -c.D / 2 - ret],
            [c.W / 2, c.D / 2],
            [-c.W / 2, c.D / 2],
        ]
    )
    h = c.H - c.tt
    top = b.add(solids.extrude(outline, (), h, c.H), "top")
    ov = rng.uniform(0.02, 0.06)
    f = side_frame(rng, c, c.D - 2 * ov, h, "ring")
    left = b.add(f.shape, "side_frame", at=(-c.W / 2 + ov + f.thickness / 2, 0, 0), joins=[top])
    # The return wing's frame: the left frame turned a quarter, shared when the wings are as deep.
    if d2 == c.D:
        shape2 = f.shape
    else:
        shape2 = side_frame(rng, c, d2 - 2 * ov, h, "ring").shape
    b.add(
        shape2,
        "side_frame",
        at=(c.W / 2 - d2 / 2, -c.D / 2 - ret + ov + f.thickness / 2, 0),
        rotation=prim.rotation_z(-np.pi / 2),
        joins=[top],
    )
    lw = max(rng.uniform(0.05, 0.07), 1.3 * c.tmin)
    xl, yl = c.W / 2 - ov - lw / 2, c.D / 2 - ov - lw / 2
    leg = b.add(prim.box((lw, lw, h)), "leg", at=(xl, yl, h / 2), joins=[top])
    if modesty:
        mt = min(max(rng.uniform(0.016, 0.022), c.tmin), f.back[1] - f.back[0], lw)
        x0, x1 = -c.W / 2 + ov + f.thickness, xl - lw / 2
        mh = rng.uniform(0.2, 0.35) * h
        b.add(
            prim.box((x1 - x0, mt, mh)),
            "modesty_panel",
            at=(0.5 * (x0 + x1), c.D / 2 - ov - mt / 2, h - mh / 2),
            joins=[left, leg, top],
        )
    b.params.update(return_depth=ret, modesty=modesty)
    return b


def hutch(rng: np.random.Generator, max_parts: int) -> Builder:
    """Desk on two side frames (or slab ends) with a hutch on its top: two sides, one or two
    shelves and a hutch top; optional hutch back."""
    hh = rng.uniform(0.3, 0.55)
    c = dims(rng, width=(1.0, 1.5), depth=(0.55, 0.7), total_height=0.76 + hh)
    b = Builder()
    n_shelves = int(rng.integers(1, 3))
    back = rng.random() < 0.5
    while 4 + 3 + n_shelves + back > max_parts:
        if back:
            back = False
        elif n_shelves > 1:
            n_shelves = 1
        else:
            raise DoesNotFit(f"a hutch desk needs 8 parts, max_parts={max_parts}")
    top = b.add(board(rng, c.W, c.D, c.tt, 0.02), "top", at=(0, 0, c.H - c.tt / 2))
    h = c.H - c.tt
    style = str(rng.choice(["ring", "c_tube"]))
    f = side_frame(rng, c, c.D - 2 * rng.uniform(0.0, 0.05), h, style)
    xf = c.W / 2 - rng.uniform(0.02, 0.1) - f.thickness / 2
    frames = side_frames(b, f.shape, xf, joins=(top,))
    connector(b, rng, c, f, xf, frames, top)
    t = max(rng.uniform(0.016, 0.022), c.tmin)
    hd = rng.uniform(0.2, 0.32)
    bt = max(rng.uniform(0.006, 0.01), c.tmin) if back else 0.0
    y_back = c.D / 2 - rng.uniform(0.0, 0.02)
    yc = y_back - bt - hd / 2
    hw = c.W - 2 * rng.uniform(0.0, 0.05)
    side = prim.box((t, hd, hh - t))
    sides = [
        b.add(side, "hutch_side", at=(sx * (hw / 2 - t / 2), yc, c.H + (hh - t) / 2), joins=[top])
        for sx in (-1, 1)
    ]
    htop = b.add(prim.box((hw, hd, t)), "hutch_top", at=(0, yc, c.H + hh - t / 2), joins=sides)
    shelf = prim.box((hw - 2 * t, hd, t))
    for j in range(n_shelves):
        z = c.H + (hh - t) * (j + 1) / (n_shelves + 1)
        b.add(shelf, "hutch_shelf", at=(0, yc, z), joins=sides)
    if back:
        bk = b.add(prim.box((hw, bt, hh)), "hutch_back", at=(0, y_back - bt / 2, c.H + hh / 2), joins=[top])
        b.join_flush(bk, [*sides, htop])
    b.params.update(frame=style, hutch_shelves=n_shelves, hutch_back=back)
    return b


TEMPLATES: dict[str, Template] = {
    "frame": Template(frame, 4),
    "pedestal": Template(pedestal, 8),
    "panel": Template(panel, 4),
    "l_desk": Template(l_desk, 4),
    "hutch": Template(hutch, 8),
}
