"""The torch pose maths mirror assembly_sim.pose: same names, same convention, same numbers."""

from __future__ import annotations

import numpy as np
import torch

from assembly_sim import pose as P
from model import torch_pose as T
from tests.common import assert_close

# Torch-only helpers, each with the reason it has no numpy twin in assembly_sim.pose.
TORCH_ONLY = {"quat_rotate"}  # numpy rotates through quat_to_matrix; apply_pose is the shared name


def test_every_public_function_mirrors_a_numpy_one_by_name():
    assert set(T.__all__) - TORCH_ONLY <= set(dir(P))
    assert {"apply_pose"} <= set(T.__all__)


def test_apply_pose_and_rotation_match_numpy_with_batch_dims():
    rng = np.random.default_rng(0)
    q = P.random_quat(rng, (2, 5))
    p = rng.normal(size=(2, 5, 30, 3))
    ref = np.einsum("bnij,bnpj->bnpi", P.quat_to_matrix(q), p)
    assert_close(T.quat_rotate(torch.as_tensor(q), torch.as_tensor(p)), ref, atol=1e-10)
    pose = np.concatenate([rng.normal(size=(2, 5, 3)), q], axis=-1)
    assert_close(T.apply_pose(torch.as_tensor(pose), torch.as_tensor(p)), P.apply_pose(pose, p), atol=1e-10)


def test_apply_pose_is_differentiable():
    rng = np.random.default_rng(1)
    pose = torch.as_tensor(np.concatenate([rng.normal(size=(4, 3)), P.random_quat(rng, 4)], 1))
    pose.requires_grad_(True)
    out = T.apply_pose(pose, torch.as_tensor(rng.normal(size=(4, 10, 3))))
    out.sum().backward()
    assert pose.grad is not None and torch.all(torch.isfinite(pose.grad))
    assert torch.allclose(pose.grad[:, :3], torch.full((4, 3), 10.0, dtype=pose.dtype))  # d/dt of sum
