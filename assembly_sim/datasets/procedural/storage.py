"""Storage furniture templates: shelves, bookcases, cabinets, chests of drawers, wardrobes, cube
grids and lidded chests.

Cabinet bodies come from :func:`~assembly_sim.datasets.procedural.components.carcass`; doors and
drawer fronts are overlaid on its front plane ``y = -D/2``. Door edges lie halfway across the
panels they cover; drawer fronts cover the sides halfway but leave the horizontal panels (bottom,
rails, top) showing between them, so every front overlaps panels behind it and keeps a clear gap
to its neighbours.

Every part must be at least partly visible from the manual camera (view 0: front-right, above) at
the step the ground-truth order adds it (groups bottom to top, see
:func:`assembly_sim.geometry.sampling.ground_truth_order`), or its manual step would draw nothing.
So no part is ever enclosed by parts placed before it: wardrobes keep an open hanging section,
drawer rails show between the fronts and chest handles sit on the front.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from assembly_sim.datasets.procedural import shapes
from assembly_sim.datasets.procedural.builder import Builder, DoesNotFit, Template, fit_budget, min_thickness
from assembly_sim.datasets.procedural.components import Carcass, bins, carcass, four, slab
from assembly_sim.geometry import primitives as prim
from assembly_sim.geometry import solids

# Part count a base adds, and back.
_BASE_PARTS = {"floor": 0, "plinth": 1, "legs": 4}
_BASE_OF_COUNT = {0: "floor", 1: "plinth", 4: "legs"}


@dataclass
class _Storage:
    """Overall dimensions (metres), panel thickness and the derived limits."""

    W: float
    D: float
    H: float
    t: float
    tmin: float
    clear: float


def _dims(
    rng: np.random.Generator,
    width: tuple[float, float],
    depth: tuple[float, float],
    height: tuple[float, float],
    t: tuple[float, float] = (0.016, 0.025),
    t_factor: float = 1.0,
) -> _Storage:
    W, D, H = rng.uniform(*width), rng.uniform(*depth), rng.uniform(*height)
    tmin = min_thickness(W, D, H)
    return _Storage(W, D, H, max(rng.uniform(*t), t_factor * tmin), tmin, tmin)


def _body(
    b: Builder, rng: np.random.Generator, c: _Storage, base: str, back: bool, distinct_top: bool = False
) -> Carcass:
    """A carcass with the chosen base and, optionally, a back panel.

    ``distinct_top`` makes the top overhang when it would otherwise be the twin of a full-size
    bottom on legs: that pair is one group at mid height, placed before the back, which it hides
    in a body filled with drawers.
    """
    back_t = max(rng.uniform(0.008, 0.015), c.tmin) if back else 0.0
    height = rng.uniform(0.05, 0.1) if base == "plinth" else rng.uniform(0.08, 0.2)
    leg_w = max(rng.uniform(0.03, 0.05), 1.2 * c.tmin)
    force = distinct_top and base == "legs"
    overhang = rng.uniform(0.005, 0.03) if (rng.random() < 0.4 or force) else 0.0
    body = carcass(
        b, c.W, c.D, c.H, c.t, back_t, base, height, leg_w, overhang, kick_setback=rng.uniform(0.0, 0.03)
    )
    b.params.update(base=base, back=back)
    return body


def _shelves(
    b: Builder, c: _Storage, body: Carcass, n: int, setback: float, z_lo: float, z_hi: float
) -> list[int]:
    """``n`` shelves evenly spaced between heights ``z_lo`` and ``z_hi``, between the sides, on the back."""
    depth = body.y_back + c.D / 2 - setback
    shelf = prim.box((2 * body.x_in, depth, c.t))
    out = []
    for j in range(1, n + 1):
        z = z_lo + j * (z_hi - z_lo) / (n + 1)
        s = b.add(shelf, "shelf", at=(0, body.y_back - depth / 2, z), joins=body.sides)
        if body.back is not None:
            b.join(s, body.back)
        out.append(s)
    return out


def _doors(
    b: Builder,
    rng: np.random.Generator,
    c: _Storage,
    body: Carcass,
    n: int,
    handles: bool,
    handle_h: tuple[float, float],
    span: tuple[float, float] | None = None,
    behind: tuple[int, ...] = (),
) -> None:
    """``n`` (1 or 2) overlay doors on the front, with optional vertical bar handles near the opening edge.

    The doors cover ``span`` in x (default: the whole front, halfway across the sides); a single
    door hinges on the left. ``behind`` lists panels besides the carcass's that a door may rest on
    (a divider its edge crosses).
    """
    td = max(rng.uniform(0.016, 0.025), c.tmin)
    edge = c.t / 2
    z0, z1 = body.z_front_lo + edge, c.H - edge
    x_lo, x_hi = span if span is not None else (-c.W / 2 + edge, c.W / 2 - edge)
    if n == 1:
        spans = [(x_lo, x_hi)]
    else:
        mid = 0.5 * (x_lo + x_hi)
        spans = [(x_lo, mid - c.clear / 2), (mid + c.clear / 2, x_hi)]
    door = prim.box((spans[0][1] - spans[0][0], td, z1 - z0))
    # A shaker door has a recessed field: its handle stands on the field, clear of the border.
    field = 0.0
    if rng.random() < 0.5:
        border = rng.uniform(0.04, 0.07)
        door = shapes.recessed_panel(spans[0][1] - spans[0][0], td, z1 - z0, border, 0.4 * td)
        field = 0.4 * td
    bar = max(rng.uniform(0.009, 0.014), 0.8 * c.tmin)
    hw, hd = 2.4 * bar, max(rng.uniform(0.025, 0.035), 1.6 * bar)
    hh = rng.uniform(*handle_h)
    inset = rng.uniform(0.03, 0.06) + (border + 0.01 if field else 0.0)
    zh = z0 + (z1 - z0) * rng.uniform(0.45, 0.75)
    zh = min(zh, z1 - hh / 2 - 0.02 - (border if field else 0.0))
    if field:
        hh = max(min(hh, 2 * (zh - z0 - border - 0.01)), 3.2 * bar)
    handle = shapes.bar_handle(hh, hd, bar, vertical=True)
    panels = [body.top, body.bottom, *body.sides, *behind]
    for k, (x0, x1) in enumerate(spans):
        d = b.add(door, "door", at=(0.5 * (x0 + x1), -c.D / 2 - td / 2, 0.5 * (z0 + z1)))
        b.join_flush(d, panels)
        if handles:
            # Near the edge the door opens at: the inner edge of a pair, the right edge of a single door.
            xh = (x0 + inset + hw / 2) if (n == 2 and k == 1) else (x1 - inset - hw / 2)
            b.add(handle, "handle", at=(xh, -c.D / 2 - td + field, zh), joins=[d])
    b.params.update(doors=n, handles=handles)


def _base_choice(rng: np.random.Generator, options: tuple[str, ...]) -> str:
    return str(rng.choice(options))


def open_shelf(rng: np.random.Generator, max_parts: int) -> Builder:
    """Open shelving unit: sides, top, bottom and 1-5 shelves, no back; floor, plinth or legs."""
    c = _dims(rng, (0.5, 1.2), (0.25, 0.45), (0.6, 1.8))
    b = Builder()
    base = _base_choice(rng, ("floor", "plinth", "legs"))
    k = int(np.clip(round(c.H / rng.uniform(0.28, 0.4)) - 1, 1, 5))
    n_bins = int(rng.integers(1, 4)) if rng.random() < 0.5 else 0
    counts = fit_budget(
        4,
        {"shelves": k, "base": _BASE_PARTS[base], "bins": n_bins},
        [("bins", 0), ("shelves", 3), ("base", 1), ("shelves", 1), ("base", 0)],
        max_parts,
    )
    body = _body(b, rng, c, _BASE_OF_COUNT[counts["base"]], back=False)
    z0, z1 = body.z_lo - c.t / 2, body.z_hi + c.t / 2
    n = counts["shelves"]
    shelves = _shelves(b, c, body, n, 0.0, z0, z1)
    if counts["bins"]:
        # Baskets on the bottom and the shelves (every level is as high and as deep).
        step = (z1 - z0) / (n + 1)
        floors = [body.bottom, *shelves]
        cells = [(f, 0.0, (body.y_back - c.D / 2) / 2, z0 + j * step + c.t / 2) for j, f in enumerate(floors)]
        bins(
            b, rng, cells, counts["bins"], (2 * body.x_in, body.y_back + c.D / 2, step - c.t), c.clear, c.tmin
        )
    b.params.update(shelves=n, bins=counts["bins"])
    return b


def bookcase(rng: np.random.Generator, max_parts: int) -> Builder:
    """Tall bookcase with a back panel and 2-6 shelves, on the floor or a plinth."""
    c = _dims(rng, (0.6, 1.2), (0.25, 0.4), (1.2, 2.0))
    b = Builder()
    base = _base_choice(rng, ("floor", "plinth"))
    k = int(np.clip(round(c.H / rng.uniform(0.3, 0.4)) - 1, 2, 6))
    counts = fit_budget(
        5, {"shelves": k, "base": _BASE_PARTS[base]}, [("shelves", 3), ("base", 0), ("shelves", 1)], max_parts
    )
    body = _body(b, rng, c, _BASE_OF_COUNT[counts["base"]], back=True)
    # Flush shelves are the bottom's twin; set-back ones differ from it clearly (not by a grouping tolerance).
    setback = rng.uniform(0.03, 0.06) if rng.random() < 0.5 else 0.0
    z0, z1 = body.z_lo - c.t / 2, body.z_hi + c.t / 2
    n = counts["shelves"]
    shelves = _shelves(b, c, body, n, setback, z0, z1)
    n_bins = min(int(rng.integers(1, 4)), max_parts - len(b)) if rng.random() < 0.4 else 0
    if n_bins > 0:
        # Baskets on the shelves (the bottom is the shelves' twin only without a set-back).
        step = (z1 - z0) / (n + 1)
        depth = body.y_back + c.D / 2 - setback
        cells = [
            (f, 0.0, body.y_back - depth / 2, z0 + (j + 1) * step + c.t / 2) for j, f in enumerate(shelves)
        ]
        bins(b, rng, cells, n_bins, (2 * body.x_in, depth, step - c.t), c.clear, c.tmin)
    b.params.update(shelves=n, bins=max(n_bins, 0))
    return b


def cabinet(rng: np.random.Generator, max_parts: int) -> Builder:
    """Cabinet with a back, one or two overlay doors, 0-2 inner shelves and optional handles."""
    c = _dims(rng, (0.4, 1.2), (0.35, 0.55), (0.5, 1.0))
    b = Builder()
    base = _base_choice(rng, ("floor", "plinth", "legs"))
    doors = 2 if c.W > 0.6 and rng.random() < 0.8 else 1
    handles = rng.random() < 0.6
    shelves = int(rng.integers(0, 3))
    counts = fit_budget(
        5,
        {"doors": doors, "shelves": shelves, "handles": doors * handles, "base": _BASE_PARTS[base]},
        [("handles", 0), ("shelves", 1), ("base", 1), ("shelves", 0), ("base", 0), ("doors", 1)],
        max_parts,
    )
    doors = counts["doors"]
    body = _body(b, rng, c, _BASE_OF_COUNT[counts["base"]], back=True)
    _shelves(b, c, body, counts["shelves"], c.clear, body.z_lo - c.t / 2, body.z_hi + c.t / 2)
    _doors(b, rng, c, body, doors, bool(counts["handles"]), (0.08, 0.16))
    b.params.update(shelves=counts["shelves"])
    return b


def drawers(rng: np.random.Generator, max_parts: int) -> Builder:
    """Chest of drawers: carcass with back, dividers (rails), and per drawer a box and a front.

    The fronts overlay the sides but stop a clear gap short of the bottom, the rails and the top:
    with equal drawers the rails' mean height ties with the fronts' and the fronts come first in
    the ground-truth order, so rails hidden behind the fronts would add invisible steps.
    """
    # Thicker panels: the rails show between the fronts.
    c = _dims(rng, (0.4, 1.2), (0.35, 0.55), (0.5, 1.3), t_factor=1.6)
    b = Builder()
    base = _base_choice(rng, ("floor", "plinth", "legs"))
    handles = rng.random() < 0.6
    graduated = rng.random() < 0.4
    k = int(rng.integers(2, 6))
    inner = c.H - 2 * c.t - 0.2
    k = max(2, min(k, int((inner + c.t) // (0.1 + c.t))))
    while True:
        total = 5 + (k - 1) + 2 * k + k * handles + _BASE_PARTS[base]
        if total <= max_parts:
            break
        if handles:
            handles = False
        elif base == "legs":
            base = "plinth"
        elif base == "plinth":
            base = "floor"
        elif k > 2:
            k -= 1
        else:
            raise DoesNotFit(f"a chest of drawers needs {total} parts, more than max_parts={max_parts}")
    body = _body(b, rng, c, base, back=True, distinct_top=True)
    free = body.z_hi - body.z_lo - (k - 1) * c.t
    weights = 1.0 + (0.35 * np.arange(k)[::-1] if graduated else np.zeros(k))
    heights = free * weights / weights.sum()
    depth = body.y_back + c.D / 2
    # Rails stop a clear gap short of the back, so they are not the bottom's twins: in their group the
    # bottom would come at the rails' mean height, after the boxes that hide it.
    divider = prim.box((2 * body.x_in, depth - c.clear, c.t))
    tf = max(rng.uniform(0.016, 0.025), c.tmin)
    g = c.clear
    hw = rng.uniform(0.1, 0.25) * c.W
    bar = max(rng.uniform(0.009, 0.014), 0.8 * c.tmin)
    hd = max(rng.uniform(0.025, 0.035), 1.6 * bar)
    handle = shapes.bar_handle(hw, hd, bar)
    wall = max(rng.uniform(0.008, 0.012), c.tmin / 2)
    shaker = rng.random() < 0.5
    below = body.bottom
    z = body.z_lo
    for j in range(k):
        hj = heights[j]
        box_h = hj - g
        drawer = solids.open_box((2 * (body.x_in - g), depth - g, box_h), wall)
        box_idx = b.add(
            drawer, "drawer_box", at=(0, -c.D / 2 + (depth - g) / 2, z + box_h / 2), joins=[below]
        )
        # The opening z..z+hj less a clear gap at both ends: the panels above and below stay visible.
        z0, z1 = z + g, z + hj - g
        border = min(rng.uniform(0.03, 0.06), 0.3 * (z1 - z0))
        front = (
            shapes.recessed_panel(c.W - c.t, tf, z1 - z0, border, 0.4 * tf)
            if shaker
            else prim.box((c.W - c.t, tf, z1 - z0))
        )
        f = b.add(front, "drawer_front", at=(0, -c.D / 2 - tf / 2, 0.5 * (z0 + z1)), joins=[box_idx])
        if handles:
            b.add(
                handle,
                "handle",
                at=(0, -c.D / 2 - tf + (0.4 * tf if shaker else 0.0), 0.5 * (z0 + z1)),
                joins=[f],
            )
        b.join_flush(f, body.sides)
        if j < k - 1:
            yd = -c.D / 2 + (depth - c.clear) / 2
            below = b.add(divider, "divider", at=(0, yd, z + hj + c.t / 2), joins=body.sides)
        z += hj + c.t
    b.params.update(drawers=k, graduated=graduated, handles=handles)
    return b


def wardrobe(rng: np.random.Generator, max_parts: int) -> Builder:
    """Tall wardrobe: carcass with back and hat shelf; below it a divider between a cupboard behind
    a door on the left and an open hanging section with a rail on the right; optional door handle.

    The rail and the shelf sit above the door's mid-height, so the ground-truth order adds them
    after the door: a door across the whole front would hide them, the open section shows them.
    """
    c = _dims(rng, (0.8, 1.4), (0.5, 0.62), (1.6, 2.1))
    b = Builder()
    base = _base_choice(rng, ("floor", "plinth", "legs"))
    handles = rng.random() < 0.7
    counts = fit_budget(
        9, {"handles": int(handles), "base": _BASE_PARTS[base]}, [("handles", 0), ("base", 0)], max_parts
    )
    body = _body(b, rng, c, _BASE_OF_COUNT[counts["base"]], back=True)
    zs = body.z_hi - rng.uniform(0.25, 0.35)
    (shelf,) = _shelves(b, c, body, 1, c.clear, 2 * zs - body.z_hi, body.z_hi)
    shelf_bottom = zs - c.t / 2
    # The cupboard is on the left: the open section on the right faces the view-0 camera (front
    # right), which sees its rail and shelf plainly, not as a sliver past the door's edge.
    closed = rng.uniform(0.4, 0.6) * (2 * body.x_in - c.t)
    xd = -body.x_in + closed + c.t / 2
    body_d = body.y_back + c.D / 2
    divider = b.add(
        prim.box((c.t, body_d, shelf_bottom - body.z_lo)),
        "divider",
        at=(xd, 0.5 * (body.y_back - c.D / 2), 0.5 * (body.z_lo + shelf_bottom)),
        joins=[body.bottom, body.back, shelf],
    )
    x_div = xd + c.t / 2
    rr = max(rng.uniform(0.012, 0.02), c.tmin / 2)
    zr = shelf_bottom - rng.uniform(0.06, 0.1) - rr
    rail = prim.cylinder(rr, body.x_in - x_div, 16)
    yr = 0.5 * (body.y_back - c.D / 2)
    b.add(
        rail,
        "rail",
        at=(0.5 * (x_div + body.x_in), yr, zr),
        rotation=prim.rotation_to_axis("x"),
        joins=[divider, body.sides[1]],
    )
    span = (-c.W / 2 + c.t / 2, xd)
    _doors(b, rng, c, body, 1, bool(counts["handles"]), (0.2, 0.4), span=span, behind=(divider,))
    return b


def cube_grid(rng: np.random.Generator, max_parts: int) -> Builder:
    """Cube storage: a frame divided by vertical dividers and per-column shelves; optional back, feet."""
    c = _dims(rng, (0.7, 1.5), (0.33, 0.42), (0.7, 1.5), t=(0.02, 0.035))
    b = Builder()
    nc, nr = int(rng.integers(1, 5)), int(rng.integers(2, 5))
    if nc * nr == 1:
        nr = 2
    back, feet = rng.random() < 0.4, rng.random() < 0.3
    while 4 + (nc - 1) + nc * (nr - 1) + back + 4 * feet > max_parts:
        if feet:
            feet = False
        elif back:
            back = False
        elif nr >= nc and nr > 1:
            nr -= 1
        elif nc > 1:
            nc -= 1
        else:
            raise DoesNotFit(f"a cube grid cannot be built with max_parts={max_parts}")
    if nc * nr == 1:
        raise DoesNotFit(f"a cube grid needs at least 5 parts, max_parts={max_parts}")
    tb = max(rng.uniform(0.008, 0.015), c.tmin) if back else 0.0
    hf = rng.uniform(0.04, 0.1) if feet else 0.0
    t, w2 = c.t, c.W / 2
    body_d = c.D - tb
    yc = -tb / 2
    h = c.H - hf
    side = prim.box((t, body_d, h))
    sides = [b.add(side, "side", at=(sx * (w2 - t / 2), yc, hf + h / 2)) for sx in (-1, 1)]
    panel = prim.box((c.W - 2 * t, body_d, t))
    bottom = b.add(panel, "bottom", at=(0, yc, hf + t / 2), joins=sides)
    top = b.add(panel, "top", at=(0, yc, c.H - t / 2), joins=sides)
    cw = (c.W - 2 * t - (nc - 1) * t) / nc
    rh = (h - 2 * t - (nr - 1) * t) / nr
    divider = prim.box((t, body_d, h - 2 * t))
    walls = [sides[0]]
    for j in range(1, nc):
        x = -w2 + t + j * cw + (j - 1) * t + t / 2
        walls.append(b.add(divider, "divider", at=(x, yc, hf + h / 2), joins=[bottom, top]))
    walls.append(sides[1])
    shelf = prim.box((cw, body_d, t))
    cells = []
    for j in range(nc):
        x = -w2 + t + j * (cw + t) + cw / 2
        cells.append((bottom, x, yc, hf + t))
        for i in range(1, nr):
            z = hf + t + i * rh + (i - 1) * t + t / 2
            cells.append(
                (b.add(shelf, "shelf", at=(x, yc, z), joins=[walls[j], walls[j + 1]]), x, yc, z + t / 2)
            )
    frame = list(range(len(b)))
    n_bins = (
        min(int(rng.integers(1, nc * nr + 1)), max_parts - len(b) - back - 4 * feet)
        if rng.random() < 0.5
        else 0
    )
    if n_bins > 0:
        bins(b, rng, cells, n_bins, (cw, body_d, rh), c.clear, c.tmin)
    if back:
        bk = b.add(prim.box((c.W, tb, h)), "back", at=(0, c.D / 2 - tb / 2, hf + h / 2))
        b.join_flush(bk, frame)
    if feet:
        fw = max(rng.uniform(1.2, 2.0) * t, c.tmin)
        fd = max(rng.uniform(0.04, 0.07), c.tmin)
        inset = rng.uniform(1.0, 2.0) * c.clear
        foot = prim.box((fw, fd, hf))
        yf = body_d / 2 - inset - fd / 2
        for sy in (-1, 1):
            for sx in (-1, 1):
                f = b.add(foot, "foot", at=(sx * (w2 - fw / 2), yc + sy * yf, hf / 2))
                b.join_flush(f, [bottom, *sides])
    b.params.update(columns=nc, rows=nr, back=back, feet=feet, bins=max(n_bins, 0))
    return b


def chest(rng: np.random.Generator, max_parts: int) -> Builder:
    """Lidded storage chest (blanket box): body and lid; optional feet and front handles.

    The handles (one central pull or a pair near the ends) sit on the front: the ground-truth
    order adds them after the body, which would hide a handle on the far (left) end.
    """
    c = _dims(rng, (0.6, 1.1), (0.35, 0.6), (0.35, 0.6))
    b = Builder()
    feet, handles = rng.random() < 0.3, rng.random() < 0.3
    n_handles = 2 if rng.random() < 0.5 else 1
    counts = fit_budget(
        2, {"feet": 4 * feet, "handles": n_handles * handles}, [("handles", 0), ("feet", 0)], max_parts
    )
    lt = max(rng.uniform(0.025, 0.05), c.tmin)
    ol = rng.uniform(0.0, 0.03)
    corner = rng.uniform(0.01, 0.04) if rng.random() < 0.4 else 0.0
    hf = rng.uniform(0.04, 0.1) if counts["feet"] else 0.0
    hb = c.H - lt - hf
    # Hollow: the body is a box open at the top, closed by the lid.
    w = max(rng.uniform(0.015, 0.022), c.tmin)
    inner = slab(c.W - 2 * w, c.D - 2 * w, hb, corner - w if corner > w else 0.0).transformed(None, (0, 0, w))
    body = b.add(solids.difference(slab(c.W, c.D, hb, corner), inner), "body", at=(0, 0, hf + hb / 2))
    b.add(
        slab(c.W + 2 * ol, c.D + 2 * ol, lt, corner + ol if corner else 0.0),
        "lid",
        at=(0, 0, c.H - lt / 2),
        joins=[body],
    )
    if counts["feet"]:
        fw = max(rng.uniform(0.04, 0.08), c.tmin)
        inset = rng.uniform(0.01, 0.04) + 0.4 * corner
        shape = prim.box((fw, fw, hf)) if rng.random() < 0.5 else prim.cylinder(fw / 2, hf, 16)
        four(b, shape, "foot", c.W / 2 - inset - fw / 2, c.D / 2 - inset - fw / 2, hf / 2, [body])
    if counts["handles"]:
        bar = max(rng.uniform(0.01, 0.016), 0.8 * c.tmin)
        hd, hh = max(rng.uniform(0.025, 0.035), 1.6 * bar), 2.4 * bar
        hw = min(rng.uniform(0.08, 0.16), 0.18 * c.W)
        zh = c.H - lt - rng.uniform(0.06, 0.12) - hh / 2
        handle = shapes.bar_handle(hw, hd, bar)
        # A pair stands in from the ends, on the flat of the front (clear of rounded corners).
        xh = c.W / 2 - corner - rng.uniform(0.08, 0.15) * c.W - hw / 2
        for x in [0.0] if counts["handles"] == 1 else [-xh, xh]:
            b.add(handle, "handle", at=(x, -c.D / 2, zh), joins=[body])
    b.params.update(feet=bool(counts["feet"]), handles=counts["handles"])
    return b


TEMPLATES: dict[str, Template] = {
    "open_shelf": Template(open_shelf, 5),
    "bookcase": Template(bookcase, 6),
    "cabinet": Template(cabinet, 6),
    "drawers": Template(drawers, 10),
    "wardrobe": Template(wardrobe, 9),
    "cube_grid": Template(cube_grid, 5),
    "chest": Template(chest, 2),
}
