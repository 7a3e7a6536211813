"""The env's action codec: decoding, its inverse, clipping and NaN rejection."""

from __future__ import annotations

import numpy as np
import pytest

from assembly_sim import pose as P
from envs import action as A
from tests.common import assert_close, box_table


def test_pose_roundtrip_through_action():
    rng = np.random.default_rng(0)
    poses = np.concatenate(
        [rng.uniform(A.WORKSPACE_LOW, A.WORKSPACE_HIGH, (50, 3)), P.random_quat(rng, 50)], axis=1
    )
    decoded = A.action_to_pose(A.pose_to_action(poses))
    assert_close(decoded[:, :3], poses[:, :3], atol=1e-12)
    assert np.all(P.rotation_angle(decoded[:, 3:], poses[:, 3:]) < 1e-6)


def test_action_bounds_cover_every_rotation_and_the_workspace():
    rng = np.random.default_rng(1)
    a = A.pose_to_action(
        np.concatenate([rng.uniform(-0.5, 0.5, (200, 3)) + [0, 0, 0.5], P.random_quat(rng, 200)], 1)
    )
    assert np.all(np.abs(a) <= 1.0)
    assert_close(A.action_to_pose(-np.ones(6))[:3], A.WORKSPACE_LOW)
    assert_close(A.action_to_pose(np.ones(6))[:3], A.WORKSPACE_HIGH)


def test_ground_truth_poses_lie_in_the_workspace():
    asm = box_table()
    t = asm.poses[:, :3]
    assert np.all(t >= A.WORKSPACE_LOW) and np.all(t <= A.WORKSPACE_HIGH)


def test_check_action_clips_and_rejects_nan():
    a = A.check_action(np.array([2.0, -3.0, 0.5, 0.0, 0.0, 1.5]), 6)
    assert_close(a, [1.0, -1.0, 0.5, 0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="NaN"):
        A.check_action(np.array([0.0, np.nan, 0, 0, 0, 0]), 6)
    with pytest.raises(ValueError, match="shape"):
        A.check_action(np.zeros(5), 6)
