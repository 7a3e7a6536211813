"""Stable-Baselines3 compatibility: its env checker and a short PPO run on both env ids."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import envs
from envs.wrappers import FlattenVectors
from tests.common import box_stack, box_table


def make(env_id, physics=True):
    return gym.make(
        env_id,
        assemblies=[box_table(), box_stack(3)],
        image_size=40,
        n_points=32,
        max_parts=6,
        physics=physics,
    )


@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_sb3_checker_passes_on_flattened_vectors(env_id):
    env = FlattenVectors(make(env_id, physics=False))
    obs, _ = env.reset(seed=0)
    assert obs["part_points"].shape == (6 * 32 * 3,) and obs["diagram"].shape == (1, 40, 40)
    assert obs in env.observation_space
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env, warn=True)


@pytest.fixture
def one_torch_thread():
    """PPO's small networks gain nothing from threads, and on a shared machine they cost 10x."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_ppo_multi_input_policy_trains_a_few_hundred_steps(env_id, one_torch_thread):
    env = make(env_id)
    model = PPO(
        "MultiInputPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu", verbose=0
    )
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == env.action_space.shape and np.all(np.isfinite(action))
