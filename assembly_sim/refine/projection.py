"""Depenetration as constraints: the least move that takes every part out of the others.

The Gauss-Newton pass (:mod:`~assembly_sim.refine.solver`) weighs penetration against the anchors
and the contact pulls, so an overlap can be left where they disagree (a top squeezed between two
side panels, pushed a little off each). This pass treats clearance as a constraint instead:
each iteration linearises, per sample of one part near another, how a move ``(dt, dw)`` of the
two parts changes its clearance (the point-to-plane rows of :mod:`~assembly_sim.refine.terms`)
and solves a linear program (HiGHS) for the smallest move, in the L1 norm with rotations
measured at each part's farthest point, such that

- every sample inside another part, or facing it closer than ``clearance``, comes out to it,
  and every sample near it stays outside (the program is linear: nothing else would stop a
  closing gap from going on through);
- every sample in face contact stays within ``keep`` of the other face (contacts stay closed),
  and faces facing each other within ``capture`` close to ``keep`` where that is cheap;
- no sample goes below the floor, and parts standing on it stay on it;
- each part moves at most :data:`TRUST` per iteration.

Every constraint has a slack with a price (taking a part out costs far more than keeping a
contact closed, which costs far more than leaving a gap open), so the program always has a
solution: the least violation first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.optimize import linprog

from assembly_sim import pose as P
from assembly_sim.physics.surface import PartSurface
from assembly_sim.refine.config import RefineConfig
from assembly_sim.refine.solver import bounded, posed, reach
from assembly_sim.refine.terms import Posed, apply_direction, near_samples, plane_rows, separation

# Samples per side and kind entering the program (the deepest / nearest first): enough to pin a
# part's face, few enough for a fast program.
MAX_ROWS = 32
# Prices of violating a constraint by a unit length, against 1 per unit of move: a part is
# taken out of another at almost any cost; a contact is kept unless that forbids it.
OUT_PRICE = 1000.0
KEEP_PRICE = 20.0
# Iteration ends when no part moves more than this; no part moves more than TRUST in one.
TOLERANCE = 5e-4
TRUST = 0.02


@dataclass
class _Rows:
    """Linear constraints ``G x >= h`` on the stacked moves ``x`` (6 per movable part), each
    with the price ``w`` of violating it by a unit."""

    g: list[sparse.csr_matrix]
    h: list[np.ndarray]
    w: list[np.ndarray]

    def add(self, g: np.ndarray, h: np.ndarray, price: float) -> None:
        if len(h):
            self.g.append(sparse.csr_matrix(g))  # a row touches at most two parts' 12 columns
            self.h.append(h)
            self.w.append(np.full(len(h), price))


def _pick(mask: np.ndarray, key: np.ndarray) -> np.ndarray:
    """Indices of ``mask``, at most :data:`MAX_ROWS`, smallest ``key`` first."""
    idx = np.flatnonzero(mask)
    return idx[np.argsort(key[idx], kind="stable")[:MAX_ROWS]]


def _pair_rows(rows: _Rows, slot: dict[int, int], m: int, i: int, a: Posed, j: int, b: Posed,
               cfg: RefineConfig, cos_parallel: float) -> None:
    alo, ahi = a.box(cfg.capture)
    blo, bhi = b.box(cfg.capture)
    if np.any(alo > bhi) or np.any(blo > ahi):
        return
    sa, sb = near_samples(a, b, cfg.capture, cos_parallel), near_samples(b, a, cfg.capture, cos_parallel)
    d = np.zeros(3)
    if any(x is not None and x.inside.any() for x in (sa, sb)):
        d = separation(a, b, sa, sb)
        if sa is not None:
            apply_direction(sa, b, d)
        if sb is not None:
            apply_direction(sb, a, -d)
    for side, way, (x, px, y, py) in ((sa, d, (i, a, j, b)), (sb, -d, (j, b, i, a))):
        if side is None:
            continue
        inward = side.inside | (side.facing & (side.sd < cfg.clearance))
        # A part that went through the other (a shelf poking out of a side panel) leaves it the
        # way it came: its samples beyond the far face must pass back through, not stay outside.
        far = ~side.inside & (side.n @ way < 0.0)
        out = _pick(inward & ~far, side.sd)
        guard = _pick(~inward & ~far, side.sd)
        outside = side.facing & ~side.inside & ~far
        held = _pick(outside & (side.sd >= cfg.clearance) & (side.sd <= cfg.keep), -side.sd)
        near = _pick(outside & (side.sd > cfg.keep) & (side.areas > 0), side.sd)
        for idx, sign, price in ((out, 1.0, OUT_PRICE), (guard, 1.0, OUT_PRICE), (held, -1.0, KEEP_PRICE),
                                 (near, -1.0, cfg.close_price)):
            if not len(idx):
                continue
            g = np.zeros((len(idx), 6 * m))
            p, n = side.world[idx], side.n[idx]
            if x in slot:
                g[:, 6 * slot[x]:6 * slot[x] + 6] = plane_rows(p, px.t, n)
            if y in slot:
                g[:, 6 * slot[y]:6 * slot[y] + 6] = -plane_rows(p, py.t, n)
            # out, guard: the clearance ends at least at `clearance`; held, near: at most at `keep`.
            target = cfg.clearance - side.sd[idx] if sign > 0 else cfg.keep - side.sd[idx]
            rows.add(sign * g, sign * target, price)


def _floor_rows(rows: _Rows, slot: dict[int, int], m: int, i: int, part: Posed, grounded: bool,
                cfg: RefineConfig) -> None:
    z = part.world_points[:, 2]
    up = np.array([0.0, 0.0, 1.0])
    for idx, sign in ((_pick(z < 0.0, z), 1.0), (_pick(grounded & (z >= 0.0) & (z <= cfg.keep), -z), -1.0)):
        if not len(idx):
            continue
        g = np.zeros((len(idx), 6 * m))
        pts = part.world_points[idx]
        g[:, 6 * slot[i]:6 * slot[i] + 6] = plane_rows(pts, part.t, np.tile(up, (len(idx), 1)))
        target = -z[idx] if sign > 0 else cfg.keep - z[idx]
        rows.add(sign * g, sign * target, OUT_PRICE if sign > 0 else KEEP_PRICE)


def project(
    surfaces: list[PartSurface],
    poses: np.ndarray,
    anchors: np.ndarray,
    grounded: np.ndarray,
    cfg: RefineConfig,
) -> np.ndarray:
    """The poses ``(N, 7)`` moved the least so that no part overlaps another or the floor.

    Args:
        surfaces: per part its surface (canonical frame).
        poses: ``(N, 7)`` the poses to start from.
        anchors: ``(N, 7)`` the predictions: every part stays within ``max_translation`` and
            ``max_rotation_deg`` of its own.
        grounded: ``(N,)`` bool, the parts standing on the floor (they stay on it).
        cfg: the settings (``clearance``, ``keep``, ``capture``, ``parallel_deg``,
            ``close_price``, ``projection_iterations``).
    """
    n = len(surfaces)
    cos_parallel = float(np.cos(np.radians(cfg.parallel_deg)))
    movable = list(range(n))
    slot = {p: k for k, p in enumerate(movable)}
    m = len(movable)
    # A rotation costs what it moves the part's farthest point: never cheaper than the
    # translation doing the same for any sample (at the RMS radius, turning a long part about
    # one end would undercut sliding it).
    radii = np.array([reach(surfaces[i]) for i in movable])
    scale = np.concatenate([np.r_[np.ones(3), np.full(3, r)] for r in radii])
    current = np.array(poses, dtype=np.float64)
    for _ in range(cfg.projection_iterations):
        parts = [posed(surfaces[i], current[i]) for i in range(n)]
        rows = _Rows([], [], [])
        for a in range(n):
            for b in range(a + 1, n):
                if a in slot or b in slot:
                    _pair_rows(rows, slot, m, a, parts[a], b, parts[b], cfg, cos_parallel)
        for i in movable:
            _floor_rows(rows, slot, m, i, parts[i], bool(grounded[i]), cfg)
        if not rows.g:
            break
        g, h, w = sparse.vstack(rows.g, format="csr"), np.concatenate(rows.h), np.concatenate(rows.w)
        k = len(h)
        # x = u - v with u, v >= 0 and a slack e >= 0 per row: minimise
        # sum(scale * (u + v)) + sum(w * e) subject to G (u - v) + e >= h.
        cost = np.concatenate([scale, scale, w])
        a_ub = sparse.hstack([-g, g, -sparse.identity(k)], format="csc")
        step = TRUST / scale
        bounds = [(0.0, b) for b in np.r_[step, step]] + [(0.0, None)] * k
        res = linprog(cost, A_ub=a_ub, b_ub=-h, bounds=bounds, method="highs")
        if res.status != 0:
            break
        x = (res.x[:6 * m] - res.x[6 * m:12 * m]).reshape(m, 6)
        if float(np.abs(x * scale.reshape(m, 6)).max(initial=0.0)) < TOLERANCE:
            break
        for q, i in enumerate(movable):
            rot = P.quat_to_matrix(P.axis_angle_to_quat(x[q, 3:])) @ P.quat_to_matrix(current[i, 3:])
            anchor = P.quat_to_matrix(anchors[i, 3:])
            rot, t = bounded(rot, current[i, :3] + x[q, :3], anchor, anchors[i, :3], cfg)
            current[i] = np.concatenate([t, P.matrix_to_quat(rot)])
    return current
