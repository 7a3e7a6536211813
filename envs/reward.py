"""The assembly envs' reward: a weighted sum of named terms (as Gymnasium's MuJoCo envs do).

Dense mode, per placement (weights are env constructor arguments, defaults in brackets)::

    distance      = -distance_cost_weight [1.0]     * min(CD / 0.1, 1)
    correct       =  correct_reward_weight [1.0]    * 1[CD <= PA threshold]
    penetration   = -penetration_cost_weight [0.5]  * min(new interpenetrating pairs, 2)
    displacement  = -displacement_cost_weight [1.0] * newly displaced parts / placed parts

with the physics terms 0 when the env runs without physics. Sparse mode has one term,
``success``: 1 on the last step when every part is within the PA threshold, else 0. The reward
is the sum of the terms in this order, and ``info`` holds each as ``reward_<name>``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

REWARD_MODES = ("dense", "sparse")
CD_SCALE = 0.1  # a part CD at or beyond this costs the whole distance term
MAX_NEW_INTERPENETRATIONS = 2  # new pairs counted per step (one bad part should not swamp the rest)


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the dense reward's terms (see the module docstring); the defaults are the
    reward the envs have always given."""

    distance_cost_weight: float = 1.0
    correct_reward_weight: float = 1.0
    penetration_cost_weight: float = 0.5
    displacement_cost_weight: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f"{f.name} must be a finite number, got {value!r}")


def dense_terms(info: dict[str, Any], weights: RewardWeights, physics: bool) -> dict[str, float]:
    """The weighted dense terms of one placement's ``info``, in summation order."""
    terms = {
        "distance": weights.distance_cost_weight * -min(info["part_cd"] / CD_SCALE, 1.0),
        "correct": weights.correct_reward_weight * float(info["correct"]),
        "penetration": 0.0,
        "displacement": 0.0,
    }
    if physics:
        new_pairs = min(info["new_interpenetrations"], MAX_NEW_INTERPENETRATIONS)
        terms["penetration"] = weights.penetration_cost_weight * -new_pairs
        terms["displacement"] = weights.displacement_cost_weight * -(
            info["new_displaced"] / max(info["placed_count"], 1)
        )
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
