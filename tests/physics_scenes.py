"""Hand-built physics scenes with known answers, shared by the physics tests."""

from __future__ import annotations

import numpy as np
import trimesh

from assembly_sim import pose as P
from assembly_sim.physics.collision import convex_hull_of


def box_hulls(x: float, y: float, z: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """One-hull list of an origin-centred box of size ``x * y * z``."""
    return [convex_hull_of(trimesh.creation.box((x, y, z)).vertices)]


def l_shape() -> trimesh.Trimesh:
    """A non-convex L made of two 0.4 x 0.1 x 0.1 bars (volume 0.007)."""
    a = trimesh.creation.box((0.4, 0.1, 0.1))
    a.apply_translation((0.15, 0.0, 0.0))
    b = trimesh.creation.box((0.1, 0.4, 0.1))
    b.apply_translation((0.0, 0.15, 0.0))
    return trimesh.boolean.union([a, b])


def pose(t: tuple[float, float, float], rotvec: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """A 7-float pose from a translation and a rotation vector."""
    return np.concatenate([np.asarray(t, dtype=np.float64), P.axis_angle_to_quat(np.asarray(rotvec, float))])


def noisy_poses(poses: np.ndarray, rng: np.random.Generator, sigma_t: float = 0.05,
                sigma_r: float = 0.1) -> np.ndarray:
    """Ground-truth poses with Gaussian translation noise and a small random rotation (radians)."""
    out = np.array(poses, dtype=np.float64)
    out[:, :3] += rng.normal(0.0, sigma_t, (len(out), 3))
    turn = P.axis_angle_to_quat(rng.normal(0.0, sigma_r, (len(out), 3)))
    out[:, 3:] = P.normalize_quat(P.quat_multiply(turn, out[:, 3:]))
    return out
