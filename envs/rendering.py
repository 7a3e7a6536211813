"""Shaded pictures of an env's scene with PyBullet's TinyRenderer (CPU, no display needed).

The renderer owns its own PyBullet client (DIRECT mode), separate from the physics client, so
drawing never disturbs a simulation. It is created on first use and dropped when pickled: each
copy of an env (vector-env workers) draws with its own client.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from assembly_sim import pose as P
from assembly_sim.assembly import Assembly
from assembly_sim.camera import view_camera

# Hidden parts are parked far below the ground, outside every camera's frustum.
_PARKED = (0.0, 0.0, -1000.0)
GROUND_RGBA = (0.9, 0.9, 0.88, 1.0)


def _flat_mesh(vertices: np.ndarray, faces: np.ndarray) -> tuple[list, list, list]:
    """Unshared vertices with per-face normals, so TinyRenderer shades each face flat."""
    tri = vertices[faces]  # (F, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    verts = tri.reshape(-1, 3)
    normals = np.repeat(n, 3, axis=0)
    return verts.tolist(), list(range(len(verts))), normals.tolist()


class SceneRenderer:
    """Draws posed parts of one assembly at a time from the manual's view-0 camera."""

    def __init__(self) -> None:
        self._client: int | None = None
        self._bodies: list[int] = []
        self._assembly_key: object = None
        self._frame: tuple[np.ndarray, np.ndarray] | None = None

    def __getstate__(self) -> dict:
        return {"_client": None, "_bodies": [], "_assembly_key": None, "_frame": None}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)

    def _connect(self) -> int:
        if self._client is None:
            self._client = pb.connect(pb.DIRECT)
        return self._client

    def load(self, assembly: Assembly, key: object = None) -> None:
        """Create one visual body per part (skipped when ``key`` names the assembly already loaded)."""
        key = assembly.id if key is None else key
        if key == self._assembly_key:
            return
        cid = self._connect()
        pb.resetSimulation(physicsClientId=cid)
        self._bodies = []
        shapes: dict[int, int] = {}
        for part in assembly.parts:
            # Equivalent parts share their canonical mesh object: one visual shape serves them all.
            mesh_key = id(part.vertices)
            if mesh_key not in shapes:
                verts, idx, normals = _flat_mesh(part.vertices, part.faces)
                shapes[mesh_key] = pb.createVisualShape(
                    pb.GEOM_MESH, vertices=verts, indices=idx, normals=normals, physicsClientId=cid
                )
            self._bodies.append(
                pb.createMultiBody(
                    baseMass=0.0,
                    baseVisualShapeIndex=shapes[mesh_key],
                    basePosition=_PARKED,
                    physicsClientId=cid,
                )
            )
        # The floor tile is the action workspace's footprint: where an agent can put a part.
        ground = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=[0.5, 0.5, 0.002], rgbaColor=GROUND_RGBA, physicsClientId=cid
        )
        pb.createMultiBody(
            baseMass=0.0, baseVisualShapeIndex=ground, basePosition=[0, 0, -0.002], physicsClientId=cid
        )
        lo, hi = _bounds(assembly)
        # Frame the shape with room around it, so misplaced parts near it stay in the picture.
        centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        self._frame = (centre - 1.3 * half, centre + 1.3 * half)
        self._assembly_key = key

    def render(
        self,
        poses: np.ndarray,
        visible: np.ndarray,
        colors: np.ndarray,
        width: int = 256,
        height: int = 256,
    ) -> np.ndarray:
        """Picture of the loaded assembly's parts at ``poses``.

        Args:
            poses: ``(N, 7)`` world poses (rows of invisible parts are ignored).
            visible: ``(N,)`` bool, which parts to draw.
            colors: ``(N, 3)`` or ``(N, 4)`` RGB(A) in [0, 1] per part.
        Returns:
            ``(height, width, 3)`` uint8 RGB image.
        """
        if self._frame is None:
            raise RuntimeError("SceneRenderer.render called before load()")
        cid = self._connect()
        for i, body in enumerate(self._bodies):
            if visible[i]:
                q = P.wxyz_to_xyzw(P.normalize_quat(poses[i, 3:]))
                pb.resetBasePositionAndOrientation(
                    body, poses[i, :3].tolist(), q.tolist(), physicsClientId=cid
                )
                rgba = list(colors[i][:3]) + [float(colors[i][3]) if len(colors[i]) > 3 else 1.0]
                pb.changeVisualShape(body, -1, rgbaColor=rgba, physicsClientId=cid)
            else:
                pb.resetBasePositionAndOrientation(body, _PARKED, [0, 0, 0, 1], physicsClientId=cid)
        cam = view_camera(0, *self._frame, width=width, height=height)
        view = pb.computeViewMatrix(cam.eye.tolist(), cam.target.tolist(), cam.up.tolist())
        dist = float(np.linalg.norm(cam.eye - cam.target))
        proj = pb.computeProjectionMatrixFOV(cam.fov_y_deg, width / height, 0.05 * dist, 4.0 * dist)
        _, _, rgba, _, _ = pb.getCameraImage(
            width,
            height,
            view,
            proj,
            renderer=pb.ER_TINY_RENDERER,
            lightDirection=[0.4, -0.6, 1.0],
            shadow=0,
            physicsClientId=cid,
        )
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()

    def close(self) -> None:
        """Disconnect the client (safe to call twice)."""
        if self._client is not None:
            try:
                pb.disconnect(physicsClientId=self._client)
            except pb.error:
                pass
        self._client = None
        self._bodies = []
        self._assembly_key = None

    def __del__(self) -> None:
        self.close()


def _bounds(assembly: Assembly) -> tuple[np.ndarray, np.ndarray]:
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for i in range(assembly.n_parts):
        v = assembly.world_vertices(i)
        lo, hi = np.minimum(lo, v.min(axis=0)), np.maximum(hi, v.max(axis=0))
    return lo, hi
