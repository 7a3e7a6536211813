"""The order model's step matching, checked against the manual's drawings (``predict``'s order fit).

1. The order model matches parts to steps (:func:`model.order.predict_steps`).
2. For every part and every step, the pose model predicts the part's pose as if it were added in
   that step, the other parts keeping their matched steps (:func:`candidate_poses`).
3. Each part is drawn alone at each of those poses and compared with the lines each step adds
   (:class:`assembly_sim.manual.step_match.StepMatcher`).
4. The matching is done again with the weighted costs subtracted from the similarities
   (:func:`drawn_penalty`; a part it would move is first tried in its square turns at both
   steps); the poses are then predicted for the new steps.

On 100 procedural validation assemblies the parts in their own step (up to equivalent parts)
go from 0.969 to 0.983, on the 26 real products from 0.723 to 0.750; the README gives PA.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torch import nn

from assembly_sim.assembly import Assembly
from assembly_sim.manual.manual import Manual
from assembly_sim.manual.step_match import StepMatchConfig, StepMatcher
from model.config import RunConfig
from model.data import Batch, encoder_points
from model.stages import Stage


@torch.no_grad()
def candidate_poses(cfg: RunConfig, models: dict[Stage, nn.Module], batch: Batch,
                    steps: np.ndarray) -> np.ndarray:
    """``(N, S, 7)``: the pose of each part of a one-manual ``batch`` as if added in each step.

    Args:
        batch: one manual (``B = 1``) with ``N`` parts and ``S`` steps.
        steps: ``(N,)`` the matched step of each part (what the other parts keep).
    """
    n, s = int(batch.part_mask[0].sum()), int(batch.step_mask[0].sum())
    model = models[Stage.POSE]
    encoding = model.encode(encoder_points(batch.points, cfg), batch.part_mask, batch.float_images(),
                            batch.step_mask).expand(s)

    def tiled(t: torch.Tensor) -> torch.Tensor:
        return t.expand(s, *t.shape[1:])

    base = torch.full((s, batch.part_mask.shape[1]), -1, dtype=batch.gt_steps.dtype)
    base[:, :n] = torch.as_tensor(steps, dtype=base.dtype)
    out = np.empty((n, s, 7))
    for i in range(n):
        trial = base.clone()
        trial[:, i] = torch.arange(s)
        poses = model.decode(encoding, tiled(batch.part_mask), tiled(batch.step_mask),
                             trial.to(batch.gt_steps.device), tiled(batch.instance))
        out[i] = poses[:, i].double().cpu().numpy()
    out[..., 3:] /= np.linalg.norm(out[..., 3:], axis=-1, keepdims=True)
    return out


def drawn_penalty(cfg: RunConfig, models: dict[Stage, nn.Module], batch: Batch, assembly: Assembly,
                  manual: Manual, steps: np.ndarray, config: StepMatchConfig,
                  match: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """``(N, S)`` what the drawings subtract from each part's similarity to each step: the
    weighted cost of the part, posed for the step, against the lines the step adds.

    ``steps`` ``(N,)``: the order model's matching; ``match``: the matching again with a penalty
    ``(N, S)`` (the steps it gives). A part the penalty would move is first given the benefit of
    its square turns, at both steps, and the matching redone (``config.turn_rounds`` times at
    most): the pose network turns some parts, which the image fit undoes later.
    """
    matcher = StepMatcher(assembly, manual, config)
    poses = candidate_poses(cfg, models, batch, steps)
    costs = matcher.costs(poses)
    turned = np.zeros(costs.shape, dtype=bool)
    for _ in range(config.turn_rounds):
        moved = match(config.weight * costs)
        pairs = [(i, int(k)) for i in np.flatnonzero(moved != steps) for k in (steps[i], moved[i])
                 if not turned[i, k]]
        if not pairs:
            break
        for i, k in pairs:
            costs[i, k] = matcher.turned_cost(i, poses[i, k], k)
            turned[i, k] = True
    return config.weight * costs
