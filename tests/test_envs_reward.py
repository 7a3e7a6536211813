"""The envs' reward: named weighted terms in info, adding up to the reward; weights as arguments."""

from __future__ import annotations

import math
import re
from pathlib import Path

import gymnasium as gym
import pytest

import envs
from assembly_sim.predictions_file import Prediction
from envs.agents import ManualPAAgent, OracleAgent
from tests.common import box_table

DENSE = ("reward_distance", "reward_correct", "reward_penetration", "reward_stability")


def _episode(agent, **kw):
    env = gym.make(envs.ORDER_GIVEN_ID, assemblies=[box_table()], image_size=40, n_points=32, **kw)
    obs, info = env.reset(seed=0)
    agent.reset(env.unwrapped, obs, info)
    steps, done = [], False
    while not done:
        obs, reward, terminated, truncated, info = env.step(agent.act(obs))
        steps.append((reward, info))
        done = terminated or truncated
    env.close()
    return steps


def _faulty_agent():
    """Ground truth, except that the second part is put into the first and the top hovers."""
    asm = box_table()
    poses = asm.poses.copy()
    first, second, top = asm.order[0], asm.order[1], asm.order[-1]
    poses[second] = poses[first]
    poses[second, 0] += 0.01
    poses[top, 2] += 0.2
    return ManualPAAgent({asm.id: Prediction(poses, list(asm.order))})


@pytest.fixture(scope="module")
def faulty_steps():
    return _episode(_faulty_agent(), physics=True)


def test_dense_terms_add_up_to_the_reward_and_follow_the_documented_formula(faulty_steps):
    assert any(info["reward_penetration"] < 0 for _, info in faulty_steps)
    assert faulty_steps[-1][1]["reward_stability"] == -1.0  # the hovering top
    for reward, info in faulty_steps:
        terms = [info[k] for k in DENSE]
        assert reward == sum(terms) and not any(k.startswith("reward_") and k not in DENSE for k in info)
        formula = (
            -min(info["part_cd"] / 0.1, 1.0)
            + float(info["part_cd"] <= 0.01)
            - 0.5 * min(info["new_interpenetrations"], 2)
            - 1.0 * float(info["new_unstable"])
        )
        assert reward == formula


def test_weights_are_constructor_arguments(faulty_steps):
    weights = dict(
        distance_cost_weight=2.0,
        correct_reward_weight=0.0,
        penetration_cost_weight=3.0,
        stability_cost_weight=0.25,
    )
    again = _episode(_faulty_agent(), physics=True, **weights)
    scale = dict(zip(DENSE, (2.0, 0.0, 6.0, 0.25), strict=True))  # against the default weights
    for (_, base), (reward, info) in zip(faulty_steps, again, strict=True):
        for k in DENSE:
            assert info[k] == pytest.approx(scale[k] * base[k], abs=1e-15)
        assert reward == pytest.approx(sum(info[k] for k in DENSE), abs=1e-12)
    with pytest.raises(ValueError, match="penetration_cost_weight"):
        gym.make(envs.ORDER_GIVEN_ID, assemblies=[box_table()], penetration_cost_weight=math.nan)


def test_without_physics_the_physics_terms_are_zero_and_sparse_has_one_term():
    steps = _episode(OracleAgent(), physics=False)
    assert all(info["reward_penetration"] == info["reward_stability"] == 0.0 for _, info in steps)
    assert not any(k.startswith("physics_") for _, info in steps for k in info)
    assert sum(r for r, _ in steps) == pytest.approx(box_table().n_parts)
    sparse = _episode(OracleAgent(), physics=False, reward_mode="sparse")
    assert [info["reward_success"] for _, info in sparse] == [0.0] * (len(sparse) - 1) + [1.0]
    assert all(r == info["reward_success"] for r, info in sparse)
    assert not any(k in info for _, info in sparse for k in DENSE)


def test_nothing_outside_the_env_class_touches_its_private_state():
    root = Path(envs.__file__).parent
    for path in root.glob("*.py"):
        if path.name != "base.py":
            assert not re.search(r"\benv\._", path.read_text()), path.name
