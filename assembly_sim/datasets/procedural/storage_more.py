"""Storage templates of real products' concave parts: ladder-frame shelves, shelf units with
baskets, trolleys of trays between two frames and stacks of open crates.

Same conventions as :mod:`~assembly_sim.datasets.procedural.storage`.
"""

from __future__ import annotations

import numpy as np

from assembly_sim.datasets.procedural import shapes
from assembly_sim.datasets.procedural.benches import side_frames
from assembly_sim.datasets.procedural.builder import Builder, DoesNotFit, Template, min_thickness
from assembly_sim.datasets.procedural.components import bins
from assembly_sim.datasets.procedural.storage import _dims
from assembly_sim.geometry import primitives as prim
from assembly_sim.geometry import solids

# Turns an open box's opening (local +z) to the front (world -y); its local y becomes world z.
_OPEN_FRONT = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def ladder_shelf(rng: np.random.Generator, max_parts: int) -> Builder:
    """Shelving of two ladder frames (posts and rails, one part each) with a board or slatted
    shelf at each rail."""
    c = _dims(rng, (0.6, 1.2), (0.3, 0.45), (0.8, 1.9))
    b = Builder()
    k = int(np.clip(round(c.H / rng.uniform(0.3, 0.45)), 2, 6))
    k = min(k, max_parts - 2)
    if k < 2:
        raise DoesNotFit(f"a ladder shelf needs 4 parts, max_parts={max_parts}")
    ft = max(rng.uniform(0.025, 0.04), c.tmin)
    s = max(rng.uniform(0.03, 0.05), c.tmin)
    slatted = rng.random() < 0.5
    st = max(rng.uniform(0.016, 0.025), c.tmin)
    bh = max(rng.uniform(0.02, 0.035), c.tmin) if slatted else 0.0
    rh = st + bh + rng.uniform(0.0, 0.015)
    z0 = rng.uniform(0.06, 0.18)
    tops = [z0 + rh + j * (c.H - z0 - rh) / (k - 1) for j in range(k)]
    tops[-1] = c.H
    outline, holes = shapes.ladder(-c.D / 2, c.D / 2, s, (c.H, c.H), [(zt - rh, zt) for zt in tops])
    xf = c.W / 2 - ft / 2
    frames = side_frames(b, solids.profile(outline, ft, "yz", holes), xf, "ladder")
    inner = 2 * xf - ft
    if slatted:
        n = int(rng.integers(3, 6))
        gap = max(rng.uniform(0.01, 0.02), c.clear)
        bw = max(rng.uniform(0.025, 0.04), c.tmin)
        shelf = shapes.slatted_board(
            inner, c.D, n, gap, st, [-(inner / 2 - bw / 2), inner / 2 - bw / 2], bw, bh, c.D - 2 * s
        )
        for zt in tops:
            b.add(shelf, "shelf", at=(0, 0, zt), joins=frames)
    else:
        shelf = prim.box((inner, c.D * rng.uniform(0.9, 1.0), st))
        for zt in tops:
            b.add(shelf, "shelf", at=(0, 0, zt - st / 2), joins=frames)
    b.params.update(shelves=k, slatted=slatted)
    return b


def basket_shelf(rng: np.random.Generator, max_parts: int) -> Builder:
    """A low, wide shelf unit (sides, bottom, top, one or two shelves) with open baskets side by
    side on its levels; optional back."""
    c = _dims(rng, (0.7, 1.5), (0.3, 0.45), (0.5, 1.1))
    b = Builder()
    k = int(rng.integers(1, 3))
    m = int(np.clip(round(c.W / rng.uniform(0.3, 0.45)), 1, 4))
    back = rng.random() < 0.4
    n_bins = int(rng.integers(2, (k + 1) * m + 1))
    while 4 + k + back + n_bins > max_parts:
        if n_bins > 1:
            n_bins -= 1
        elif back:
            back = False
        elif k > 1:
            k -= 1
        else:
            raise DoesNotFit(f"a basket shelf needs 6 parts, max_parts={max_parts}")
    t = c.t
    bt = max(rng.uniform(0.006, 0.012), c.tmin) if back else 0.0
    body_d = c.D - bt
    yc = -bt / 2
    side = prim.box((t, body_d, c.H))
    sides = [b.add(side, "side", at=(sx * (c.W / 2 - t / 2), yc, c.H / 2)) for sx in (-1, 1)]
    zb = rng.uniform(0.03, 0.1)
    panel = prim.box((c.W - 2 * t, body_d, t))
    bottom = b.add(panel, "bottom", at=(0, yc, zb + t / 2), joins=sides)
    top = b.add(panel, "top", at=(0, yc, c.H - t / 2), joins=sides)
    step = (c.H - t - zb) / (k + 1)
    floors = [(bottom, zb + t)]
    for j in range(1, k + 1):
        z = zb + j * step + t / 2
        floors.append((b.add(panel, "shelf", at=(0, yc, z), joins=sides), z + t / 2))
    inner = c.W - 2 * t
    g = c.clear
    wb = (inner - (m + 1) * g) / m
    cells = [(f, -inner / 2 + g + wb / 2 + j * (wb + g), yc, z) for f, z in floors for j in range(m)]
    bins(b, rng, cells, n_bins, (wb + 2 * g, body_d, step - t), g, c.tmin)
    if back:
        bk = b.add(prim.box((c.W, bt, c.H)), "back", at=(0, c.D / 2 - bt / 2, c.H / 2))
        b.join_flush(bk, [*sides, bottom, top] + [f for f, _ in floors[1:]])
    b.params.update(shelves=k, columns=m, bins=n_bins, back=back)
    return b


def trolley(rng: np.random.Generator, max_parts: int) -> Builder:
    """Trolley: two to four open trays between two frames (posts and rails in one part);
    optional casters under the posts."""
    c = _dims(rng, (0.35, 0.6), (0.3, 0.42), (0.6, 0.9))
    b = Builder()
    k = int(rng.integers(2, 5))
    casters = rng.random() < 0.5
    while 2 + k + 4 * casters > max_parts:
        if casters:
            casters = False
        elif k > 1:
            k -= 1
        else:
            raise DoesNotFit(f"a trolley needs 3 parts, max_parts={max_parts}")
    ft = max(rng.uniform(0.02, 0.03), c.tmin)
    s = max(rng.uniform(0.025, 0.04), c.tmin)
    hc = rng.uniform(0.04, 0.07) if casters else 0.0
    hf = c.H - hc
    th = rng.uniform(0.08, 0.14)
    rh = max(th * rng.uniform(0.3, 0.7), c.tmin)
    z0 = rng.uniform(0.05, 0.15)
    bottoms = [z0 + j * (hf - th - z0) / max(k - 1, 1) for j in range(k)]
    outline, holes = shapes.ladder(-c.D / 2, c.D / 2, s, (hf, hf), [(zb, zb + rh) for zb in bottoms])
    xf = c.W / 2 - ft / 2
    frame = solids.profile(outline, ft, "yz", holes)
    frames = [b.add(frame, "frame", at=(sx * xf, 0, hc)) for sx in (-1, 1)]
    inner = 2 * xf - ft
    tray = solids.open_box(
        (inner, c.D * rng.uniform(0.9, 1.0), th),
        max(rng.uniform(0.006, 0.01), c.tmin / 2),
        max(rng.uniform(0.006, 0.01), c.tmin),
    )
    for zb in bottoms:
        b.add(tray, "tray", at=(0, 0, hc + zb + th / 2), joins=frames)
    if casters:
        rc = 0.45 * min(s, ft)
        wheel = prim.cylinder(rc, hc, 16)
        for f, sx in zip(frames, (-1, 1), strict=True):
            for sy in (-1, 1):
                b.add(wheel, "caster", at=(sx * xf, sy * (c.D / 2 - s / 2), hc / 2), joins=[f])
    b.params.update(trays=k, casters=casters)
    return b


def crates(rng: np.random.Generator, max_parts: int) -> Builder:
    """Open crates stacked in columns, openings to the front; optional top board."""
    c = _dims(rng, (0.3, 0.5), (0.25, 0.4), (0.2, 0.35))
    b = Builder()
    nc, nr = int(rng.integers(1, 4)), int(rng.integers(1, 5))
    if nc * nr == 1:
        nr = 2
    board = rng.random() < 0.35
    # Columns of several crates stand apart (stacked crates side by side would meet their
    # diagonal neighbours along an edge only) under a top board that joins them.
    while nc * nr + (board or (nc > 1 and nr > 1)) > max_parts:
        if board and not (nc > 1 and nr > 1):
            board = False
        elif nr > 1 and nr >= nc:
            nr -= 1
        elif nc > 1:
            nc -= 1
        else:
            raise DoesNotFit(f"crates need 2 parts, max_parts={max_parts}")
    board = board or (nc > 1 and nr > 1)
    if nc * nr < 2:
        raise DoesNotFit(f"crates need 2 parts, max_parts={max_parts}")
    cw, cd, ch = c.W, c.D, c.H
    # Thickness limits from the whole stack, not one crate.
    tmin = min_thickness(nc * cw, cd, nr * ch)
    t = max(rng.uniform(0.012, 0.02), tmin)
    crate = solids.open_box((cw, ch, cd), t).transformed(_OPEN_FRONT)
    gap = max(rng.uniform(0.01, 0.03), tmin) if nr > 1 or (board and rng.random() < 0.5) else 0.0
    below: dict[int, int] = {}
    for i in range(nr):
        for j in range(nc):
            x = (j - (nc - 1) / 2) * (cw + gap)
            joins = [below[j]] if j in below else []
            if gap == 0.0 and j > 0:
                joins.append(len(b) - 1)
            below[j] = b.add(crate, "crate", at=(x, 0, i * ch + ch / 2), joins=joins)
    if board:
        bt = max(rng.uniform(0.016, 0.025), tmin)
        b.add(
            prim.box((nc * cw + (nc - 1) * gap + 2 * rng.uniform(0.0, 0.02), cd, bt)),
            "top",
            at=(0, 0, nr * ch + bt / 2),
            joins=list(below.values()),
        )
    b.params.update(columns=nc, rows=nr, gap=gap, top=board)
    return b


TEMPLATES: dict[str, Template] = {
    "ladder_shelf": Template(ladder_shelf, 4),
    "basket_shelf": Template(basket_shelf, 6),
    "trolley": Template(trolley, 3),
    "crates": Template(crates, 2),
}
