"""Bench templates (the first five): slatted benches on side frames, bent-tube benches, garden
benches with arms and a back, shoe benches and storage benches.

A bench is ``L`` long (x), its seat ``D`` deep (y) with its top at ``H``; the front faces -Y.
Side frames are single concave parts (stiles and rails in one outline, see
:func:`~assembly_sim.datasets.procedural.shapes.ladder`), as in real products. The rest of the
bench templates are in :mod:`~assembly_sim.datasets.procedural.benches_more`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from assembly_sim.datasets.procedural import shapes
from assembly_sim.datasets.procedural.builder import Builder, DoesNotFit, Template, min_thickness
from assembly_sim.datasets.procedural.components import board, four, slab
from assembly_sim.geometry import primitives as prim
from assembly_sim.geometry import solids


@dataclass
class Bench:
    """Overall bench dimensions (metres) and the derived thickness and clearance limits."""

    L: float
    D: float
    H: float
    tmin: float
    clear: float


def dims(
    rng: np.random.Generator,
    length: tuple[float, float] = (0.9, 1.6),
    depth: tuple[float, float] = (0.3, 0.45),
    height: tuple[float, float] = (0.4, 0.48),
    total_height: float = 0.0,
) -> Bench:
    """Random bench dimensions; ``total_height`` (a back's top) sizes the thickness limit."""
    L, D, H = rng.uniform(*length), rng.uniform(*depth), rng.uniform(*height)
    tmin = min_thickness(L, D + 0.1, max(H, total_height))
    return Bench(L, D, H, tmin, tmin)


def slat_layout(rng: np.random.Generator, c: Bench, depth: float, n: int) -> tuple[int, float, float]:
    """``(slats, width, gap)`` for ``n`` slats (fewer if they would get thin) across ``depth``."""
    gap = max(rng.uniform(0.008, 0.016), c.clear)
    n = max(1, min(n, int((depth + gap) // (2.5 * c.tmin + gap))))
    return n, (depth - (n - 1) * gap) / n, gap


def add_slats(
    b: Builder,
    length: float,
    depth: float,
    n: int,
    gap: float,
    thickness: float,
    top: float,
    joins: list[int],
    label: str = "slat",
    y0: float = 0.0,
) -> list[int]:
    """``n`` separate slats ``length`` long filling ``depth`` (centred on ``y0``), tops at ``top``."""
    w = (depth - (n - 1) * gap) / n
    slat = prim.box((length, w, thickness))
    return [
        b.add(slat, label, at=(0, y0 - depth / 2 + w / 2 + k * (w + gap), top - thickness / 2), joins=joins)
        for k in range(n)
    ]


def side_frames(
    b: Builder, shape: prim.Mesh, x: float, label: str = "side_frame", joins: tuple[int, ...] = ()
) -> list[int]:
    """The same frame ``shape`` (drawn at x = 0) placed at ``x = -x`` and ``x = +x``."""
    return [b.add(shape, label, at=(sx * x, 0, 0), joins=joins) for sx in (-1, 1)]


def slatted(rng: np.random.Generator, max_parts: int) -> Builder:
    """Slatted seat (one part on battens, or separate slats) resting on two side frames of legs
    and rails; optional stretcher between the frames' lower rails."""
    c = dims(rng)
    b = Builder()
    separate = rng.random() < 0.35
    lower = rng.random() < 0.75
    stretch = lower and rng.random() < 0.8
    st = max(rng.uniform(0.018, 0.028), c.tmin)
    n, w, gap = slat_layout(rng, c, c.D, int(rng.integers(3, 10)))
    if max_parts < 3:
        raise DoesNotFit(f"a slatted bench needs 3 parts, max_parts={max_parts}")
    if separate:
        while 2 + n + stretch > max_parts and (stretch or n > 3):
            stretch, n = (False, n) if stretch else (False, n - 1)
        n, w, gap = slat_layout(rng, c, c.D, n)
        separate = 2 + n + stretch <= max_parts
    stretch = stretch and (2 + n if separate else 3) + 1 <= max_parts
    ft = max(rng.uniform(0.03, 0.045), c.tmin)
    s = max(rng.uniform(0.035, 0.055), c.tmin)
    fd = c.D - w * rng.uniform(0.0, 0.9)
    hf = c.H - st
    rh = max(rng.uniform(0.05, 0.08), c.tmin)
    rails = [(hf - rh, hf)]
    lh = max(rng.uniform(0.03, 0.05), c.tmin)
    z1 = rng.uniform(0.08, 0.16)
    if lower:
        rails.append((z1, z1 + lh))
    xf = c.L / 2 - rng.uniform(0.04, 0.16) - ft / 2
    frames = side_frames(b, frame(fd, s, hf, rails, ft), xf)
    if separate:
        add_slats(b, c.L, c.D, n, gap, st, c.H, frames)
    else:
        bw = max(rng.uniform(0.025, 0.04), c.tmin)
        xb = xf - ft / 2 - bw / 2
        battens = [-xb, xb] + ([0.0] if c.L > 1.25 else [])
        seat = shapes.slatted_board(
            c.L, c.D, n, gap, st, battens, bw, rh * rng.uniform(0.6, 0.95), fd - 2 * rng.uniform(0.0, 0.01)
        )
        b.add(seat, "seat", at=(0, 0, c.H), joins=frames)
    if stretch:
        sd = max(rng.uniform(0.02, 0.04), c.tmin)
        b.add(
            prim.box((2 * xf - ft, sd, lh * rng.uniform(0.6, 1.0))),
            "stretcher",
            at=(0, 0, z1 + lh / 2),
            joins=frames,
        )
    b.params.update(seat="slats" if separate else "board", slats=n, lower_rail=lower, stretcher=stretch)
    return b


def tube(rng: np.random.Generator, max_parts: int) -> Builder:
    """Seat (planks, a board or a slatted board) on two inverted-U bent square tubes; optional
    front and back stretchers between the legs and a shelf on them."""
    c = dims(rng)
    b = Builder()
    tw = max(rng.uniform(0.025, 0.04), c.tmin)
    r = tw / 2 + tw * rng.uniform(0.6, 1.6)
    st = max(rng.uniform(0.02, 0.035), c.tmin)
    style = str(rng.choice(["slats", "board", "slatted"], p=[0.45, 0.25, 0.3]))
    n, w, gap = slat_layout(
        rng, c, c.D, int(rng.integers(2, 6)) if style == "slats" else int(rng.integers(4, 8))
    )
    n_stretch = int(rng.choice([0, 2], p=[0.3, 0.7]))
    shelf = n_stretch == 2 and rng.random() < 0.5
    while 2 + (n if style == "slats" else 1) + n_stretch + shelf > max_parts:
        if shelf:
            shelf = False
        elif n_stretch:
            n_stretch = 0
        elif style == "slats" and n > 2:
            n -= 1
        elif style == "slats":
            style = "board"
        else:
            raise DoesNotFit(f"a tube bench needs 3 parts, max_parts={max_parts}")
    if style == "slats":
        n, w, gap = slat_layout(rng, c, c.D, n)
    # The top's straight stretch spans all but less than a slat of the seat, so every slat rests on it.
    straight = c.D - w * rng.uniform(0.0, 0.8)
    fd = straight + tw + 2 * r
    hf = c.H - st
    xf = c.L / 2 - rng.uniform(0.05, 0.18) - tw / 2
    u = fd / 2 - tw / 2
    path = np.array([[-u, 0.0], [-u, hf - tw / 2], [u, hf - tw / 2], [u, 0.0]])
    corner = rng.uniform(0.15, 0.35)
    frames = side_frames(b, shapes.bent_tube(path, tw, tw, "yz", r, corner), xf, "tube_frame")
    if style == "slats":
        add_slats(b, c.L, c.D, n, gap, st, c.H, frames)
    elif style == "board":
        b.add(board(rng, c.L, c.D, st, 0.02), "seat", at=(0, 0, c.H - st / 2), joins=frames)
    else:
        bw = tw * rng.uniform(1.0, 1.6)
        bh = max(rng.uniform(0.02, 0.04), c.tmin)
        seat = shapes.slatted_board(c.L, c.D, n, gap, st * 0.8, [-xf, xf], bw, bh, straight)
        b.add(seat, "seat", at=(0, 0, c.H + bh - 0.2 * st), joins=frames)
    if n_stretch:
        flat = tw * (1 - 2 * corner * 0.999)
        sw = max(min(flat * rng.uniform(0.6, 0.95), flat), c.tmin)
        sh = max(rng.uniform(0.6, 1.0) * tw, c.tmin)
        zs = rng.uniform(0.12, 0.3) * hf
        bar = prim.box((2 * xf - tw, sw, sh))
        bars = [b.add(bar, "stretcher", at=(0, sy * u, zs), joins=frames) for sy in (-1, 1)]
        if shelf:
            sg = max(rng.uniform(0.01, 0.03), c.clear)
            b.add(
                prim.box((2 * xf - tw - 2 * sg, 2 * u, max(st * 0.8, c.tmin))),
                "shelf",
                at=(0, 0, zs + sh / 2 + max(st * 0.8, c.tmin) / 2),
                joins=bars,
            )
    b.params.update(seat=style, slats=n if style != "board" else 0, stretchers=n_stretch, shelf=shelf)
    return b


def garden(rng: np.random.Generator, max_parts: int) -> Builder:
    """Garden bench: two side frames (legs, seat rail, arm, back post in one part), a slatted seat
    and a slatted back between them; optional low stretcher."""
    hb = rng.uniform(0.75, 0.95)
    c = dims(rng, length=(1.0, 1.6), depth=(0.4, 0.5), height=(0.4, 0.46), total_height=hb)
    b = Builder()
    stretch = rng.random() < 0.6 and max_parts >= 5
    if max_parts < 4:
        raise DoesNotFit(f"a garden bench needs 4 parts, max_parts={max_parts}")
    ft = max(rng.uniform(0.035, 0.05), c.tmin)
    s = max(rng.uniform(0.04, 0.06), c.tmin)
    st = max(rng.uniform(0.018, 0.028), c.tmin)
    bh = max(rng.uniform(0.03, 0.05), c.tmin)
    rh = st + bh + rng.uniform(0.0, 0.02)
    ha = c.H + rng.uniform(0.18, 0.26)
    ah = max(rng.uniform(0.035, 0.05), c.tmin)
    fd = c.D
    rails = [(c.H - rh, c.H), (ha - ah, ha)]
    lh = max(rng.uniform(0.03, 0.05), c.tmin)
    z1 = rng.uniform(0.08, 0.15)
    if stretch:
        rails.append((z1, z1 + lh))
    outline, holes = shapes.ladder(-fd / 2, fd / 2, s, (ha, hb), rails)
    xf = c.L / 2 - ft / 2
    frames = side_frames(b, solids.profile(outline, ft, "yz", holes), xf)
    inner = 2 * (xf - ft / 2)
    bt = min(max(rng.uniform(0.5, 0.8) * s, c.tmin), s)
    yb = fd / 2 - s + rng.uniform(0.0, s - bt)
    # Seat: slats between the frames on end battens flush with the frames' seat rails.
    sd = yb - c.clear - (-fd / 2) - rng.uniform(0.0, 0.02)
    n, _, gap = slat_layout(rng, c, sd, int(rng.integers(4, 8)))
    bw = max(rng.uniform(0.03, 0.045), c.tmin)
    y0 = yb - c.clear - sd / 2
    seat = shapes.slatted_board(inner, sd, n, gap, st, [-(inner / 2 - bw / 2), inner / 2 - bw / 2], bw, bh)
    b.add(seat, "seat", at=(0, y0, c.H), joins=frames)
    # Back: horizontal slats between two end stiles, standing in the back posts' depth.
    z0 = c.H + max(rng.uniform(0.04, 0.1), c.clear)
    k = int(rng.integers(2, 5))
    bs = max(rng.uniform(0.04, 0.06), c.tmin)
    band = hb - z0
    kh = max(min(rng.uniform(0.05, 0.1), (band - (k - 1) * c.clear) / k), c.tmin)
    pitch = (band - kh) / (k - 1) if k > 1 else 0.0
    slats = [(z0 + j * pitch, z0 + j * pitch + kh) for j in range(k - 1)] + [(hb - kh, hb)]
    lo = min(r0 for r0, _ in slats)
    outline, holes = shapes.ladder(-inner / 2, inner / 2, bs, (hb, hb), slats, v0=lo)
    b.add(solids.profile(outline, bt, "xz", holes), "back", at=(0, yb + bt / 2, 0), joins=frames)
    if stretch:
        b.add(
            prim.box((inner, max(rng.uniform(0.02, 0.04), c.tmin), lh * rng.uniform(0.6, 1.0))),
            "stretcher",
            at=(0, 0, z1 + lh / 2),
            joins=frames,
        )
    b.params.update(seat_slats=n, back_slats=k, stretcher=stretch)
    return b


def shoe(rng: np.random.Generator, max_parts: int) -> Builder:
    """Shoe bench: two ladder frames, one to three slatted shelves between them, a seat on top."""
    c = dims(rng, length=(0.6, 1.2), depth=(0.28, 0.4), height=(0.45, 0.55))
    b = Builder()
    k = min(int(rng.integers(1, 4)), max_parts - 3)
    if k < 0:
        raise DoesNotFit(f"a shoe bench needs 3 parts, max_parts={max_parts}")
    st = max(rng.uniform(0.018, 0.03), c.tmin)
    ft = max(rng.uniform(0.03, 0.045), c.tmin)
    s = max(rng.uniform(0.03, 0.045), c.tmin)
    hf = c.H - st
    sh = max(rng.uniform(0.016, 0.022), c.tmin)
    bh = max(rng.uniform(0.02, 0.035), c.tmin)
    rh = sh + bh + rng.uniform(0.0, 0.01)
    top_rail = max(rng.uniform(0.04, 0.07), c.tmin)
    base = rng.uniform(0.05, 0.12)
    space = hf - top_rail - base
    pitch = space / max(k, 1)
    shelf_tops = [base + j * pitch + rh for j in range(k)]
    rails = [(hf - top_rail, hf)] + [(zt - rh, zt) for zt in shelf_tops]
    xf = c.L / 2 - ft / 2
    frames = side_frames(b, frame(c.D, s, hf, rails, ft), xf)
    inner = 2 * (xf - ft / 2)
    b.add(
        slab(c.L + 2 * rng.uniform(0.0, 0.03), c.D, st, rng.uniform(0.0, 0.015)),
        "seat",
        at=(0, 0, c.H - st / 2),
        joins=frames,
    )
    n, _, gap = slat_layout(rng, c, c.D, int(rng.integers(3, 6)))
    bw = max(rng.uniform(0.025, 0.04), c.tmin)
    shelf = shapes.slatted_board(
        inner, c.D, n, gap, sh, [-(inner / 2 - bw / 2), inner / 2 - bw / 2], bw, bh, c.D - 2 * s
    )
    for zt in shelf_tops:
        b.add(shelf, "shelf", at=(0, 0, zt), joins=frames)
    b.params.update(shelves=k, shelf_slats=n)
    return b


def storage_bench(rng: np.random.Generator, max_parts: int) -> Builder:
    """Storage bench: a hollow box with a lid on it; optional feet, cushion and front handles."""
    c = dims(rng, length=(0.7, 1.3), depth=(0.35, 0.5), height=(0.4, 0.5))
    b = Builder()
    feet = rng.random() < 0.4
    cushion = rng.random() < 0.35
    handles = int(rng.choice([0, 1, 2], p=[0.5, 0.25, 0.25]))
    while 2 + 4 * feet + cushion + handles > max_parts:
        if handles:
            handles = 0
        elif cushion:
            cushion = False
        else:
            feet = False
    if max_parts < 2:
        raise DoesNotFit(f"a storage bench needs 2 parts, max_parts={max_parts}")
    hf = rng.uniform(0.05, 0.12) if feet else 0.0
    lt = max(rng.uniform(0.02, 0.035), c.tmin)
    ch = max(rng.uniform(0.05, 0.09), c.tmin) if cushion else 0.0
    hbx = c.H - ch - lt - hf
    wall = max(rng.uniform(0.015, 0.022), c.tmin)
    body = b.add(solids.open_box((c.L, c.D, hbx), wall), "body", at=(0, 0, hf + hbx / 2))
    ol = rng.uniform(0.0, 0.025)
    lid = b.add(prim.box((c.L + 2 * ol, c.D + 2 * ol, lt)), "lid", at=(0, 0, hf + hbx + lt / 2), joins=[body])
    if cushion:
        m = rng.uniform(0.0, 0.04)
        b.add(
            slab(c.L - 2 * m, c.D - 2 * m, ch, rng.uniform(0.01, 0.03)),
            "cushion",
            at=(0, 0, c.H - ch / 2),
            joins=[lid],
        )
    if feet:
        fw = max(rng.uniform(0.04, 0.07), c.tmin)
        shape = prim.box((fw, fw, hf)) if rng.random() < 0.5 else prim.cone_frustum(0.35 * fw, fw / 2, hf, 16)
        inset = rng.uniform(0.01, 0.04)
        four(b, shape, "foot", c.L / 2 - inset - fw / 2, c.D / 2 - inset - fw / 2, hf / 2, [body])
    if handles:
        bar = max(rng.uniform(0.01, 0.016), c.tmin)
        hl = rng.uniform(0.1, 0.16)
        handle = shapes.bar_handle(hl, max(rng.uniform(0.025, 0.035), 1.6 * bar), bar)
        zh = hf + hbx * rng.uniform(0.55, 0.75)
        xs = [0.0] if handles == 1 else [-c.L / 4, c.L / 4]
        for x in xs:
            b.add(handle, "handle", at=(x, -c.D / 2, zh), joins=[body])
    b.params.update(feet=feet, cushion=cushion, handles=handles)
    return b


def frame(
    depth: float, stile: float, top: float, rails: list, thickness: float, plane: str = "yz"
) -> prim.Mesh:
    """A flat frame ``depth`` wide of two stiles and ``rails`` (:func:`shapes.ladder`), centred on u = 0."""
    outline, holes = shapes.ladder(-depth / 2, depth / 2, stile, (top, top), rails)
    return solids.profile(outline, thickness, plane, holes)


TEMPLATES: dict[str, Template] = {
    "slatted": Template(slatted, 3),
    "tube": Template(tube, 3),
    "garden": Template(garden, 4),
    "shoe": Template(shoe, 3),
    "storage_bench": Template(storage_bench, 2),
}
