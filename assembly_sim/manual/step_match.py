"""Which step draws which part: how well each part, posed for a step, matches the lines that step adds.

An order model matches parts to steps by learned features. On the 26 real products the shipped
one puts 28% of the parts in a wrong step (counted up to equivalent parts), against 3% on
procedural furniture, and a wrong step costs that part its pose too. The drawings say more: a
step's *new ink* (line pixels that were paper the step before) is the outline of the part it
adds. So each part is drawn alone at the pose it would take in each step, from that step's
camera, and compared with the step's new ink (:class:`StepMatcher`, by
:func:`~assembly_sim.manual.image_fit.best_shift`: mean truncated line distances both ways, at the
best image shift, since the pose network places parts better in shape than in position). The
costs, weighted, are subtracted from the order model's similarities before its Hungarian matching
(``model.predict``).

A part drawn alone also shows the lines its step hides behind earlier parts; the truncation
bounds what each of them costs. Only the images and cameras of the manual are read, never its
step contents.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from assembly_sim import pose as P
from assembly_sim.assembly import Assembly
from assembly_sim.manual.image_fit import (
    DEFAULT_IMAGE_FIT,
    MIN_INK,
    ImageFitConfig,
    LineTarget,
    best_shift,
    line_pixels,
    manual_style,
    new_ink,
    square_turns,
)
from assembly_sim.manual.lines import Compositor, part_layer, supersampled
from assembly_sim.manual.manual import Manual


@dataclass(frozen=True)
class StepMatchConfig:
    """Settings of the step matching (``predict``'s order fit).

    Attributes:
        weight: how much one pixel of match cost lowers a part's similarity to a step (in the
            order model's similarity units; 0 turns the fit off). Chosen on 100 procedural
            validation assemblies (seeds from 2000000): the parts in their own step went from
            0.969 to 0.983 with 0.5, and to 0.982 with 1 (a desk lost a part).
        shift: the shift search and truncation (:class:`ImageFitConfig`'s ``window_px``,
            ``coarse_px`` and ``truncate_px``).
        turn_rounds: how often the matching is redone after the parts it would move were tried
            in their square turns, at the step they had and the step they would get
            (:meth:`StepMatcher.turned_cost`; 0: never).
    """

    weight: float = 0.5
    shift: ImageFitConfig = DEFAULT_IMAGE_FIT
    turn_rounds: int = 3

    def __post_init__(self) -> None:
        if not self.weight >= 0:
            raise ValueError(f"weight must not be negative, got {self.weight}")
        if self.turn_rounds < 0:
            raise ValueError(f"turn_rounds must not be negative, got {self.turn_rounds}")


DEFAULT_STEP_MATCH = StepMatchConfig()


class StepMatcher:
    """The drawings of one manual, read once, against which parts posed for its steps are matched.

    Args:
        assembly: the parts (their meshes; ground-truth poses are not read).
        manual: the step images and cameras.
        config: the settings.
    """

    def __init__(self, assembly: Assembly, manual: Manual, config: StepMatchConfig = DEFAULT_STEP_MATCH):
        self.assembly, self.manual, self.config = assembly, manual, config
        self._style = manual_style(manual)
        self._ink = [LineTarget(ink, config.shift) for ink in new_ink(manual)]  # read once per step

    def cost(self, i: int, pose: np.ndarray, k: int) -> float:
        """Part ``i`` drawn alone at ``pose`` ``(7,)`` from step ``k``'s camera against the step's
        new ink, in pixels (see :meth:`costs`)."""
        fine = supersampled(self.manual.cameras[k], int(self._style.supersample))
        comp = Compositor(fine.height, fine.width)
        part = self.assembly.parts[i]
        comp.add(part_layer(P.apply_pose(pose, part.vertices), part.faces, fine, self._style), i)
        lines, ink = line_pixels(comp, self._style), self._ink[k]
        if lines.sum() < MIN_INK or len(ink.flat_pixels) < MIN_INK:
            return 2.0 * self.config.shift.truncate_px
        return min(best_shift(lines, ink, self.config.shift)[:2])

    def costs(self, poses: np.ndarray) -> np.ndarray:
        """How well each part, drawn alone at its pose for each step, matches that step's new ink.

        Args:
            poses: ``(N, S, 7)`` the pose of part ``i`` if it were added in step ``s``.
        Returns:
            ``(N, S)`` match costs in pixels, lower is better. A pair where the part or the step
            draws fewer than ``MIN_INK`` line pixels costs twice the truncation (the most a match
            can cost): a part hidden or out of view cannot be told apart there.
        """
        n, s = self.assembly.n_parts, self.manual.n_steps
        poses = np.asarray(poses, dtype=np.float64)
        if poses.shape != (n, s, 7):
            raise ValueError(f"expected ({n}, {s}, 7) poses, got {poses.shape}")
        return np.array([[self.cost(i, poses[i, k], k) for k in range(s)] for i in range(n)])

    def turned_cost(self, i: int, pose: np.ndarray, k: int) -> float:
        """The best :meth:`cost` of part ``i`` at ``pose`` ``(7,)`` in step ``k`` over the 24 square
        turns of its axes: the pose network may turn a part a quarter or half turn, which the
        image fit would undo, and that must not count against the step."""
        return min(self.cost(i, trial, k) for trial in (pose, *square_turns(pose)))
