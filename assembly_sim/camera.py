"""Manual cameras: the fixed view 0 and the eight cube-vertex views.

Conventions: world Z up; an assembled shape is normalised (AABB diagonal 1, resting on z = 0,
centred in x and y), its front faces -Y. Every camera looks at the centre of the shape's bounding
box from a distance at which its bounding sphere fills the field of view.

- View 0: the front three-quarter view used for every single-view manual and for the last step of
  a multi-view manual: from the front-right (-Y, +X), above.
- Views 1..8: the eight vertices of a cube around the object, ``(sx, sy, sz)`` with each sign in
  ``{-1, +1}`` in binary order (view ``1 + 4*a + 2*b + c`` has signs from bits ``a, b, c``; bit 1 is +).

Projection is a pinhole with square pixels: ``u = fx * x_c / z_c + cx``, ``v = fy * y_c / z_c + cy``
in the OpenCV camera frame (x right, y down, z forward), with ``fx = fy = (H / 2) / tan(fov_y / 2)``
and ``(cx, cy) = (W / 2, H / 2)``. ``extrinsic`` maps world to camera coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N_VIEWS = 9
VIEW0_DIRECTION = np.array([0.55, -1.0, 0.65])
FOV_Y_DEG = 40.0


@dataclass(frozen=True)
class Camera:
    """A pinhole camera. ``eye``/``target``/``up`` are world-frame 3-vectors."""

    eye: np.ndarray
    target: np.ndarray
    up: np.ndarray
    fov_y_deg: float
    width: int
    height: int

    @property
    def intrinsic(self) -> np.ndarray:
        """``(3, 3)`` pixel intrinsics K."""
        f = 0.5 * self.height / np.tan(np.deg2rad(self.fov_y_deg) / 2)
        return np.array([[f, 0.0, self.width / 2], [0.0, f, self.height / 2], [0.0, 0.0, 1.0]])

    @property
    def extrinsic(self) -> np.ndarray:
        """``(4, 4)`` world-to-camera transform (OpenCV axes: x right, y down, z forward)."""
        forward = self.target - self.eye
        forward = forward / np.linalg.norm(forward)
        right = np.cross(forward, self.up)
        right = right / np.linalg.norm(right)
        down = np.cross(forward, right)
        rot = np.stack([right, down, forward])
        out = np.eye(4)
        out[:3, :3] = rot
        out[:3, 3] = -rot @ self.eye
        return out

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project world points ``(P, 3)`` to pixels ``(P, 2)`` (u, v) and depths ``(P,)``."""
        ext = self.extrinsic
        cam = points @ ext[:3, :3].T + ext[:3, 3]
        z = cam[:, 2]
        uv = (cam[:, :2] / z[:, None]) @ self.intrinsic[:2, :2].T + self.intrinsic[:2, 2]
        return uv, z

    def to_json(self) -> dict:
        """JSON-ready description (intrinsics and extrinsics included) stored with each manual."""
        return {
            "eye": self.eye.tolist(),
            "target": self.target.tolist(),
            "up": self.up.tolist(),
            "fov_y_deg": self.fov_y_deg,
            "width": self.width,
            "height": self.height,
            "intrinsic": self.intrinsic.tolist(),
            "extrinsic": self.extrinsic.tolist(),
        }


def view_direction(view: int) -> np.ndarray:
    """Unit vector from the target towards the eye for view index ``view`` (0..8)."""
    if not 0 <= view < N_VIEWS:
        raise ValueError(f"view index {view} out of range 0..{N_VIEWS - 1}")
    if view == 0:
        d = VIEW0_DIRECTION
    else:
        bits = view - 1
        d = np.array([1.0 if bits & 4 else -1.0, 1.0 if bits & 2 else -1.0, 1.0 if bits & 1 else -1.0])
    return d / np.linalg.norm(d)


def view_camera(
    view: int,
    bounds_min: np.ndarray,
    bounds_max: np.ndarray,
    width: int = 224,
    height: int = 224,
    fov_y_deg: float = FOV_Y_DEG,
    margin: float = 1.05,
) -> Camera:
    """The camera of view ``view`` framing the axis-aligned box ``[bounds_min, bounds_max]``."""
    if width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    lo, hi = np.asarray(bounds_min, dtype=np.float64), np.asarray(bounds_max, dtype=np.float64)
    target = 0.5 * (lo + hi)
    radius = 0.5 * np.linalg.norm(hi - lo) * margin
    fov = np.deg2rad(min(fov_y_deg, fov_y_deg * width / height))
    distance = radius / np.sin(fov / 2)
    d = view_direction(view)
    # Looking straight down Z would make the up vector degenerate; cube views never do.
    up = np.array([0.0, 0.0, 1.0])
    return Camera(target + distance * d, target, up, fov_y_deg, width, height)
