"""What each training stage computes: its loss on a batch and its validation figures.

- :func:`order_step` / :func:`validate_order`: the order stage (InfoNCE; step accuracy, group
  accuracy, Kendall tau of the Hungarian-matched steps).
- :func:`pose_step` / :func:`validate_pose`: the pose stage (the paper's pose loss; PA, SR, SCD).
- :func:`predicted_steps_for`: the trained order model's steps, the pose stage's input.

The training loop reaches them through :func:`step_function` and :func:`validation_function`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from model.config import RunConfig
from model.data import AssemblyDataset, Batch, collate, encoder_points, subsample_points
from model.losses import assembly_metrics, pose_losses
from model.order import info_nce, sample_positive_pairs
from model.stages import Stage

#: ``(model, batch, cfg, generator) -> {"loss": scalar, other figures...}``
StepFn = Callable[[nn.Module, Batch, RunConfig, torch.Generator], dict[str, torch.Tensor]]
#: ``(model, loader, cfg, device) -> {"val_...": value}``
ValidateFn = Callable[[nn.Module, Any, RunConfig, torch.device], dict[str, float]]


def _core(model: nn.Module) -> nn.Module:
    """The network inside a DistributedDataParallel wrapper (or the network itself)."""
    return model.module if hasattr(model, "module") else model


def order_step(
    model: nn.Module, batch: Batch, cfg: RunConfig, gen: torch.Generator
) -> dict[str, torch.Tensor]:
    """InfoNCE order loss of one batch (parts subsampled to ``data.encoder_points``).

    The positive pairs (one random member of every group of every manual, with its step) are
    drawn first and only those parts and steps are encoded: the loss sees nothing else, and it
    halves the work. In multi-part manuals all members of a group share its step, so the same
    draw gives one unit per step. Multi-view pairs need every step (each is fused with the one
    before it), so all steps are encoded then.
    """
    core = _core(model)
    bi, pi = sample_positive_pairs(batch.part_mask, batch.group_ids, gen)
    si = batch.gt_steps[bi, pi]
    part_mask = torch.zeros_like(batch.part_mask)
    part_mask[bi, pi] = True
    step_mask = batch.step_mask
    if not core.step_encoder.pair:
        step_mask = torch.zeros_like(batch.step_mask)
        step_mask[bi, si] = True
    pts = subsample_points(batch.points, cfg.data.encoder_points, gen)
    parts, steps = model(pts, part_mask, batch.float_images(), step_mask, batch.extents)
    loss, acc = info_nce(parts[bi, pi], steps[bi, si], core.temperature)
    return {"loss": loss, "acc": acc}


def pose_step(
    model: nn.Module, batch: Batch, cfg: RunConfig, gen: torch.Generator
) -> dict[str, torch.Tensor]:
    """Pose loss of one batch (one random point subset per part serves encoder and losses)."""
    d = cfg.data
    pts = subsample_points(batch.points, max(d.encoder_points, d.loss_points, d.shape_loss_points), gen)
    pred = model(
        pts[:, :, : d.encoder_points],
        batch.part_mask,
        batch.float_images(),
        batch.step_mask,
        batch.input_steps,
        batch.instance,
    )
    return pose_losses(
        pred,
        batch.poses,
        pts[:, :, : d.loss_points],
        batch.group_ids,
        batch.part_mask,
        cfg.pose_train.loss_weights,
        d.shape_loss_points,
        (batch.input_steps, batch.gt_steps) if cfg.pose_train.step_matching and cfg.model.use_pe else None,
    )


@torch.no_grad()
def validate_order(model: nn.Module, loader: Any, cfg: RunConfig, device: torch.device) -> dict[str, float]:
    """Step accuracy, group-level accuracy and Kendall tau of the Hungarian-matched steps."""
    from scipy.stats import kendalltau

    from model.order import predict_steps

    core = _core(model)
    core.eval()
    acc, gacc, kts = [], [], []
    for batch in loader:
        batch = batch.to(device)
        pred = predict_steps(
            core,
            encoder_points(batch.points, cfg),
            batch.part_mask,
            batch.group_ids,
            batch.float_images(),
            batch.step_mask,
            cfg.model.sinkhorn_iters,
            batch.extents,
        )
        for b, steps in enumerate(pred):
            n = len(steps)
            gt = batch.gt_steps[b, :n].cpu().numpy()
            gid = batch.group_ids[b, :n].cpu().numpy()
            acc.append(float(np.mean(steps == gt)))
            group_at_step = np.empty(int(gt.max()) + 1, dtype=np.int64)
            group_at_step[gt] = gid
            gacc.append(float(np.mean(group_at_step[steps] == gid)))
            if n > 1:
                tau = kendalltau(steps, gt, variant="b").statistic
                kts.append(float(tau) if np.isfinite(tau) else 0.0)
    return {
        "val_acc": float(np.mean(acc)),
        "val_group_acc": float(np.mean(gacc)),
        "val_kt": float(np.mean(kts)) if kts else float("nan"),
    }


@torch.no_grad()
def validate_pose(model: nn.Module, loader: Any, cfg: RunConfig, device: torch.device) -> dict[str, float]:
    """PA, SR and SCD on the validation manuals (their steps as the dataset feeds them).

    Metrics use the first ``data.val_points`` points of each part, which keeps validation cheap;
    ``assembly-sim evaluate`` gives the exact figures on all points.
    """
    core = _core(model)
    core.eval()
    pa, sr, scd = [], [], []
    for batch in loader:
        batch = batch.to(device)
        pred = core(
            encoder_points(batch.points, cfg),
            batch.part_mask,
            batch.float_images(),
            batch.step_mask,
            batch.input_steps,
            batch.instance,
        )
        pts = batch.points[:, :, : cfg.data.val_points]
        m = assembly_metrics(pred, batch.poses, pts, batch.group_ids, batch.part_mask)
        pa += m["pa"].tolist()
        sr += m["sr"].tolist()
        scd += m["scd"].tolist()
    return {"val_pa": float(np.mean(pa)), "val_sr": float(np.mean(sr)), "val_scd": float(np.mean(scd))}


def step_function(stage: Stage) -> StepFn:
    """The loss step of ``stage``."""
    return {Stage.ORDER: order_step, Stage.POSE: pose_step}[stage]


def validation_function(stage: Stage) -> ValidateFn:
    """The validation of ``stage``."""
    return {Stage.ORDER: validate_order, Stage.POSE: validate_pose}[stage]


def predicted_steps_for(
    order_model: nn.Module,
    datasets: list[AssemblyDataset],
    cfg: RunConfig,
    device: torch.device,
    progress: bool,
) -> dict[str, list[int]]:
    """The order model's step of every part of every sample (Hungarian on full point clouds)."""
    from model.order import predict_steps

    order_model.eval()
    out: dict[str, list[int]] = {}
    for ds in datasets:
        loader = torch.utils.data.DataLoader(ds, batch_size=16, shuffle=False, collate_fn=collate)
        for batch in tqdm(loader, desc="predict orders", unit="batch", leave=False, disable=not progress):
            batch = batch.to(device)
            steps = predict_steps(
                order_model,
                encoder_points(batch.points, cfg),
                batch.part_mask,
                batch.group_ids,
                batch.float_images(),
                batch.step_mask,
                cfg.model.sinkhorn_iters,
                batch.extents,
            )
            for i, s in zip(batch.ids, steps, strict=True):
                out[i] = [int(v) for v in s]
    return out
