"""Pose losses with group-aware matching, a differentiable chamfer distance and torch metrics.

Conventions follow the project (``DESIGN.md``) and the authors' code (Image-PA's losses):

- ``CD(A, B) = mean_a min_b |a-b|^2 + mean_b min_a |a-b|^2``.
- Predicted parts are matched to ground-truth parts inside each equivalence group by Hungarian
  assignment (scipy) on the detached per-pair CD matrix (clamped at 1); the losses and metrics
  then compare each prediction with its matched ground truth. Optionally (training with step
  guidance) a part is first paired with the equivalent part drawn at the step it was told, so
  it learns to go where its own step shows it rather than to any free equivalent slot.
- ``L_T``: squared translation error; ``L_C``: CD between the part rotated by the predicted and
  the ground-truth rotation (symmetry-tolerant); ``L_E``: mean squared distance between those
  rotated points (point-wise, a regulariser); ``L_S``: CD of the whole assembled shapes.
  Each is averaged over the real parts of a manual, then over the batch.
- Metrics (for validation while training): part CD_i, PA (fraction of CD_i <= 0.01), SR, SCD.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment

from assembly_sim.metrics.assembly_metrics import PA_THRESHOLD
from assembly_sim.metrics.matching import MATCH_CLAMP
from model.torch_pose import apply_pose, quat_rotate


def sq_distances(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Pairwise squared distances ``(..., P, Q)`` between ``a (..., P, 3)`` and ``b (..., Q, 3)``."""
    d = (a * a).sum(-1)[..., :, None] + (b * b).sum(-1)[..., None, :] - 2.0 * a @ b.transpose(-1, -2)
    return d.clamp_min(0.0)


def chamfer(a: torch.Tensor, b: torch.Tensor, chunk: int | None = None) -> torch.Tensor:
    """Chamfer distance ``(...)`` between ``a (..., P, 3)`` and ``b (..., Q, 3)`` (differentiable).

    ``chunk`` bounds how many leading items are compared at once (memory), for large clouds.
    """
    if chunk is None or a.dim() < 3 or a.shape[0] <= chunk:
        d = sq_distances(a, b)
        return d.amin(dim=-1).mean(dim=-1) + d.amin(dim=-2).mean(dim=-1)
    return torch.cat([chamfer(a[i : i + chunk], b[i : i + chunk]) for i in range(0, a.shape[0], chunk)])


@torch.no_grad()
def match_within_groups(
    pred: torch.Tensor,
    gt: torch.Tensor,
    points: torch.Tensor,
    group_ids: torch.Tensor,
    part_mask: torch.Tensor,
    steps: tuple[torch.Tensor, torch.Tensor] | None = None,
) -> torch.Tensor:
    """Group-aware Hungarian matching.

    Args:
        pred, gt: ``(B, N, 7)`` poses; points ``(B, N, P, 3)`` canonical points;
        group_ids ``(B, N)``; part_mask ``(B, N)``.
        steps: optional ``(input_steps, gt_steps)``, each ``(B, N)``: a prediction is then paired
            first with the equivalent ground-truth part added at the step it was told (its
            position guidance); only the others are matched by distance.
    Returns:
        ``(B, N)`` long: ``match[b, i]`` is the ground-truth part paired with predicted part ``i``
        (identity for singletons and padding).
    """
    b, n = part_mask.shape
    match = torch.arange(n, device=pred.device).repeat(b, 1)
    gids = group_ids.cpu().numpy()
    mask = part_mask.cpu().numpy()
    for bi in range(b):
        ids = gids[bi][mask[bi]]
        for g in np.unique(ids):
            members = np.flatnonzero((gids[bi] == g) & mask[bi])
            if len(members) < 2:
                continue
            m = torch.as_tensor(members, device=pred.device)
            pts = points[bi, m]
            posed_pred = apply_pose(pred[bi, m], pts)  # (G, P, 3)
            posed_gt = apply_pose(gt[bi, m], pts)
            k = len(members)
            cost = chamfer(
                posed_pred[:, None].expand(k, k, *pts.shape[1:]), posed_gt[None].expand(k, k, *pts.shape[1:])
            )
            cost = cost.clamp_max(MATCH_CLAMP)
            if steps is not None:
                told, drawn = steps[0][bi, m], steps[1][bi, m]
                cost = cost - 2.0 * MATCH_CLAMP * (told[:, None] == drawn[None, :]).to(cost.dtype)
            rows, cols = linear_sum_assignment(cost.cpu().numpy())
            match[bi, m[rows]] = m[cols]
    return match


def gather_parts(x: torch.Tensor, match: torch.Tensor) -> torch.Tensor:
    """``x (B, N, ...)`` re-indexed by ``match (B, N)``: ``out[b, i] = x[b, match[b, i]]``."""
    idx = match.view(*match.shape, *([1] * (x.dim() - 2))).expand(*match.shape, *x.shape[2:])
    return torch.gather(x, 1, idx)


def _masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Per-manual mean over real parts ``(B,)``, then the batch mean (a scalar)."""
    m = mask.to(values.dtype)
    return ((values * m).sum(1) / m.sum(1).clamp_min(1.0)).mean()


def pose_losses(
    pred: torch.Tensor,
    gt: torch.Tensor,
    points: torch.Tensor,
    group_ids: torch.Tensor,
    part_mask: torch.Tensor,
    weights: dict[str, float],
    shape_points: int | None = None,
    steps: tuple[torch.Tensor, torch.Tensor] | None = None,
) -> dict[str, torch.Tensor]:
    """The paper's pose loss ``lambda_T L_T + lambda_C L_C + lambda_E L_E + lambda_S L_S``.

    Args:
        pred, gt: ``(B, N, 7)`` predicted and ground-truth poses.
        points: ``(B, N, P, 3)`` canonical points (a random subset is fine).
        group_ids, part_mask: ``(B, N)``.
        weights: ``{"trans", "rot_cd", "rot_l2", "shape_cd"}``.
        shape_points: points per part in the shape chamfer (the first ones of ``points``).
        steps: ``(input_steps, gt_steps)`` for step-consistent matching (see
            :func:`match_within_groups`), or None for purely geometric matching as the paper.
    Returns:
        ``{"loss", "trans", "rot_cd", "rot_l2", "shape_cd"}`` scalars.
    """
    match = match_within_groups(pred, gt, points, group_ids, part_mask, steps)
    target = gather_parts(gt, match)
    l_t = ((pred[..., :3] - target[..., :3]) ** 2).sum(-1)
    valid = part_mask
    rot_pred = quat_rotate(pred[valid][:, 3:], points[valid])  # (M, P, 3) only real parts
    rot_gt = quat_rotate(target[valid][:, 3:], points[valid])
    l_c = torch.zeros_like(l_t)
    l_e = torch.zeros_like(l_t)
    l_c[valid] = chamfer(rot_pred, rot_gt)
    l_e[valid] = ((rot_pred - rot_gt) ** 2).sum(-1).mean(-1)
    sp = points[:, :, : (shape_points or points.shape[2])]
    posed_pred = apply_pose(pred, sp)
    posed_gt = apply_pose(target, sp)
    shape = []
    for b in range(pred.shape[0]):
        m = part_mask[b]
        shape.append(chamfer(posed_pred[b, m].reshape(-1, 3), posed_gt[b, m].reshape(-1, 3)))
    l_s = torch.stack(shape).mean()
    out = {
        "trans": _masked_mean(l_t, valid),
        "rot_cd": _masked_mean(l_c, valid),
        "rot_l2": _masked_mean(l_e, valid),
        "shape_cd": l_s,
    }
    out["loss"] = sum(weights[k] * out[k] for k in ("trans", "rot_cd", "rot_l2", "shape_cd"))
    return out


@torch.no_grad()
def assembly_metrics(
    pred: torch.Tensor,
    gt: torch.Tensor,
    points: torch.Tensor,
    group_ids: torch.Tensor,
    part_mask: torch.Tensor,
    threshold: float = PA_THRESHOLD,
) -> dict[str, torch.Tensor]:
    """Per-manual PA, SR, SCD (x 1e3) and part CDs, as the project's reference metrics define them.

    Ground-truth part ``i`` is paired with the prediction matched to it inside its group, and that
    predicted pose is applied to part ``i``'s own points.

    Returns:
        ``{"pa" (B,), "sr" (B,), "scd" (B,), "part_cd" (B, N) (0 for padding)}``.
    """
    match = match_within_groups(pred, gt, points, group_ids, part_mask)
    # match maps predictions to ground truth; metrics want, for each ground-truth part, its prediction.
    inv = torch.empty_like(match)
    inv.scatter_(1, match, torch.arange(match.shape[1], device=match.device).expand_as(match))
    matched_pred = gather_parts(pred, inv)
    b, n = part_mask.shape
    part_cd = torch.zeros(b, n, device=pred.device, dtype=pred.dtype)
    posed_pred = apply_pose(matched_pred[part_mask], points[part_mask])
    posed_gt = apply_pose(gt[part_mask], points[part_mask])
    part_cd[part_mask] = chamfer(posed_pred, posed_gt, chunk=16)
    ok = (part_cd <= threshold) & part_mask
    n_real = part_mask.sum(1).clamp_min(1)
    pa = ok.sum(1).to(pred.dtype) / n_real
    sr = (ok.sum(1) == part_mask.sum(1)).to(pred.dtype)
    counts = part_mask.sum(1).tolist()
    scd = []
    start = 0
    for k in counts:
        a, c = posed_pred[start : start + k].reshape(-1, 3), posed_gt[start : start + k].reshape(-1, 3)
        scd.append(_big_chamfer(a, c) * 1e3)
        start += k
    return {"pa": pa, "sr": sr, "scd": torch.stack(scd), "part_cd": part_cd}


def _big_chamfer(a: torch.Tensor, b: torch.Tensor, block: int = 4096) -> torch.Tensor:
    """Exact chamfer between two large clouds, in blocks so memory stays bounded."""

    def one_way(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        mins = [sq_distances(x[i : i + block], y).amin(dim=1) for i in range(0, len(x), block)]
        return torch.cat(mins).mean()

    return one_way(a, b) + one_way(b, a)
