"""The env's action parameterisation: a pose as a vector in ``[-1, 1]``.

An action's first six entries place one part:

- ``a[0:3]`` translation, scaled to the workspace box that contains every normalised shape
  (AABB diagonal 1, centred in x and y, resting on z = 0): ``t = (0.5 a0, 0.5 a1, 0.5 (a2 + 1))``,
  i.e. x, y in [-0.5, 0.5] and z in [0, 1].
- ``a[3:6]`` rotation as an axis-angle vector scaled by pi: ``rotvec = pi * a[3:6]`` (radians).
  Every rotation is reachable with each entry in [-1, 1] (angle <= pi); a longer vector is still
  a valid rotation, it only wraps around.

Out-of-range entries are clipped to [-1, 1] before decoding; NaN or infinite entries raise
``ValueError`` (silently turning them into a pose would hide an agent's bug).
"""

from __future__ import annotations

import numpy as np

from assembly_sim import pose as P

POSE_DIMS = 6
WORKSPACE_LOW = np.array([-0.5, -0.5, 0.0])
WORKSPACE_HIGH = np.array([0.5, 0.5, 1.0])
_CENTRE = 0.5 * (WORKSPACE_LOW + WORKSPACE_HIGH)
_HALF = 0.5 * (WORKSPACE_HIGH - WORKSPACE_LOW)


def check_action(action: np.ndarray, size: int) -> np.ndarray:
    """Validate and clip an action: ``(size,)`` float64 within [-1, 1].

    Raises:
        ValueError: wrong shape, or NaN / infinite entries.
    """
    a = np.asarray(action, dtype=np.float64)
    if a.shape != (size,):
        raise ValueError(f"action must have shape ({size},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.isfinite(a)).tolist()
        raise ValueError(f"action contains NaN or infinite values at indices {bad}")
    return np.clip(a, -1.0, 1.0)


def action_to_pose(action: np.ndarray) -> np.ndarray:
    """Decode the pose part of a (clipped) action.

    Args:
        action: ``(..., >=6)``; only the first six entries are read.
    Returns:
        ``(..., 7)`` pose ``[tx, ty, tz, qw, qx, qy, qz]``.
    """
    a = np.asarray(action, dtype=np.float64)
    t = _CENTRE + _HALF * a[..., 0:3]
    q = P.normalize_quat(P.axis_angle_to_quat(np.pi * a[..., 3:6]))
    return np.concatenate([t, q], axis=-1)


def pose_to_action(pose: np.ndarray) -> np.ndarray:
    """The six action entries that decode to ``pose`` (inverse of :func:`action_to_pose`).

    Args:
        pose: ``(..., 7)`` poses; the translation should lie inside the workspace.
    Returns:
        ``(..., 6)`` float64 action entries (translation clipped to [-1, 1]). The env computes in
        float64 and accepts them as they are: rounding to the space's float32 would move a part
        by about 3e-8, which turns the exactly flush joints of a ground truth into near-contacts.
    """
    pose = np.asarray(pose, dtype=np.float64)
    t = np.clip((pose[..., :3] - _CENTRE) / _HALF, -1.0, 1.0)
    r = P.quat_to_axis_angle(pose[..., 3:]) / np.pi
    return np.concatenate([t, r], axis=-1)
