"""Chair templates of real products' concave parts: chairs on two side frames, moulded shells,
cantilever chairs of bent tube and stools on bent L-legs.

Same conventions as :mod:`~assembly_sim.datasets.procedural.chairs`.
"""

from __future__ import annotations

import numpy as np

from assembly_sim.datasets.procedural import shapes
from assembly_sim.datasets.procedural.benches import side_frames
from assembly_sim.datasets.procedural.builder import Builder, DoesNotFit, Template
from assembly_sim.datasets.procedural.chairs import TILT_MAX, add_back, back_thickness, chair_dims
from assembly_sim.datasets.procedural.components import slab
from assembly_sim.geometry import primitives as prim
from assembly_sim.geometry import solids


def side_frame(rng: np.random.Generator, max_parts: int) -> Builder:
    """Two side frames (front leg, back leg rising into a back post, seat rail, optional low rail),
    a seat and a back between them; optional stretcher between the low rails."""
    c = chair_dims(rng)
    b = Builder()
    if max_parts < 4:
        raise DoesNotFit(f"a side-frame chair needs 4 parts, max_parts={max_parts}")
    stretch = rng.random() < 0.5 and max_parts >= 5
    ft = max(rng.uniform(0.025, 0.04), c.tmin)
    s = max(rng.uniform(0.03, 0.045), c.tmin)
    rh = max(rng.uniform(0.05, 0.08), c.st + 0.01)
    z1, lh = rng.uniform(0.1, 0.2), max(rng.uniform(0.025, 0.04), c.tmin)
    rails = [(c.Hs - rh, c.Hs)] + ([(z1, z1 + lh)] if stretch or rng.random() < 0.5 else [])
    top = c.Hs + c.Hb
    outline, holes = shapes.ladder(-c.D / 2, c.D / 2, s, (c.Hs, top), rails)
    xf = c.W / 2 - ft / 2
    frames = side_frames(b, solids.profile(outline, ft, "yz", holes), xf)
    inner = 2 * xf - ft
    b.add(prim.box((inner, c.D, c.st)), "seat", at=(0, 0, c.Hs - c.st / 2), joins=frames)
    bt = min(back_thickness(rng, c), s)
    z0 = c.Hs + max(rng.uniform(0.03, 0.08), c.clear)
    style = str(rng.choice(["slats", "frame", "panel", "spindles"], p=[0.35, 0.25, 0.2, 0.2]))
    back = shapes.back_panel(style, rng, inner, bt, top - z0, c.tmin)
    yb = c.D / 2 - s + rng.uniform(0.0, s - bt) + bt / 2
    b.add(back, "back", at=(0, yb, z0), joins=frames)
    if stretch:
        b.add(
            prim.box((inner, max(rng.uniform(0.02, 0.03), c.tmin), lh * rng.uniform(0.6, 1.0))),
            "stretcher",
            at=(0, 0, z1 + lh / 2),
            joins=frames,
        )
    b.params.update(back=style, low_rail=len(rails) == 2, stretcher=stretch)
    return b


def shell(rng: np.random.Generator, max_parts: int) -> Builder:
    """A moulded shell (seat curving up into the back, one part) on four legs or on two bent
    U-tubes (front and back)."""
    c = chair_dims(rng, seat=(0.42, 0.47))
    b = Builder()
    tubes = rng.random() < 0.4 or max_parts < 5
    if max_parts < 3:
        raise DoesNotFit(f"a shell chair needs 3 parts, max_parts={max_parts}")
    st = max(rng.uniform(0.01, 0.016), c.tmin)
    tilt = rng.uniform(0.05, TILT_MAX + 0.1)
    r = rng.uniform(0.06, 0.12)
    zc = c.Hs - st / 2
    yb = c.D / 2 - rng.uniform(0.02, 0.06)
    path = np.array([[-c.D / 2, zc], [yb, zc], [yb + c.Hb * np.tan(tilt), zc + c.Hb]])
    seat = b.add(shapes.shell(path, st, c.W, r), "shell")
    # The flat underside: y in [-D/2, y_flat], |x| <= W/2 less the rounded edge.
    y_flat = yb - r * np.tan((np.pi / 2 - tilt) / 2) - 0.01
    x_flat = c.W / 2 - 0.5 * st
    h = c.Hs - st
    # The base splays backwards under the leaning back (and forwards at the front), so the centre
    # of mass stays over the feet: the rear half is the front half turned about z.
    splay = rng.uniform(0.05, 0.1)
    turn = prim.rotation_z(np.pi)
    if tubes:
        tw = max(rng.uniform(0.02, 0.03), c.tmin)
        u = x_flat - rng.uniform(0.03, 0.08) - tw / 2
        bend = tw / 2 + tw * rng.uniform(0.8, 2.0)
        path = np.array([[-u, 0.0], [-u, h - tw / 2], [u, h - tw / 2], [u, 0.0]])
        tube = shapes.sheared(
            shapes.bent_tube(path, tw, tw, "xz", bend, rng.uniform(0.15, 0.3)), (0.0, splay / h)
        )
        yf = -c.D / 2 + rng.uniform(0.04, 0.08) + tw / 2
        yr = y_flat - rng.uniform(0.02, 0.05) - tw / 2
        b.add(tube, "tube_frame", at=(0, yf - splay, 0), joins=[seat])
        b.add(tube, "tube_frame", at=(0, yr + splay, 0), rotation=turn, joins=[seat])
    else:
        style = str(rng.choice(["round", "box", "tapered"]))
        lw = max(rng.uniform(0.03, 0.045), 1.3 * c.tmin)
        x = x_flat - rng.uniform(0.02, 0.06) - lw / 2
        yf = -c.D / 2 + rng.uniform(0.03, 0.06) + lw / 2
        yr = y_flat - rng.uniform(0.01, 0.03) - lw / 2
        if style == "round":
            leg = prim.cylinder(lw / 2, h, 16, shift=(0.0, splay))
        else:
            taper = rng.uniform(0.6, 0.85) if style == "tapered" else 1.0
            leg = prim.loft(
                [
                    (-h / 2, prim.rectangle(lw * taper, lw * taper, (0.0, -splay / 2))),
                    (h / 2, prim.rectangle(lw, lw, (0.0, splay / 2))),
                ]
            )
        for sx in (-1, 1):
            b.add(leg, "leg", at=(sx * x, yf - splay / 2, h / 2), joins=[seat])
        for sx in (-1, 1):
            b.add(leg, "leg", at=(sx * x, yr + splay / 2, h / 2), rotation=turn, joins=[seat])
        b.params.update(leg_style=style)
    b.params.update(base="tubes" if tubes else "legs", back_tilt_deg=float(np.rad2deg(tilt)))
    return b


def cantilever(rng: np.random.Generator, max_parts: int) -> Builder:
    """Cantilever chair: two bent square tubes (floor runner, front upright, seat support and
    often the back post), a seat on them and a back between the posts or on the seat;
    optional rear cross bar between the runners."""
    c = chair_dims(rng)
    b = Builder()
    if max_parts < 4:
        raise DoesNotFit(f"a cantilever chair needs 4 parts, max_parts={max_parts}")
    cross = rng.random() < 0.5 and max_parts >= 5
    posts = rng.random() < 0.6
    tw = max(rng.uniform(0.022, 0.032), c.tmin)
    corner = rng.uniform(0.15, 0.3)
    r = tw / 2 + tw * rng.uniform(1.0, 2.5)
    zt = c.Hs - c.st - tw / 2
    yf = -c.D / 2 + rng.uniform(0.0, 0.04) + tw / 2
    ys = c.D / 2 - rng.uniform(0.0, 0.03) - tw / 2
    y_run = ys + rng.uniform(0.0, 0.06)
    tilt = rng.uniform(0.0, TILT_MAX)
    pts = [[y_run, tw / 2], [yf, tw / 2], [yf, zt], [ys, zt]]
    if posts:
        pts.append([ys + c.Hb * np.tan(tilt), zt + c.Hb])
    xt = c.W / 2 - rng.uniform(0.0, 0.03) - tw / 2
    tube = shapes.bent_tube(np.array(pts), tw, tw, "yz", r, corner)
    frames = side_frames(b, tube, xt, "tube_frame")
    # The seat stays clear of the rear bend (where a post rises) and rests on the straight stretch.
    y1 = ys - (r + tw / 2 + c.clear if posts else tw / 2)
    y0 = -c.D / 2
    seat = b.add(
        slab(2 * xt + tw + 2 * rng.uniform(0.0, 0.02), y1 - y0, c.st, rng.uniform(0.005, 0.02)),
        "seat",
        at=(0, 0.5 * (y0 + y1), c.Hs - c.st / 2),
        joins=frames,
    )
    if posts:
        flat = tw * (1 - 2 * corner) * 0.95
        bt = min(back_thickness(rng, c), flat)
        z0 = zt + r + tw
        z1 = zt + c.Hb - tw
        style = str(rng.choice(["panel", "frame", "slats"], p=[0.4, 0.3, 0.3]))
        back = shapes.back_panel(style, rng, 2 * xt - tw, bt, z1 - z0, c.tmin)
        back = shapes.sheared(back, (0.0, np.tan(tilt)))
        b.add(back, "back", at=(0, ys + (z0 - zt) * np.tan(tilt), z0), joins=frames)
        b.params.update(back=style)
    else:
        add_back(b, c, seat, c.W - 2 * rng.uniform(0.0, 0.03), back_thickness(rng, c), y1, tilt, rng)
    if cross:
        ch = max(rng.uniform(0.6, 0.9) * tw * (1 - 2 * corner), c.tmin)
        b.add(prim.box((2 * xt - tw, ch, ch)), "cross_bar", at=(0, y_run - r - tw, tw / 2), joins=frames)
    b.params.update(posts=posts, cross_bar=cross)
    return b


def stool(rng: np.random.Generator, max_parts: int) -> Builder:
    """Stool: a round or square seat on three or four bent L-legs whose arms run under it."""
    c = chair_dims(rng, seat=(0.42, 0.7))
    b = Builder()
    n = 4 if rng.random() < 0.6 else 3
    n = min(n, max_parts - 1)
    if n < 3:
        raise DoesNotFit(f"a stool needs 4 parts, max_parts={max_parts}")
    round_seat = rng.random() < 0.6
    st = max(rng.uniform(0.02, 0.035), c.tmin)
    R = rng.uniform(0.16, 0.22)
    if round_seat:
        seat = b.add(prim.cylinder(R, st, 40), "seat", at=(0, 0, c.Hs - st / 2))
        reach = R
    else:
        seat = b.add(slab(2 * R, 2 * R, st, rng.uniform(0.01, 0.04)), "seat", at=(0, 0, c.Hs - st / 2))
        reach = R * np.sqrt(2) * 0.9 if n == 4 else R
    h = c.Hs - st
    lw = max(rng.uniform(0.035, 0.05), c.tmin)
    lt = max(rng.uniform(0.018, 0.026), c.tmin)
    bend = lt / 2 + rng.uniform(0.02, 0.05)
    r_out = reach - rng.uniform(0.02, 0.04) - lt / 2
    r_in = max(rng.uniform(0.04, 0.08), (lw / 2 + c.clear) / np.sin(np.pi / n)) + 0.5 * lw
    path = np.array([[r_out, 0.0], [r_out, h - lt / 2], [r_in, h - lt / 2]])
    leg = shapes.bent_tube(path, lt, lw, "xz", bend, 0.0)
    theta0 = np.pi / 4 if n == 4 else np.pi / 2
    for k in range(n):
        th = theta0 + 2 * np.pi * k / n
        b.add(leg, "leg", rotation=prim.rotation_z(th), joins=[seat])
    b.params.update(legs=n, seat="round" if round_seat else "square")
    return b


TEMPLATES: dict[str, Template] = {
    "side_frame": Template(side_frame, 4),
    "shell": Template(shell, 3),
    "cantilever": Template(cantilever, 4),
    "stool": Template(stool, 4),
}
