"""Jointed stability as static equilibrium: a linear program over the contact forces.

The headline stability mode (DESIGN "Physics validation"). Parts in contact
(:mod:`~assembly_sim.physics.surface_query`) may push on each other without limit at their
support points (compression along the other surface's normal, inside the friction cone,
linearised as a 4-sided pyramid). Every face contact is in addition a joint: at its joint points
the parts may pull or shear on each other up to the joint's capacity, ``joint_strength * area``
of the point (screws, dowels, glue: a joint holds in proportion to the area it joins). The floor
only pushes, with friction. A grazing edge or corner has next to no face-contact area, so it
holds nothing and can only push along a line, which balances no torque about that line; a
hovering part has no contact at all.

Loads on each part: its weight (density 600 kg/m^3, g = 9.81, at its centre of mass) plus the
**service load**: ``service_load`` times the whole assembly's weight, spread over the assembly's
upward-facing free surfaces in proportion to their area (a person on a seat, books on a
shelf), each part taking its share at the centroid of its upward surface.

The linear program (``scipy.optimize.linprog``, HiGHS dual simplex; HiGHS' interior point
method where the simplex stalls, see :func:`_solve`) looks for contact forces
that put every part in force and torque equilibrium with every joint within its capacity
(variable bounds, so the program stays small: 6 equations a part), using the joints as little
as it can (the sum of each pull over its capacity). The assembly is jointed-stable when such
forces exist; the largest fraction of a joint point's capacity they use is reported as the
**joint utilisation** (infinite when no forces balance the loads: a part with nothing to rest
on, an assembly that tips over its footprint, a joint that would need more than its capacity).
It is deterministic. The judge's jointed check (loads and this program) took 22 ms on average
over 20 procedural test assemblies of 3 to 19 parts, 40 to 60 ms for a 17-part desk.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog
from scipy.sparse import coo_matrix

from assembly_sim.physics.config import GRAVITY
from assembly_sim.physics.surface_query import ContactPatch

# A program the dual simplex has not settled in this many iterations has stalled: the most that
# any of 189 judged programs of real and procedural products took was 810 (about 0.1 s). A count,
# not a time limit: the verdict must not depend on the machine's load.
SIMPLEX_ITERATIONS = 10_000


@dataclass
class StaticsResult:
    """Outcome of :func:`static_equilibrium`.

    Attributes:
        utilisation: the largest fraction of a joint point's capacity used by balancing forces
            that use the joints least (``inf`` when no forces within capacity balance the loads).
        unsupported: parts that no contact force can hold (their loads meet no contact);
            empty when the problem is feasible.
    """

    utilisation: float
    unsupported: list[int]

    @property
    def stable(self) -> bool:
        """The loads are carried within the joints' capacity."""
        return bool(np.isfinite(self.utilisation))


def _tangents(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(n, t1)


def _solve(cost: np.ndarray, a_eq, b_eq: np.ndarray, bounds: np.ndarray):
    """``linprog``: the dual simplex (exact vertex solutions, fast on these programs), or, when
    it stops without an answer (numerical trouble, or ``SIMPLEX_ITERATIONS`` run out), the interior
    point method. On a few nearly infeasible programs the simplex cycles: one of a refined desk
    (17 parts, 4204 columns) ran 324 s into "numerical difficulties", which the interior point
    method calls infeasible in 0.1 s."""
    res = linprog(cost, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs-ds",
                  options={"maxiter": SIMPLEX_ITERATIONS})
    if res.status in (0, 2):  # optimal, or infeasible
        return res
    return linprog(cost, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs-ipm")


def static_equilibrium(
    masses: np.ndarray,
    coms: np.ndarray,
    loads: np.ndarray,
    load_points: np.ndarray,
    joints: dict[tuple[int, int], ContactPatch],
    ground: dict[int, ContactPatch],
    parts: list[int],
    friction: float,
    joint_strength: float,
) -> StaticsResult:
    """Can contact forces hold the parts ``parts`` in equilibrium?

    Args:
        masses: ``(N,)`` part masses (kg).
        coms: ``(N, 3)`` world centres of mass.
        loads: ``(N,)`` downward service load on each part (N).
        load_points: ``(N, 3)`` where each part's service load acts.
        joints: per part pair ``(i, j)`` in contact, the contact as forces on ``i``.
        ground: per part its floor contact (no joint points).
        parts: the parts to balance (others are absent).
        friction: Coulomb coefficient.
        joint_strength: joint capacity per unit contact area (Pa).
    """
    index = {p: k for k, p in enumerate(parts)}
    rhs = np.zeros(6 * len(parts))
    down = np.array([0.0, 0.0, -1.0])
    for p in parts:
        r = index[p] * 6
        load = loads[p] * down
        rhs[r:r + 3] = -(masses[p] * GRAVITY * down + load)
        rhs[r + 3:r + 6] = -np.cross(load_points[p] - coms[p], load)
    # Forces in units of the largest load, so HiGHS's absolute tolerances are relative ones.
    scale = max(float(np.abs(rhs).max(initial=0.0)), 1e-12)
    contacts = [(i, j, c) for (i, j), c in joints.items() if i in index and j in index]
    contacts += [(i, -1, c) for i, c in ground.items() if i in index]
    # Support columns: 4 friction-pyramid generators per support point.
    sp = [(np.full(len(c.support_points), i), np.full(len(c.support_points), j), c.support_points,
           c.support_normals) for i, j, c in contacts]
    jp = [(np.full(len(c.joint_points), i), np.full(len(c.joint_points), j), c.joint_points,
           c.joint_areas) for i, j, c in contacts if len(c.joint_points)]
    # One column per force direction: (part i, other part j or -1, point, unit direction on i).
    cols: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    if sp:
        si, sj, sx, sn = (np.concatenate(a) for a in zip(*sp, strict=True))
        t1, t2 = _tangents(sn)
        gens = np.stack([sn + friction * d for d in (t1, -t1, t2, -t2)], axis=1)  # (S, 4, 3)
        cols.append((np.repeat(si, 4), np.repeat(sj, 4), np.repeat(sx, 4, axis=0), gens.reshape(-1, 3)))
    n_support = sum(len(c[0]) for c in cols)
    caps = np.zeros(0)
    if jp:
        ji, jj, jx, ja = (np.concatenate(a) for a in zip(*jp, strict=True))
        # A joint point holding less than a billionth of the largest load holds nothing; as a
        # column it would cost the inverse of its capacity (up to 1e300) and stall HiGHS.
        held = joint_strength * ja > 1e-9 * scale
        ji, jj, jx, ja = ji[held], jj[held], jx[held], ja[held]
        pulls = np.tile(np.concatenate([np.eye(3), -np.eye(3)]), (len(ji), 1))  # +-x, +-y, +-z
        cols.append((np.repeat(ji, 6), np.repeat(jj, 6), np.repeat(jx, 6, axis=0), pulls))
        caps = np.repeat(joint_strength * ja, 6)
    rows, colidx, vals = [], [], []
    if cols:
        owner, other, point, direction = (np.concatenate(a) for a in zip(*cols, strict=True))
        col = np.arange(len(owner))
        for part, sign in ((owner, 1.0), (other, -1.0)):
            keep = part >= 0  # the floor (-1) has no equations
            if not keep.any():
                continue
            r = 6 * np.array([index[int(p)] for p in part[keep]])
            d = sign * direction[keep]
            torque = np.cross(point[keep] - coms[part[keep]], d)
            for axis in range(3):
                rows += [r + axis, r + 3 + axis]
                colidx += [col[keep], col[keep]]
                vals += [d[:, axis], torque[:, axis]]
    n_var = n_support + len(caps)
    if not n_var:  # nothing touches anything: only a weightless, unloaded world stands
        ok = not np.any(rhs)
        return StaticsResult(0.0 if ok else float("inf"), [] if ok else list(parts))
    a_eq = coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(colidx))), shape=(6 * len(parts), n_var)
    ).tocsr()
    # Joint pulls within their capacity (bounds, not rows: the LP stays small), used as little as
    # possible relative to capacity; pushes are free.
    bounds = np.zeros((n_var, 2))
    bounds[:, 1] = np.inf
    cost = np.zeros(n_var)
    if len(caps):
        bounds[n_support:, 1] = caps / scale
        cost[n_support:] = scale / np.maximum(caps, 1e-300)
    res = _solve(cost, a_eq, rhs / scale, bounds)
    if res.status == 0:
        used = res.x[n_support:] * scale / np.maximum(caps, 1e-300)
        pull = used.reshape(-1, 6)
        per_point = np.abs(pull[:, :3] - pull[:, 3:]).max(axis=1, initial=0.0)
        return StaticsResult(float(per_point.max(initial=0.0)), [])
    touched = {i for pair in joints for i in pair} | set(ground)
    return StaticsResult(float("inf"), sorted(p for p in parts if p not in touched))
