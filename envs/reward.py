"""The assembly envs' reward: a weighted sum of named terms (as Gymnasium's MuJoCo envs do).

Dense mode, per placement (weights are env constructor arguments, defaults in brackets)::

    distance      = -distance_cost_weight [1.0]     * min(CD / 0.1, 1)
    correct       =  correct_reward_weight [1.0]    * 1[CD <= PA threshold]
    penetration   = -penetration_cost_weight [0.5]  * min(new interpenetrating pairs of the part, 2)
    stability     = -stability_cost_weight [1.0]    * 1[placed parts unstable where their slots stand]

The physics terms read the judge's verdict on the placed parts against the ground truth of the
same slots (:class:`envs.placement_physics.PlacementPhysics`) and are 0 when the env runs without
physics. Sparse mode has one term, ``success``: 1 on the last step when every part is within the
PA threshold, else 0. The reward is the sum of the terms in this order, and ``info`` holds each
as ``reward_<name>``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from envs.placement_physics import PlacementPhysics

REWARD_MODES = ("dense", "sparse")
CD_SCALE = 0.1  # a part CD at or beyond this costs the whole distance term
MAX_NEW_INTERPENETRATIONS = 2  # new pairs counted per step (one bad part should not swamp the rest)


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the dense reward's terms (see the module docstring)."""

    distance_cost_weight: float = 1.0
    correct_reward_weight: float = 1.0
    penetration_cost_weight: float = 0.5
    stability_cost_weight: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f"{f.name} must be a finite number, got {value!r}")


def dense_terms(
    part_cd: float, correct: bool, physics: PlacementPhysics | None, weights: RewardWeights
) -> dict[str, float]:
    """The weighted dense terms of one placement, in summation order (``physics`` None: off)."""
    terms = {
        "distance": weights.distance_cost_weight * -min(part_cd / CD_SCALE, 1.0),
        "correct": weights.correct_reward_weight * float(correct),
        "penetration": 0.0,
        "stability": 0.0,
    }
    if physics is not None:
        new_pairs = min(len(physics.new_partners), MAX_NEW_INTERPENETRATIONS)
        terms["penetration"] = weights.penetration_cost_weight * -new_pairs
        terms["stability"] = weights.stability_cost_weight * -float(physics.new_unstable)
    return terms


def sparse_terms(info: dict[str, Any], terminated: bool) -> dict[str, float]:
    """The sparse reward's one term."""
    return {"success": float(terminated and info["is_success"])}


def total(terms: dict[str, float]) -> float:
    """The reward: the terms summed in order."""
    reward = 0.0
    for value in terms.values():
        reward += value
    return float(reward)
