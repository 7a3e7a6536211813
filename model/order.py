"""Manual-guided part permutation learning (the paper's Sec. 3.3 and its order loss).

Part features ``f^P`` (PointNet) and step features ``g^I`` (patch tokens of each step's difference
image, max-pooled over the K patches) are compared by a dot product divided by a temperature
(0.75 in the authors' code; ``order_normalize`` makes it a cosine similarity, which keeps the
logits bounded when training from scratch). Training uses InfoNCE with batch-level negatives: one random
member of every equivalence group of every manual in the mini-batch is paired with the step it
is added in, and all the other sampled steps of the whole batch are its negatives. At
inference the similarity matrix (optionally Sinkhorn-normalised) goes through Hungarian
matching (scipy), which assigns every part a step.

Multi-part manuals (one step per group of equivalent parts): the units compared with steps are
the groups (mean of their members' features) and the similarity matrix is groups x steps.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from scipy.optimize import linear_sum_assignment
from torch import nn

from model.config import ModelConfig
from model.encoders import PointNetEncoder, StepEncoder


def encode_parts(encoder: nn.Module, points: torch.Tensor, part_mask: torch.Tensor) -> torch.Tensor:
    """Run ``encoder`` on the real parts only and scatter back: ``(B, N, P, 3)`` -> ``(B, N, D)``.

    Padded parts never enter the encoder, so they cannot leak into real parts (nor into
    BatchNorm statistics) and their features are zero.
    """
    feats = encoder(points[part_mask])
    out = feats.new_zeros(*part_mask.shape, feats.shape[-1])
    out[part_mask] = feats
    return out


# Octaves of the size encoding: the highest resolves about 1% of a size.
SIZE_FREQUENCIES = 6


def size_encoding(sizes: torch.Tensor) -> torch.Tensor:
    """``(..., C)`` positive sizes -> ``(..., C * (1 + 2 * SIZE_FREQUENCIES))``: logs and their sinusoids."""
    log = torch.log(sizes.clamp_min(1e-3))
    freqs = 2.0 ** torch.arange(SIZE_FREQUENCIES, device=sizes.device, dtype=sizes.dtype)
    angles = (log[..., None] * freqs).flatten(-2)
    return torch.cat([log, torch.sin(angles), torch.cos(angles)], dim=-1)


def line_boxes(images: torch.Tensor) -> torch.Tensor:
    """``(B, S, 1, H, W)`` step images -> ``(B, S, 4)``: width, height and centre of their lines' box.

    In image fractions; a blank image gives a zero box.
    """
    on = images[:, :, 0] > 0
    h, w = on.shape[-2:]

    def span(mask: torch.Tensor, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        idx = torch.arange(n, device=mask.device, dtype=images.dtype)
        lo = torch.where(mask, idx, torch.full_like(idx, n)).amin(-1)
        hi = torch.where(mask, idx, torch.full_like(idx, -1)).amax(-1)
        any_ = mask.any(-1)
        size = torch.where(any_, (hi - lo + 1) / n, torch.zeros_like(lo))
        centre = torch.where(any_, (hi + lo + 1) / (2 * n), torch.zeros_like(lo))
        return size, centre

    width, cx = span(on.any(-2), w)
    height, cy = span(on.any(-1), h)
    return torch.stack([width, height, cx, cy], dim=-1)


def _size_mlp(inputs: int, dim: int) -> nn.Module:
    return nn.Sequential(nn.Linear(inputs, dim), nn.ReLU(inplace=True), nn.Linear(dim, dim))


class OrderModel(nn.Module):
    """Part and step encoders whose features are aligned by contrastive learning.

    With ``order_size_features`` each side also embeds an exact size: a part's canonical box
    extents, a step's line box (:func:`line_boxes`), added to its feature before normalising.
    """

    def __init__(self, cfg: ModelConfig, pretrained: bool = True) -> None:
        super().__init__()
        self.part_encoder = PointNetEncoder(cfg.dim, cfg.pointnet_channels)
        self.step_encoder = StepEncoder(cfg, pretrained)
        self.temperature = cfg.order_temperature
        self.multi_part = cfg.multi_part
        self.normalize = cfg.order_normalize
        width = 1 + 2 * SIZE_FREQUENCIES
        self.part_size = _size_mlp(3 * width, cfg.dim) if cfg.order_size_features else None
        self.step_size = _size_mlp(2 * width + 2, cfg.dim) if cfg.order_size_features else None

    def forward(
        self,
        points: torch.Tensor,
        part_mask: torch.Tensor,
        images: torch.Tensor,
        step_mask: torch.Tensor,
        extents: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Part features ``(B, N, D)`` and max-pooled step features ``(B, S, D)``.

        Args:
            points: ``(B, N, P, 3)`` canonical part points; ``part_mask (B, N)`` marks real parts.
            images: ``(B, S, 1, H, W)`` step images in [0, 1]; ``step_mask (B, S)`` real steps.
            extents: ``(B, N, 3)`` part box extents (:attr:`model.data.Batch.extents`), needed
                with ``order_size_features``.
        """
        parts = encode_parts(self.part_encoder, points, part_mask)
        steps = self.step_encoder(images, step_mask).amax(dim=2)
        if self.part_size is not None:
            if extents is None:
                raise ValueError("this order model compares sizes: extents are required")
            parts = parts + self.part_size(size_encoding(extents)) * part_mask[..., None]
            box = line_boxes(images)
            step_in = torch.cat([size_encoding(box[..., :2]), box[..., 2:]], dim=-1)
            steps = steps + self.step_size(step_in) * step_mask[..., None]
        if self.normalize:
            parts, steps = F.normalize(parts, dim=-1), F.normalize(steps, dim=-1)
        return parts, steps


def unit_features(
    part_feats: torch.Tensor, part_mask: torch.Tensor, group_ids: torch.Tensor, multi_part: bool
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The things matched to steps: parts, or (multi-part) groups of equivalent parts.

    Args:
        part_feats: ``(B, N, D)``; part_mask ``(B, N)``; group_ids ``(B, N)`` (-1 for padding).
    Returns:
        ``(unit_feats (B, U, D), unit_mask (B, U), unit_of_part (B, N))``; for parts ``U = N``
        and ``unit_of_part`` is the identity; for groups a unit is the mean of its members.
    """
    b, n, _ = part_feats.shape
    if not multi_part:
        return part_feats, part_mask, torch.arange(n, device=part_feats.device).expand(b, n)
    gid = group_ids.clamp_min(0)
    m = int(group_ids.max().item()) + 1 if part_mask.any() else 1
    onehot = F.one_hot(gid, m).to(part_feats.dtype) * part_mask[..., None]  # (B, N, M)
    count = onehot.sum(dim=1)  # (B, M)
    feats = torch.einsum("bnm,bnd->bmd", onehot, part_feats) / count.clamp_min(1)[..., None]
    return feats, count > 0, gid


def unit_steps(
    part_steps: torch.Tensor, part_mask: torch.Tensor, unit_of_part: torch.Tensor, n_units: int
) -> torch.Tensor:
    """``(B, U)`` ground-truth step of each unit (-1 where the unit does not exist)."""
    b = part_steps.shape[0]
    out = torch.full((b, n_units), -1, dtype=torch.long, device=part_steps.device)
    bi, pi = torch.nonzero(part_mask, as_tuple=True)
    out[bi, unit_of_part[bi, pi]] = part_steps[bi, pi]
    return out


def sample_positive_pairs(
    unit_mask: torch.Tensor, unit_groups: torch.Tensor, generator: torch.Generator | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """One random unit per (manual, equivalence group) of the batch: ``(batch_idx, unit_idx)``.

    Taking a single member per group keeps identical parts of one manual from being each
    other's negatives (their features are the same, only their steps differ).
    """
    b, u = unit_mask.shape
    keys = torch.rand(b, u, generator=generator, device="cpu").to(unit_mask.device)
    keys = torch.where(unit_mask, keys, torch.full_like(keys, -1.0))
    gid = torch.where(unit_mask, unit_groups, torch.full_like(unit_groups, -1))
    n_groups = int(gid.max().item()) + 1 if unit_mask.any() else 0
    bs, us = [], []
    for g in range(n_groups):
        member = gid == g  # (B, U)
        has = member.any(dim=1)
        pick = torch.where(member, keys, torch.full_like(keys, -2.0)).argmax(dim=1)
        rows = torch.nonzero(has, as_tuple=True)[0]
        bs.append(rows)
        us.append(pick[rows])
    if not bs:
        empty = torch.zeros(0, dtype=torch.long, device=unit_mask.device)
        return empty, empty
    return torch.cat(bs), torch.cat(us)


def info_nce(f: torch.Tensor, g: torch.Tensor, temperature: float) -> tuple[torch.Tensor, torch.Tensor]:
    """InfoNCE of paired features ``f (Q, D)``, ``g (Q, D)``: pair q is positive, every other g a negative.

    Returns ``(loss, accuracy)``: the mean cross-entropy of each ``f_q`` against all ``g`` and the
    fraction of ``f_q`` whose own ``g_q`` scores highest.
    """
    logits = f @ g.T / temperature
    target = torch.arange(len(f), device=f.device)
    loss = F.cross_entropy(logits, target)
    acc = (logits.argmax(dim=1) == target).float().mean()
    return loss, acc


def info_nce_loss(
    unit_feats: torch.Tensor,
    step_feats: torch.Tensor,
    unit_mask: torch.Tensor,
    unit_step: torch.Tensor,
    unit_groups: torch.Tensor,
    temperature: float,
    generator: torch.Generator | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The order loss: InfoNCE over pairs sampled across the whole mini-batch.

    Args:
        unit_feats: ``(B, U, D)``; step_feats ``(B, S, D)``; unit_mask ``(B, U)``;
        unit_step: ``(B, U)`` ground-truth step of each unit; unit_groups ``(B, U)`` group ids.
    Returns:
        ``(loss, accuracy)`` of :func:`info_nce` on one sampled unit per group of every manual.
    """
    bi, ui = sample_positive_pairs(unit_mask, unit_groups, generator)
    return info_nce(unit_feats[bi, ui], step_feats[bi, unit_step[bi, ui]], temperature)


def similarity(unit_feats: torch.Tensor, step_feats: torch.Tensor, temperature: float) -> torch.Tensor:
    """``S = f^P (g^I)^T / tau``: ``(B, U, D)``, ``(B, S, D)`` -> ``(B, U, S)``."""
    return unit_feats @ step_feats.transpose(1, 2) / temperature


def sinkhorn(log_alpha: np.ndarray, iters: int) -> np.ndarray:
    """Sinkhorn normalisation in the log domain: ``(U, S)`` scores -> ``(U, S)`` doubly stochastic."""
    la = np.asarray(log_alpha, dtype=np.float64)
    for _ in range(iters):
        la = la - np.logaddexp.reduce(la, axis=1, keepdims=True)
        la = la - np.logaddexp.reduce(la, axis=0, keepdims=True)
    return np.exp(la)


def assign_steps(sim: np.ndarray, sinkhorn_iters: int = 0) -> np.ndarray:
    """Hungarian matching of units to steps maximising total similarity.

    Args:
        sim: ``(U, S)`` similarity of each unit to each step (``U <= S``).
        sinkhorn_iters: if > 0, match on the Sinkhorn-normalised probabilities instead (in the
            log domain Sinkhorn adds row and column constants, which cannot change the optimal
            permutation; on probabilities it can, which is the paper's "w/ Sinkhorn" variant).
    Returns:
        ``(U,)`` step of each unit.
    """
    sim = np.asarray(sim, dtype=np.float64)
    if sim.shape[0] > sim.shape[1]:
        raise ValueError(f"more units ({sim.shape[0]}) than steps ({sim.shape[1]})")
    score = sinkhorn(sim, sinkhorn_iters) if sinkhorn_iters > 0 else sim
    rows, cols = linear_sum_assignment(score, maximize=True)
    out = np.empty(sim.shape[0], dtype=np.int64)
    out[rows] = cols
    return out


@torch.no_grad()
def predict_steps(
    model: OrderModel,
    points: torch.Tensor,
    part_mask: torch.Tensor,
    group_ids: torch.Tensor,
    images: torch.Tensor,
    step_mask: torch.Tensor,
    sinkhorn_iters: int = 0,
    extents: torch.Tensor | None = None,
    penalty: Sequence[np.ndarray | None] | None = None,
) -> list[np.ndarray]:
    """Predicted step of every part of every manual in the batch (a list of ``(N_b,)`` arrays).

    In multi-part mode each group is assigned a step and all its members share it.
    ``penalty``: per manual, None or ``(N_b, S_b)`` subtracted from each part's similarity to
    each step before the matching (single-part models only; ``model.drawn_order``).
    """
    if penalty is not None and model.multi_part:
        raise ValueError("a penalty per part and step needs a single-part order model")
    parts, steps = model(points, part_mask, images, step_mask, extents)
    units, umask, unit_of_part = unit_features(parts, part_mask, group_ids, model.multi_part)
    sim = similarity(units, steps, model.temperature).cpu().numpy()
    for b, pen in enumerate(penalty or []):
        if pen is not None:
            n, s = pen.shape
            sim[b, :n, :s] -= pen
    umask_np, smask_np = umask.cpu().numpy(), step_mask.cpu().numpy()
    uop = unit_of_part.cpu().numpy()
    out = []
    for b in range(len(sim)):
        u_idx = np.flatnonzero(umask_np[b])
        s_idx = np.flatnonzero(smask_np[b])
        unit_step = assign_steps(sim[b][np.ix_(u_idx, s_idx)], sinkhorn_iters)
        step_of_unit = np.full(sim.shape[1], -1, dtype=np.int64)
        step_of_unit[u_idx] = s_idx[unit_step]
        n = int(part_mask[b].sum())
        steps = step_of_unit[uop[b, :n]]
        if not model.multi_part:
            steps = canonical_group_steps(steps, group_ids[b, :n].cpu().numpy())
        out.append(steps)
    return out


def canonical_group_steps(part_steps: np.ndarray, group_ids: np.ndarray) -> np.ndarray:
    """Give each equivalence group's steps to its members in part-index order.

    Equivalent parts have the same geometry, so any permutation of the steps matched to a group
    is an equally good matching; Hungarian's pick among those ties is arbitrary. This fixes it
    deterministically (lower part index, earlier step) without changing which steps the group gets.
    """
    out = np.asarray(part_steps).copy()
    for g in np.unique(group_ids):
        members = np.flatnonzero(group_ids == g)
        out[members] = np.sort(out[members])
    return out


def order_from_steps(part_steps: np.ndarray) -> list[int]:
    """Placement sequence from each part's step (ties, as in multi-part steps, by part index)."""
    steps = np.asarray(part_steps)
    return [int(i) for i in np.lexsort((np.arange(len(steps)), steps))]
