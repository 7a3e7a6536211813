"""Poses and quaternions, in the project's one convention.

A pose is 7 floats ``[tx, ty, tz, qw, qx, qy, qz]``: a scalar-first unit quaternion ``q`` and a
translation ``t``, applied as ``p_world = R(q) @ p_canonical + t``. PyBullet and SciPy use
scalar-last ``(x, y, z, w)``; convert only at that boundary with :func:`wxyz_to_xyzw` and
:func:`xyzw_to_wxyz`.

All functions take numpy arrays and broadcast over leading batch dimensions.
"""

from __future__ import annotations

import itertools

import numpy as np

IDENTITY_POSE = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])


def normalize_quat(q: np.ndarray) -> np.ndarray:
    """Unit quaternions with non-negative scalar part (q and -q are the same rotation).

    Args:
        q: ``(..., 4)`` wxyz.
    """
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``). Shapes ``(..., 4)`` wxyz."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of a unit quaternion. ``(..., 4)`` wxyz."""
    q = np.asarray(q, dtype=np.float64)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices from quaternions: ``(..., 4)`` wxyz -> ``(..., 3, 3)``."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Quaternions (wxyz, w >= 0) from rotation matrices ``(..., 3, 3)`` -> ``(..., 4)``.

    Uses Shepperd's method: picks the numerically largest of the four candidate components.
    """
    m = np.asarray(m, dtype=np.float64)
    batch = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    tr = np.trace(m, axis1=1, axis2=2)
    cand = np.stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    k = np.argmax(cand, axis=1)
    q = np.empty((m.shape[0], 4))
    for i in range(m.shape[0]):
        r = m[i]
        if k[i] == 0:
            s = 2.0 * np.sqrt(max(1.0 + tr[i], 1e-12))
            q[i] = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
        elif k[i] == 1:
            s = 2.0 * np.sqrt(max(1.0 + r[0, 0] - r[1, 1] - r[2, 2], 1e-12))
            q[i] = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
        elif k[i] == 2:
            s = 2.0 * np.sqrt(max(1.0 + r[1, 1] - r[0, 0] - r[2, 2], 1e-12))
            q[i] = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
        else:
            s = 2.0 * np.sqrt(max(1.0 + r[2, 2] - r[0, 0] - r[1, 1], 1e-12))
            q[i] = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    return normalize_quat(q).reshape(*batch, 4)


def axis_angle_to_quat(rotvec: np.ndarray) -> np.ndarray:
    """Quaternions (wxyz) from rotation vectors (axis * angle in radians). ``(..., 3)`` -> ``(..., 4)``."""
    rotvec = np.asarray(rotvec, dtype=np.float64)
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(half)/angle -> 0.5 as angle -> 0 (Taylor), which keeps tiny rotations exact.
    scale = np.where(angle > 1e-8, np.sin(half) / np.maximum(angle, 1e-12), 0.5 - angle**2 / 48.0)
    return np.concatenate([np.cos(half), rotvec * scale], axis=-1)


def quat_to_axis_angle(q: np.ndarray) -> np.ndarray:
    """Rotation vectors from quaternions (wxyz). ``(..., 4)`` -> ``(..., 3)``, angle in [0, pi]."""
    q = normalize_quat(q)
    w = np.clip(q[..., :1], -1.0, 1.0)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, w)
    scale = np.where(s > 1e-8, angle / np.maximum(s, 1e-12), 2.0)
    return v * scale


def rotation_angle(q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
    """Angle in radians of the relative rotation between two quaternions. ``(..., 4)`` -> ``(...)``."""
    qa = normalize_quat(q_a)
    qb = normalize_quat(q_b)
    d = np.abs(np.sum(qa * qb, axis=-1))
    return 2.0 * np.arccos(np.clip(d, -1.0, 1.0))


def interpolate(a: np.ndarray, b: np.ndarray, fraction: float) -> np.ndarray:
    """The pose ``fraction`` of the way from pose ``a`` to pose ``b`` ``(7,)``: the translation
    linearly, the rotation along the shorter arc (slerp)."""
    qa, qb = normalize_quat(a[3:]), normalize_quat(b[3:])
    if qa @ qb < 0:
        qb = -qb
    turn = quat_to_axis_angle(quat_multiply(qb, quat_conjugate(qa)))
    q = quat_multiply(axis_angle_to_quat(fraction * turn), qa)
    return np.concatenate([a[:3] + fraction * (b[:3] - a[:3]), normalize_quat(q)])


def random_quat(rng: np.random.Generator, size: int | tuple[int, ...] = ()) -> np.ndarray:
    """Uniformly random rotations (Shoemake's method). Returns ``(*size, 4)`` wxyz."""
    size = (size,) if isinstance(size, int) else tuple(size)
    u1, u2, u3 = rng.random((3, *size))
    a, b = np.sqrt(1 - u1), np.sqrt(u1)
    q = np.stack(
        [
            a * np.sin(2 * np.pi * u2),
            a * np.cos(2 * np.pi * u2),
            b * np.sin(2 * np.pi * u3),
            b * np.cos(2 * np.pi * u3),
        ],
        axis=-1,
    )
    return normalize_quat(q)


def apply_pose(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Transform canonical points into the world: ``R(q) p + t``.

    Args:
        pose: ``(..., 7)`` poses.
        points: ``(..., P, 3)`` points, batch dimensions matching ``pose``'s.
    Returns:
        ``(..., P, 3)`` transformed points.
    """
    pose = np.asarray(pose, dtype=np.float64)
    rot = quat_to_matrix(pose[..., 3:])
    return np.einsum("...ij,...pj->...pi", rot, np.asarray(points, dtype=np.float64)) + pose[..., None, :3]


def pose_to_matrix(pose: np.ndarray) -> np.ndarray:
    """Homogeneous 4x4 matrices from poses. ``(..., 7)`` -> ``(..., 4, 4)``."""
    pose = np.asarray(pose, dtype=np.float64)
    out = np.zeros((*pose.shape[:-1], 4, 4))
    out[..., :3, :3] = quat_to_matrix(pose[..., 3:])
    out[..., :3, 3] = pose[..., :3]
    out[..., 3, 3] = 1.0
    return out


def matrix_to_pose(m: np.ndarray) -> np.ndarray:
    """Poses from homogeneous 4x4 matrices. ``(..., 4, 4)`` -> ``(..., 7)``."""
    m = np.asarray(m, dtype=np.float64)
    return np.concatenate([m[..., :3, 3], matrix_to_quat(m[..., :3, :3])], axis=-1)


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The pose ``a ∘ b`` (apply ``b`` first). Shapes ``(..., 7)``."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    t = np.einsum("...ij,...j->...i", quat_to_matrix(a[..., 3:]), b[..., :3]) + a[..., :3]
    return np.concatenate([t, normalize_quat(quat_multiply(a[..., 3:], b[..., 3:]))], axis=-1)


def inverse(pose: np.ndarray) -> np.ndarray:
    """Inverse poses. ``(..., 7)``."""
    pose = np.asarray(pose, dtype=np.float64)
    qi = quat_conjugate(pose[..., 3:])
    t = -np.einsum("...ij,...j->...i", quat_to_matrix(qi), pose[..., :3])
    return np.concatenate([t, qi], axis=-1)


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """Scalar-first to scalar-last (for PyBullet and SciPy only)."""
    q = np.asarray(q, dtype=np.float64)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    """Scalar-last (PyBullet, SciPy) to scalar-first."""
    q = np.asarray(q, dtype=np.float64)
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def _cube_rotations() -> np.ndarray:
    """``(24, 3, 3)`` the proper signed permutation matrices, the identity first."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            m[range(3), perm] = signs
            if np.linalg.det(m) > 0:
                out.append(m)
    return np.stack(out)


CUBE_ROTATIONS = _cube_rotations()
"""``(24, 3, 3)``: the rotations of a cube (square turns of a part's axes), the identity first."""


UNIT_TOLERANCE = 1e-3
"""How far from 1 a quaternion's norm may be, everywhere poses are read (then it is renormalised)."""


def validate_poses(
    poses: np.ndarray, n_parts: int | None = None, unit_tol: float = UNIT_TOLERANCE
) -> str | None:
    """Return a description of what is wrong with ``poses`` (``(N, 7)``), or None if they are valid.

    Checks the shape, finiteness and that each quaternion has unit norm within ``unit_tol``.
    """
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] != 7:
        return f"poses must have shape (N, 7), got {poses.shape}"
    if n_parts is not None and poses.shape[0] != n_parts:
        return f"expected {n_parts} poses (one per part), got {poses.shape[0]}"
    if not np.all(np.isfinite(poses)):
        return "poses contain NaN or infinite values"
    norms = np.linalg.norm(poses[:, 3:], axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > unit_tol)
    if bad.size:
        return f"quaternion of part {int(bad[0])} is not unit (norm {norms[bad[0]]:.4f})"
    return None
