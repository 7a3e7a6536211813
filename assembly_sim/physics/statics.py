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

The linear program (``scipy.optimize.linprog``, HiGHS) finds contact forces that put every part
in force and torque equilibrium while using the smallest fraction ``s`` of the joints' capacity.
The assembly is jointed-stable when such forces exist with ``s <= 1``; ``s`` is reported as the
**joint utilisation** (infinite when no forces balance the loads at all: a part with nothing to
rest on, an assembly that tips over its footprint). It is deterministic and takes milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog
from scipy.sparse import coo_matrix

from assembly_sim.physics.config import GRAVITY
from assembly_sim.physics.surface_query import ContactPatch


@dataclass
class StaticsResult:
    """Outcome of :func:`static_equilibrium`.

    Attributes:
        utilisation: smallest fraction of the joints' capacity that balances every load
            (``inf`` when nothing does).
        unsupported: parts that no contact force can hold (their loads meet no contact);
            empty when the problem is feasible.
    """

    utilisation: float
    unsupported: list[int]

    @property
    def stable(self) -> bool:
        """The loads are carried within the joints' capacity."""
        return bool(self.utilisation <= 1.0)


def _tangents(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(n, t1)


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
    rows, cols, vals = [], [], []
    bounds: list[tuple[float, float | None]] = []
    cap_rows: list[tuple[int, float]] = []  # (column of an adhesion variable, its capacity)
    col = 0

    def add_force(part: int, sign: float, point: np.ndarray, direction: np.ndarray, column: int) -> None:
        r = index[part] * 6
        arm = point - coms[part]
        torque = np.cross(arm, direction)
        for axis in range(3):
            rows.extend((r + axis, r + 3 + axis))
            cols.extend((column, column))
            vals.extend((sign * direction[axis], sign * torque[axis]))

    def add_contact(i: int, j: int | None, patch: ContactPatch) -> None:
        nonlocal col
        t1, t2 = _tangents(patch.support_normals)
        for k in range(len(patch.support_points)):
            n, x = patch.support_normals[k], patch.support_points[k]
            for d in (t1[k], -t1[k], t2[k], -t2[k]):
                g = n + friction * d
                add_force(i, 1.0, x, g, col)
                if j is not None:
                    add_force(j, -1.0, x, g, col)
                bounds.append((0.0, None))
                col += 1
        for k in range(len(patch.joint_points)):
            x = patch.joint_points[k]
            for e in np.eye(3):
                add_force(i, 1.0, x, e, col)
                add_force(j, -1.0, x, e, col)
                bounds.append((None, None))
                cap_rows.append((col, joint_strength * float(patch.joint_areas[k])))
                col += 1

    for (i, j), patch in joints.items():
        if i in index and j in index:
            add_contact(i, j, patch)
    for i, patch in ground.items():
        if i in index:
            add_contact(i, None, patch)
    s_col = col
    bounds.append((0.0, None))
    n_var = col + 1
    rhs = np.zeros(6 * len(parts))
    down = np.array([0.0, 0.0, -1.0])
    for p in parts:
        r = index[p] * 6
        weight = masses[p] * GRAVITY * down
        load = loads[p] * down
        rhs[r:r + 3] = -(weight + load)
        rhs[r + 3:r + 6] = -np.cross(load_points[p] - coms[p], load)
    a_eq = coo_matrix((vals, (rows, cols)), shape=(6 * len(parts), n_var)).tocsr()
    # Forces in units of the largest load, so HiGHS's absolute tolerances are relative ones.
    scale = max(float(np.abs(rhs).max(initial=0.0)), 1e-12)
    # |adhesion| <= s * capacity, as two rows per variable.
    ub_rows, ub_cols, ub_vals = [], [], []
    for r, (c, cap) in enumerate(cap_rows):
        ub_rows.extend((2 * r, 2 * r, 2 * r + 1, 2 * r + 1))
        ub_cols.extend((c, s_col, c, s_col))
        ub_vals.extend((1.0, -cap / scale, -1.0, -cap / scale))
    a_ub = b_ub = None
    if cap_rows:
        a_ub = coo_matrix((ub_vals, (ub_rows, ub_cols)), shape=(2 * len(cap_rows), n_var)).tocsr()
        b_ub = np.zeros(2 * len(cap_rows))
    cost = np.zeros(n_var)
    cost[s_col] = 1.0
    res = linprog(cost, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=rhs / scale, bounds=bounds, method="highs")
    if res.status == 0:
        return StaticsResult(float(res.x[s_col]), [])
    touched = {i for pair in joints for i in pair} | set(ground)
    return StaticsResult(float("inf"), sorted(p for p in parts if p not in touched))
