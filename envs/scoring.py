"""Group-aware geometric scoring of an episode's placements (the env's geometry, decided here).

When a part is placed it *claims* the ground-truth slot of its equivalence group, among the slots
no earlier placement has claimed, that looks closest by the matching cost ``CD(T X_i, T_j X_j)``
of :mod:`assembly_sim.metrics` (a fast estimate, see :mod:`envs.matching`); the step's part CD is
the exact ``CD(T X_j, T_j X_j)`` against that slot. The episode's PA/SR at the end use the
official Hungarian matching over the whole assembly on exact distances (so they equal
:func:`assembly_sim.metrics.assembly_metrics`), computing only the distances the assignment needs.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from assembly_sim import pose as P
from assembly_sim.metrics import PA_THRESHOLD, matched_kendall_tau
from assembly_sim.metrics.matching import MATCH_CLAMP
from envs.matching import lazy_assignment
from envs.scene import Scene


class SlotScoring:
    """One episode's claimed slots and distances (picklable; fresh for every episode).

    Attributes:
        slot_of: ``(N,)`` ground-truth slot claimed by each placed part (-1 before it is placed).
        part_cd: ``(N,)`` chamfer distance of each placed part against its slot (NaN before).
    """

    def __init__(self, scene: Scene) -> None:
        n = scene.assembly.n_parts
        self.scene = scene
        self.slot_of = np.full(n, -1, dtype=np.int64)
        self._claimed = np.zeros(n, dtype=bool)
        # [gt slot, part] clamped matching cost CD(T_part X_part, T_slot X_slot): a lower bound
        # until computed exactly (see envs.matching).
        self._cost = np.full((n, n), MATCH_CLAMP)
        self._exact = np.zeros((n, n), dtype=bool)
        self._mats = np.tile(np.eye(4), (n, 1, 1))
        self.part_cd = np.full(n, np.nan)

    def place(self, part: int, pose: np.ndarray) -> tuple[int, float]:
        """Score the placement of ``part`` at ``pose``: ``(claimed slot, part CD)``."""
        asm, clouds, gt = self.scene.assembly, self.scene.clouds, self.scene.gt_matrices
        t_part = self._mats[part] = P.pose_to_matrix(pose)
        group = asm.groups[self.scene.group_of[part]]
        free = [j for j in group if not self._claimed[j]]
        estimate = {}
        if len(group) > 1:
            for j in group:
                low, estimate[j] = clouds.bounds(part, t_part, j, gt[j])
                self._cost[j, part] = min(low, MATCH_CLAMP)
        # Claim the free slot that looks closest (a cheap estimate; the final matching is exact).
        slot = min(free, key=lambda j: (estimate.get(j, 0.0), j))
        matched = clouds.chamfer(part, t_part, slot, gt[slot])
        self._cost[slot, part] = min(matched, MATCH_CLAMP)
        self._exact[slot, part] = True
        self._claimed[slot] = True
        self.slot_of[part] = slot
        # The part's distance puts its pose on the slot's own points (as the official metric).
        cd = matched if clouds.same(part, slot) else clouds.chamfer(slot, t_part, slot, gt[slot])
        self.part_cd[part] = cd
        return int(slot), float(cd)

    def episode_metrics(self, sequence: list[int]) -> dict[str, Any]:
        """PA, SR, KT and per-part CDs of the finished assembly after the official matching."""
        asm = self.scene.assembly
        n = asm.n_parts
        clouds, gt = self.scene.clouds, self.scene.gt_matrices
        perm = np.arange(n)
        for g in asm.groups:
            if len(g) > 1:
                g = np.asarray(g)

                def exact(r: int, c: int, g: np.ndarray = g) -> float:
                    return min(clouds.chamfer(g[c], self._mats[g[c]], g[r], gt[g[r]]), MATCH_CLAMP)

                rows, cols = lazy_assignment(self._cost[np.ix_(g, g)], self._exact[np.ix_(g, g)], exact)
                perm[g[rows]] = g[cols]
        part_cd = np.empty(n)
        for j in range(n):
            i = perm[j]
            cached = self.slot_of[i] == j
            part_cd[j] = self.part_cd[i] if cached else clouds.chamfer(j, self._mats[i], j, gt[j])
        ok = part_cd <= PA_THRESHOLD
        return {
            "pa": float(ok.mean()),
            "sr": float(ok.all()),
            "kt": matched_kendall_tau(sequence, perm, asm.order),
            "part_cd": [float(d) for d in part_cd],
        }
