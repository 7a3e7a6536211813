"""Gymnasium conventions of the two assembly envs: checker, seeding, fresh data, pickling, vector envs."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence
from gymnasium.utils.passive_env_checker import data_shares_objects

import envs
from assembly_sim import pose as P
from assembly_sim.metrics import assembly_metrics
from envs.action import pose_to_action
from tests.common import assert_close, box_stack, box_table


@pytest.fixture(scope="module")
def assemblies():
    return [box_table(), box_stack(3)]


def make(env_id, assemblies, **kw):
    kw.setdefault("physics", False)
    return gym.make(env_id, assemblies=assemblies, image_size=40, n_points=32, max_parts=8, **kw)


def rollout(env, seed, n_steps, action_seed=0):
    """Step results of ``n_steps`` random steps after a seeded reset (resetting when done)."""
    rng = np.random.default_rng(action_seed)
    out = [env.reset(seed=seed)]
    for _ in range(n_steps):
        step = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        out.append(step)
        if step[2]:
            out.append(env.reset())
    return out


@pytest.mark.parametrize("physics", [False, True])
@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_check_env_passes_without_warnings(env_id, physics, assemblies):
    env = make(env_id, assemblies, physics=physics)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_spaces_are_flat_dicts_sb3_accepts(assemblies):
    from stable_baselines3.common.preprocessing import is_image_space

    for env_id in envs.ENV_IDS:
        env = make(env_id, assemblies)
        space = env.observation_space
        assert isinstance(space, gym.spaces.Dict)
        assert not any(isinstance(s, gym.spaces.Dict | gym.spaces.Tuple) for s in space.values())
        assert is_image_space(space["diagram"]) and is_image_space(space["diagram_diff"])
        assert isinstance(env.action_space, gym.spaces.Box)
        assert env.action_space.shape == ((6,) if env_id == envs.ORDER_GIVEN_ID else (6 + 8,))
        assert ("target_part" in space.spaces) == (env_id == envs.ORDER_GIVEN_ID)


@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_same_seed_same_episode(env_id, assemblies):
    a = rollout(make(env_id, assemblies, physics=True), seed=7, n_steps=9)
    b = rollout(make(env_id, assemblies, physics=True), seed=7, n_steps=9)
    assert data_equivalence(a, b, exact=True)
    c = rollout(make(env_id, assemblies, physics=True), seed=7, n_steps=9, action_seed=1)
    assert not data_equivalence(a, c)


def test_observations_and_infos_are_fresh_objects(assemblies):
    env = make(envs.ORDER_GIVEN_ID, assemblies)
    steps = rollout(env, seed=0, n_steps=4)
    datas = [(s[0], s[-1]) for s in steps]
    for i in range(len(datas)):
        for j in range(i + 1, len(datas)):
            assert not data_shares_objects(datas[i][0], datas[j][0])
            assert not data_shares_objects(datas[i][1], datas[j][1])
    # Scribbling on a returned observation does not change the next one.
    obs, _ = env.reset(seed=3)
    obs["part_points"][:] = 99.0
    obs["diagram"][:] = 0
    obs2, *_ = env.step(env.action_space.sample())
    assert np.all(np.abs(obs2["part_points"]) <= 1.0) and obs2["diagram"].max() == 255


@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_env_pickles_mid_episode_and_continues_identically(env_id, assemblies):
    env = make(env_id, assemblies, render_mode="rgb_array", physics=True).unwrapped
    env.reset(seed=1)
    env.render()  # creates the renderer's PyBullet client, which must not travel
    env.step(np.zeros(env.action_space.shape, np.float32))
    clone = pickle.loads(pickle.dumps(env))
    action = np.full(env.action_space.shape, 0.3, np.float32)
    assert data_equivalence(env.step(action), clone.step(action), exact=True)
    assert clone.render().shape == env.render().shape
    env.close()
    clone.close()
    clone.close()  # closing twice is allowed


def test_async_vector_env_with_two_workers(assemblies):
    fns = [lambda: make(envs.ORDER_CHOSEN_ID, assemblies, physics=True) for _ in range(2)]
    vec = gym.vector.AsyncVectorEnv(fns)
    try:
        obs, infos = vec.reset(seed=[0, 1])
        assert obs["part_points"].shape == (2, 8, 32, 3)
        vec.action_space.seed(0)
        for _ in range(6):
            obs, rewards, terminated, truncated, infos = vec.step(vec.action_space.sample())
            assert rewards.shape == (2,) and np.all(np.isfinite(rewards))
        assert obs["diagram"].shape == (2, 1, 40, 40)
    finally:
        vec.close()


@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_nan_action_raises_value_error(env_id, assemblies):
    env = make(env_id, assemblies)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, np.float32)
    action[4] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        env.step(action)


@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_out_of_range_actions_are_clipped(env_id, assemblies):
    rng = np.random.default_rng(0)
    big = rng.uniform(-5, 5, make(env_id, assemblies).action_space.shape).astype(np.float32)
    results = []
    for action in (big, np.clip(big, -1, 1)):
        env = make(env_id, assemblies)
        env.reset(seed=2)
        results.append(env.step(action))
    assert data_equivalence(results[0], results[1], exact=True)


def test_order_env_places_the_best_scored_remaining_part(assemblies):
    env = make(envs.ORDER_CHOSEN_ID, [assemblies[0]]).unwrapped
    env.reset(seed=0)
    scores = np.linspace(-1, 1, 8).astype(np.float32)  # padding slots 5..7 score highest
    _, _, _, _, info = env.step(np.concatenate([np.zeros(6, np.float32), scores]))
    assert info["part"] == 4  # the best real part
    _, _, _, _, info = env.step(np.concatenate([np.zeros(6, np.float32), scores]))
    assert info["part"] == 3  # part 4 is placed: the next best


def test_step_after_the_end_raises_and_reset_options_pick_the_furniture(assemblies):
    env = make(envs.ORDER_GIVEN_ID, assemblies)
    _, info = env.reset(seed=0, options={"assembly_id": "stack3"})
    assert info["assembly_id"] == "stack3" and info["n_parts"] == 3
    for _ in range(3):
        *_, terminated, truncated, info = env.step(env.action_space.sample())
    assert terminated and not truncated and "episode" in info
    with pytest.raises(RuntimeError, match="reset"):
        env.step(env.action_space.sample())
    _, info = env.reset(options={"index": 0})
    assert info["assembly_id"] == "box_table"
    with pytest.raises(ValueError, match="no assembly"):
        env.reset(options={"assembly_id": "nope"})


def test_equivalent_parts_are_interchangeable(assemblies):
    """Legs placed at each other's ground-truth poses are all correct (group-aware matching)."""
    asm = assemblies[0]
    env = make(envs.ORDER_GIVEN_ID, [asm]).unwrapped
    obs, _ = env.reset(seed=0)
    legs = [i for g in asm.groups if len(g) > 1 for i in g]
    swap = dict(zip(legs, legs[1:] + legs[:1], strict=True))
    total = 0.0
    for _ in range(asm.n_parts):
        part = int(np.argmax(obs["target_part"]))
        obs, reward, terminated, _, info = env.step(pose_to_action(asm.poses[swap.get(part, part)]))
        assert info["correct"], info
        total += reward
    assert info["episode"]["pa"] == 1.0 and info["is_success"]
    assert total == pytest.approx(asm.n_parts, abs=1e-6)


def test_episode_metrics_equal_the_official_metrics(assemblies):
    asm = assemblies[0]
    rng = np.random.default_rng(4)
    # Some parts exact, some off: a mix of correct and wrong parts, legs shuffled among slots.
    poses = asm.poses.copy()
    poses[[1, 2, 3, 4]] = poses[[3, 1, 4, 2]]
    poses[:, :3] += rng.normal(0, 0.1, (asm.n_parts, 3)) * (rng.random((asm.n_parts, 1)) < 0.5)
    poses[:, 3:] = P.normalize_quat(poses[:, 3:] + rng.normal(0, 0.05, (asm.n_parts, 4)))
    env = make(envs.ORDER_CHOSEN_ID, [asm]).unwrapped
    env.reset(seed=0)
    order = list(rng.permutation(asm.n_parts))
    for part in order:
        scores = -np.ones(8, np.float32)
        scores[part] = 1.0
        *_, info = env.step(np.concatenate([pose_to_action(poses[part]), scores]))
    ref = assembly_metrics(asm, A_decoded(poses), order)
    got = info["episode"]
    assert got["pa"] == ref["pa"] and got["sr"] == ref["sr"] and got["kt"] == pytest.approx(ref["kt"])
    assert_close(got["part_cd"], ref["part_cd"], rtol=1e-6, atol=1e-12)
    assert 0.0 < got["pa"] < 1.0


def A_decoded(poses):
    """Poses after the action round trip (what the env actually placed)."""
    from envs.action import action_to_pose

    return action_to_pose(pose_to_action(poses))


def test_render_shows_diagram_beside_scene(assemblies):
    env = make(envs.ORDER_GIVEN_ID, assemblies, render_mode="rgb_array", render_size=96)
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (96, 192, 3) and first.dtype == np.uint8
    env.step(pose_to_action(env.unwrapped.assembly.poses[env.unwrapped.assembly.order[0]]))
    second = env.render()
    # The placed part appears in the scene half (in the placed-part colours, not grey/white).
    changed = np.any(first[:, 96:] != second[:, 96:], axis=2)
    assert changed.sum() > 20
