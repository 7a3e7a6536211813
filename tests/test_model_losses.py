"""Torch losses and metrics: chamfer, group-aware matching, cross-check with the reference metrics."""

from __future__ import annotations

import numpy as np
import torch

from assembly_sim import pose as P
from assembly_sim.metrics.assembly_metrics import assembly_metrics as reference_metrics
from assembly_sim.metrics.chamfer import chamfer as reference_chamfer
from model.losses import (
    assembly_metrics,
    chamfer,
    match_within_groups,
    pose_losses,
)
from tests.common import assert_close, box_table

WEIGHTS = {"trans": 1.0, "rot_cd": 20.0, "rot_l2": 1.0, "shape_cd": 20.0}


def _tensors(asm, poses=None):
    pts = torch.as_tensor(asm.canonical_points(), dtype=torch.float64)[None]
    gt = torch.as_tensor(asm.poses, dtype=torch.float64)[None]
    pred = gt if poses is None else torch.as_tensor(poses, dtype=torch.float64)[None]
    gid = torch.as_tensor(asm.group_ids)[None]
    mask = torch.ones(1, asm.n_parts, dtype=torch.bool)
    return pred, gt, pts, gid, mask


def test_chamfer_matches_reference_and_is_differentiable():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(4, 50, 3)), rng.normal(size=(4, 70, 3))
    assert_close(chamfer(torch.as_tensor(a), torch.as_tensor(b)), reference_chamfer(a, b), rtol=1e-9)
    assert_close(chamfer(torch.as_tensor(a), torch.as_tensor(b), chunk=1), reference_chamfer(a, b), rtol=1e-9)
    ta = torch.as_tensor(a, dtype=torch.float32).requires_grad_()
    chamfer(ta, torch.as_tensor(b, dtype=torch.float32)).sum().backward()
    assert torch.isfinite(ta.grad).all() and ta.grad.abs().sum() > 0
    same = torch.as_tensor(a, dtype=torch.float32).requires_grad_()
    chamfer(same, same.detach()).sum().backward()  # coincident points: zero distance, finite gradient
    assert torch.isfinite(same.grad).all()


def test_matching_undoes_a_swap_inside_a_group():
    asm = box_table()
    swapped = asm.poses.copy()
    swapped[[1, 3]] = swapped[[3, 1]]  # two legs exchanged: still a perfect assembly
    pred, gt, pts, gid, mask = _tensors(asm, swapped)
    match = match_within_groups(pred, gt, pts, gid, mask)
    assert match[0].tolist() == [0, 3, 2, 1, 4]
    losses = pose_losses(pred, gt, pts, gid, mask, WEIGHTS)
    assert float(losses["loss"]) < 1e-8
    m = assembly_metrics(pred, gt, pts, gid, mask)
    assert float(m["pa"][0]) == 1.0 and float(m["sr"][0]) == 1.0


def test_metrics_agree_with_reference_implementation():
    asm = box_table()
    rng = np.random.default_rng(2)
    for sigma in (0.01, 0.05, 0.15):
        noisy = asm.poses.copy()
        noisy[:, :3] += rng.normal(size=(5, 3)) * sigma
        noisy[:, 3:] = P.normalize_quat(noisy[:, 3:] + rng.normal(size=(5, 4)) * sigma)
        noisy[[2, 4]] = noisy[[4, 2]]
        ref = reference_metrics(asm, noisy)
        ours = assembly_metrics(*_tensors(asm, noisy))
        assert_close(ours["part_cd"][0], ref["part_cd"], rtol=1e-6, atol=1e-9)
        assert float(ours["pa"][0]) == ref["pa"] and float(ours["sr"][0]) == ref["sr"]
        assert_close(float(ours["scd"][0]), ref["scd"], rtol=1e-6)


def test_losses_grow_with_error_and_respect_padding():
    asm = box_table()
    pred, gt, pts, gid, mask = _tensors(asm)
    off = pred.clone()
    off[0, 0, 2] += 0.1
    l0 = pose_losses(off, gt, pts, gid, mask, WEIGHTS)
    assert_close(float(l0["trans"]), 0.01 / 5, rtol=1e-9)
    # Padding a sixth (garbage) part changes nothing.
    pad = lambda x, v: torch.cat([x, torch.full_like(x[:, :1], v)], dim=1)  # noqa: E731
    l1 = pose_losses(pad(off, 3.0), pad(gt, 0.0), pad(pts, 1.0), pad(gid, -1), pad(mask, False), WEIGHTS)
    for k in l0:
        assert_close(float(l1[k]), float(l0[k]), rtol=1e-9, msg=k)


def test_step_consistent_matching_follows_the_told_steps():
    asm = box_table()
    swapped = asm.poses.copy()
    swapped[[1, 3]] = swapped[[3, 1]]
    pred, gt, pts, gid, mask = _tensors(asm, swapped)
    steps = torch.as_tensor(asm.steps)[None]
    # Told their own ground-truth steps, legs 1 and 3 sit in each other's places: that is wrong now.
    match = match_within_groups(pred, gt, pts, gid, mask, (steps, steps))
    assert match[0].tolist() == [0, 1, 2, 3, 4]
    assert float(pose_losses(pred, gt, pts, gid, mask, WEIGHTS, steps=(steps, steps))["trans"]) > 0.01
    # Told each other's steps, the same prediction is right.
    told = steps.clone()
    told[0, [1, 3]] = told[0, [3, 1]]
    assert float(pose_losses(pred, gt, pts, gid, mask, WEIGHTS, steps=(told, steps))["loss"]) < 1e-8
