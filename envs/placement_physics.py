"""The assembly envs' physics: the project's judge on the placed parts, beside their slots' ground truth.

After each placement the env's :class:`~assembly_sim.physics.judge.Judge` (built from the env's
:class:`~assembly_sim.physics.config.PhysicsConfig`) judges the placed parts at their commanded
poses, ``judge_parts(..., indices=placed)``: the same verdict the evaluation gives a prediction,
the placed parts lowered as a whole onto the floor (their absolute height is the distance term's
business, how they stand together the judge's).

Its reference is the ground truth of the same slots: the slots the placed parts claimed, alone at
their ground-truth poses, judged as their own reference (the product's own overlaps are its
joints), cached per set of slots across episodes. What counts against a placement is what that
reference does not do itself (DESIGN "Physics validation": each figure beside the ground
truth's; a manual's order can leave a partial ground truth unsupported or unstable for a step):

- a new interpenetrating pair: the judge's own rule, with the slots' ground-truth overlaps as the
  reference (handed to the judge in the placed parts' indices);
- a new unsupported part: one no contact can hold while its slot is held;
- new instability: the placed parts do not stand (:func:`stability`) while their slots do;
- with the ``"free"`` mode, a new displaced part: one that moves while its slot stays.

The reference is judged in slot indices and compared slot by slot, as the geometry is (equivalent
parts are interchangeable). The env hands :func:`judge_placement` what it reads and records the
:class:`PlacementPhysics` it returns; nothing here writes the env's state.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from assembly_sim.physics.judge import assembly_surfaces
from assembly_sim.physics.verdict import Verdict

if TYPE_CHECKING:
    from assembly_sim.assembly import Assembly
    from assembly_sim.physics.judge import Judge
    from assembly_sim.physics.shape import Hull

_REFERENCE_CACHE = 512
INFO_PREFIX = "physics_"
"""Every record field of the step's verdict is in ``info`` as ``physics_<field>``."""


def stability(verdict: Verdict) -> bool | None:
    """Whether the judged parts stand: the first stability mode the judge ran, in the order
    jointed (the headline), welded, free; None when it ran none."""
    for stable in (verdict.jointed_stable, verdict.welded_stable, verdict.free_stable):
        if stable is not None:
            return bool(stable)
    return None


class ScenePhysics:
    """Per-furniture physics state: part surfaces, collision hulls (free mode only) and the
    reference verdicts of slot sets (picklable; one env's, so one judge config's)."""

    def __init__(self, assembly: Assembly, hulls: list[list[Hull]] | None = None) -> None:
        self.surfaces = assembly_surfaces(assembly)
        self.gt_poses = np.asarray(assembly.poses, dtype=np.float64)
        self.hulls = hulls
        self._references: OrderedDict[frozenset[int], Verdict] = OrderedDict()

    def reference(self, judge: Judge, slots: frozenset[int]) -> Verdict:
        """The verdict on the ground truth of ``slots`` alone (slot indices; cached)."""
        if slots in self._references:
            self._references.move_to_end(slots)
            return self._references[slots]
        verdict = judge.judge_parts(self.surfaces, self.gt_poses, self.hulls, indices=sorted(slots),
                                    own_reference=True)
        self._references[slots] = verdict
        if len(self._references) > _REFERENCE_CACHE:
            self._references.popitem(last=False)
        return verdict


@dataclass(frozen=True)
class PlacementPhysics:
    """The physics of the partial assembly just after one placement.

    Attributes:
        part: the part just placed.
        slot_of: the ground-truth slot each placed part claimed, by part.
        verdict: the judge's verdict on the placed parts at their commanded poses (part indices).
        reference: the verdict on the ground truth of their slots (slot indices).
    """

    part: int
    slot_of: dict[int, int]
    verdict: Verdict
    reference: Verdict

    @property
    def partners(self) -> list[int]:
        """Parts the one just placed interpenetrates."""
        return _partners(self.part, self.verdict.interpenetrating_pairs)

    @property
    def new_partners(self) -> list[int]:
        """Parts the one just placed interpenetrates where their slots do not (as deeply)."""
        return _partners(self.part, self.verdict.new_interpenetrating_pairs)

    @property
    def penetration_depth(self) -> float:
        """Deepest reach between the part just placed and another."""
        return float(max((o[2] for o in self.verdict.overlaps if self.part in o[:2]), default=0.0))

    @property
    def new_unsupported(self) -> list[int]:
        """Placed parts no contact can hold while their slots are held."""
        held = set(self.reference.unsupported_parts)
        return [int(i) for i in self.verdict.unsupported_parts if self.slot_of[int(i)] not in held]

    @property
    def new_displaced(self) -> list[int]:
        """Free settling: placed parts displaced while their slots stay."""
        moved = set(self.reference.displaced_parts)
        return [int(i) for i in self.verdict.displaced_parts if self.slot_of[int(i)] not in moved]

    @property
    def new_unstable(self) -> bool:
        """The placed parts do not stand while the ground truth of their slots does."""
        return stability(self.verdict) is False and stability(self.reference) is not False

    def info(self) -> dict[str, Any]:
        """The step's ``info`` entries (fresh objects): ``physics_<field>`` for every record field
        of the verdict, then the figures relative to the reference and to the part just placed."""
        out = {INFO_PREFIX + k: v for k, v in self.verdict.record().items()}
        out.update(
            penetration_depth=self.penetration_depth,
            interpenetrating_parts=self.partners,
            new_interpenetrations=len(self.new_partners),
            new_unsupported_parts=self.new_unsupported,
            new_unstable=self.new_unstable,
        )
        if self.verdict.free_stable is not None:
            out["new_displaced_parts"] = self.new_displaced
        return out


def judge_placement(
    judge: Judge, phys: ScenePhysics, part: int, placed: list[int], poses: np.ndarray, slot_of: np.ndarray
) -> PlacementPhysics:
    """Judge the placed parts ``placed`` at ``poses`` ``(N, 7)`` after ``part`` was placed;
    ``slot_of`` ``(N,)``: the slot each placed part claimed."""
    slots = {int(i): int(slot_of[i]) for i in placed}
    reference = phys.reference(judge, frozenset(slots.values()))
    part_of = {s: i for i, s in slots.items()}
    # The judge reads a reference's overlaps by part pair: those of the slots, in part indices.
    overlaps = [[*sorted((part_of[int(a)], part_of[int(b)])), depth, fraction]
                for a, b, depth, fraction in reference.overlaps]
    verdict = judge.judge_parts(phys.surfaces, poses, phys.hulls, Verdict(overlaps=overlaps),
                                indices=sorted(slots))
    return PlacementPhysics(int(part), slots, verdict, reference)


def episode_physics(steps: list[PlacementPhysics]) -> dict[str, Any]:
    """Physics summary of a finished episode: the record of the final verdict (every part
    placed), its :func:`stability`, the ground truth's record beside it as ``gt``, the final
    figures relative to it, and how many steps left the partial assembly newly unstable or
    newly interpenetrating."""
    final = steps[-1]
    return {
        **final.verdict.record(),
        "stable": stability(final.verdict),
        "new_unsupported_parts": final.new_unsupported,
        "new_unstable": final.new_unstable,
        "steps_unstable": int(sum(s.new_unstable for s in steps)),
        "steps_with_new_interpenetrations": int(sum(bool(s.new_partners) for s in steps)),
        "gt": final.reference.record(),
    }


def _partners(part: int, pairs: list) -> list[int]:
    return sorted(int(j) for pair in pairs if part in pair for j in pair if j != part)
