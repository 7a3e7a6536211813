"""Chamfer lower bounds and the lazy exact assignment behind the env's scoring."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

import envs
from assembly_sim import pose as P
from assembly_sim.datasets.procedural import generate
from assembly_sim.metrics import assembly_metrics, chamfer
from envs.action import action_to_pose, pose_to_action
from envs.agents import RandomAgent
from envs.matching import PartClouds, lazy_assignment
from tests.common import assert_close


def random_transforms(rng, n, spread):
    poses = np.concatenate([rng.normal(0, spread, (n, 3)), P.random_quat(rng, n)], axis=1)
    return P.pose_to_matrix(poses)


def test_exact_chamfer_matches_the_metrics_and_bounds_hold():
    asm = generate("chair", 3)
    clouds = PartClouds([p.points for p in asm.parts])
    rng = np.random.default_rng(0)
    pts = asm.canonical_points().astype(np.float64)
    for spread in (0.005, 0.05, 0.3):
        ta, tb = random_transforms(rng, 12, spread), random_transforms(rng, 12, spread)
        for k in range(12):
            a, b = rng.integers(asm.n_parts, size=2)
            exact = clouds.chamfer(a, ta[k], b, tb[k])
            ref = chamfer(pts[a] @ ta[k, :3, :3].T + ta[k, :3, 3], pts[b] @ tb[k, :3, :3].T + tb[k, :3, 3])
            assert exact == pytest.approx(float(ref), rel=1e-9, abs=1e-15)
            low, estimate = clouds.bounds(a, ta[k], b, tb[k])
            assert low <= exact + 1e-15
            assert estimate == pytest.approx(exact, rel=0.5, abs=2e-3)


def test_lazy_assignment_is_optimal_for_the_exact_costs():
    rng = np.random.default_rng(1)
    for _ in range(50):
        k = int(rng.integers(2, 7))
        exact_costs = rng.random((k, k)) ** 3
        bounds = exact_costs * rng.random((k, k))  # any lower bounds
        known = rng.random((k, k)) < 0.3
        bounds[known] = exact_costs[known]
        calls = []

        def compute(r, c, exact_costs=exact_costs, calls=calls):
            calls.append((r, c))
            return exact_costs[r, c]

        rows, cols = lazy_assignment(bounds, known, compute)
        ref_rows, ref_cols = linear_sum_assignment(exact_costs)
        assert exact_costs[rows, cols].sum() == pytest.approx(exact_costs[ref_rows, ref_cols].sum())
        assert len(set(calls)) == len(calls) <= k * k


@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_env_scores_equal_the_official_metrics_under_random_and_near_correct_actions(env_id):
    furniture = [generate("chair", 0), generate("storage", 2), generate("table", 4)]
    env = gym.make(env_id, assemblies=furniture, image_size=16, n_points=16, physics=False).unwrapped
    rng = np.random.default_rng(2)
    agent = RandomAgent(seed=5)
    for episode in range(9):
        obs, _ = env.reset(seed=episode)
        agent.reset(env, obs, {})
        asm = env.assembly
        placed = np.zeros((asm.n_parts, 7))
        order, terminated = [], False
        while not terminated:
            action = agent.act(obs).astype(np.float64)
            if "target_part" in obs:
                part = int(np.argmax(obs["target_part"]))
            else:  # the order env: choose a random remaining part
                part = int(rng.choice(np.flatnonzero(obs["placed"][: asm.n_parts] == 0)))
                action[6:] = -1.0
                action[6 + part] = 1.0
            if episode % 3:  # near-correct: a random equivalent slot's pose plus noise
                target = asm.poses[rng.choice(asm.groups[asm.group_ids[part]])].copy()
                target[:3] += rng.normal(0, 0.03 * (episode % 3), 3)
                action[:6] = pose_to_action(target)
            obs, _, terminated, _, info = env.step(action)
            assert info["part"] == part
            order.append(part)
            placed[part] = action_to_pose(np.clip(action, -1, 1))
        ref = assembly_metrics(asm, placed, order)
        got = info["episode"]
        assert got["pa"] == ref["pa"] and got["sr"] == ref["sr"], (episode, got, ref)
        assert_close(got["part_cd"], ref["part_cd"], rtol=1e-7, atol=1e-13)
