"""Poses and quaternions in torch, the differentiable twin of :mod:`assembly_sim.pose`.

Same convention and, where both have a function, the same name and meaning: a pose is
``[tx, ty, tz, qw, qx, qy, qz]`` (scalar-first unit quaternion), applied as
``p_world = R(q) p_canonical + t``. Functions broadcast over leading batch dimensions and keep
autograd. :func:`quat_rotate` has no numpy twin (numpy code rotates through
:func:`assembly_sim.pose.quat_to_matrix`); it is :func:`apply_pose` without the translation.
"""

from __future__ import annotations

import torch

__all__ = ["apply_pose", "quat_rotate"]


def quat_rotate(q: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Rotate ``points (..., P, 3)`` by unit quaternions ``q (..., 4)`` (wxyz): ``R(q) p``."""
    # Rodrigues in quaternion form: p + w t + v x t with t = 2 v x p (no matrix is built).
    w, v = q[..., None, :1], q[..., None, 1:]
    t = 2.0 * torch.cross(v.expand_as(points), points, dim=-1)
    return points + w * t + torch.cross(v.expand_as(points), t, dim=-1)


def apply_pose(pose: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Transform canonical points into the world: ``R(q) p + t``.

    Args:
        pose: ``(..., 7)`` poses.
        points: ``(..., P, 3)`` points, batch dimensions matching ``pose``'s.
    Returns:
        ``(..., P, 3)`` transformed points.
    """
    return quat_rotate(pose[..., 3:], points) + pose[..., None, :3]
