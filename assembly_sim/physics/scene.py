"""A PyBullet world of rigid parts, rebuilt from cached hull OBJs.

:class:`PhysicsScene` owns one PyBullet DIRECT client (connected lazily, per process, so a scene
can be pickled into a worker process) and builds a world: the ground plane z = 0 and one rigid
body per group of parts. A group of several parts (a welded component) is one compound body whose
children are the parts' hull OBJs at their relative poses: exact, unlike fixed constraints, which
drift. PyBullet keeps only the first 16 entries of a collision shape array, so a body of more
than 16 parts carries them 16 at a time on its base and on links on fixed joints (no degree of
freedom), each piece with the exact mass and inertia of its parts. Rebuilding
(``resetSimulation`` + bodies from files PyBullet has cached) is deterministic
and costs about a millisecond per body, where ``restoreState`` mid-contact is not deterministic.

Body set-up (DESIGN "Physics validation"):

- gravity 9.81, time step 1/240 s;
- bodies are PyBullet multibodies with a floating base, not maximal-coordinate rigid bodies:
  for those ``changeDynamics(collisionMargin=...)`` reaches only the top-level shape, so the
  hulls of a multi-hull part (or of a posed child) keep Bullet's 1 mm margin (measured: a
  two-hull box then rests 1 mm too high), and setting their inertia zeroes their mass;
- mass and inertia from the hull volumes at 600 kg/m^3 (not PyBullet's bounding-box guess):
  each body's frame is placed at its centre of mass with its axes along the principal axes of
  inertia, so the inertial frame is the body frame and ``localInertiaDiagonal`` is exact;
- friction 0.6: Bullet multiplies the two bodies' coefficients, so every body and the ground get
  sqrt(0.6) and every contact, part-part or part-ground, has 0.6; PyBullet's pyramid
  approximation of the friction cone (``PhysicsConfig.cone_friction`` off): 13-23% less time
  per judge, the same stability rates, 2 of 96 free verdicts flipped, no more than a 1e-7
  shift of the poses flips under the exact cone (``scripts/bench_physics.py --solver``);
- collision margin 1e-4 per hull (Bullet's default of about 1 mm inflates convex hulls, so stacks
  stand visibly too tall; measured: a 0.2 m cube rests 0.09 mm high instead of 0.99 mm);
- friction anchors on: without them resting parts creep under solver jitter (measured: a leg of a
  ground-truth procedural chair turned 4.2 degrees in 2 s without, 0.15 with; a cylinder-legged
  table's leg 1.9 without, 0.03 with), at no measurable cost;
- 50 solver iterations (PyBullet's default, set so results do not change with it: at 20, legs of
  ground-truth chairs start to walk), restitution 0, sleeping disabled (so results do not
  depend on Bullet's deactivation timer).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as pb

from assembly_sim import pose as P
from assembly_sim.physics.config import GRAVITY, PhysicsConfig
from assembly_sim.physics.shape import PartShape, principal_frame

COLLISION_MARGIN = 1e-4
# PyBullet's createCollisionShapeArray keeps only its first 16 entries (MAX_COMPOUND_COLLISION_SHAPES).
MAX_SHAPES_PER_LINK = 16


def default_obj_dir() -> Path:
    """Where OBJs for hulls not coming from a :class:`~assembly_sim.physics.collision.HullCache` go."""
    from assembly_sim.physics.collision import default_cache_root

    return default_cache_root() / "obj"


@dataclass
class Body:
    """One rigid body of a built world.

    Attributes:
        uid: PyBullet body id.
        parts: the part indices it carries.
        rel: ``(len(parts), 7)`` pose of each part in the body frame.
        mass: kg.
    """

    uid: int
    parts: list[int]
    rel: np.ndarray
    mass: float


def group_inertia(
    shapes: list[PartShape], poses: np.ndarray, parts: list[int]
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Mass, world centre of mass ``(3,)``, principal axes ``(3, 3)`` (columns, det +1) and principal
    moments ``(3,)`` of the parts ``parts`` posed by ``poses`` ``(N, 7)`` as one rigid body."""
    masses = np.array([shapes[k].mass for k in parts])
    rots = P.quat_to_matrix(poses[parts, 3:])
    coms = np.einsum("kij,kj->ki", rots, np.array([shapes[k].com for k in parts])) + poses[parts, :3]
    mass = float(masses.sum())
    com = (masses[:, None] * coms).sum(axis=0) / mass
    inertia = np.zeros((3, 3))
    for m, r, c, k in zip(masses, rots, coms, parts, strict=True):
        d = c - com
        inertia += r @ shapes[k].inertia @ r.T + m * (d @ d * np.eye(3) - np.outer(d, d))
    moments, axes = principal_frame(inertia)
    return mass, com, axes, moments


def body_frames(
    shapes: list[PartShape], poses: np.ndarray, groups: list[list[int]]
) -> list[tuple[np.ndarray, np.ndarray, float, np.ndarray]]:
    """Per group: body frame pose ``(7,)`` (centre of mass, principal axes), each part's pose in it
    ``(n, 7)``, mass and principal moments ``(3,)``. A single part's frame comes precomputed."""
    out: list = [None] * len(groups)
    singles = [g for g, parts in enumerate(groups) if len(parts) == 1]
    if singles:
        idx = [groups[g][0] for g in singles]
        local = np.stack([shapes[k].principal_pose for k in idx])
        frames = P.compose(poses[idx], local)
        rel = P.inverse(local)
        for n, g in enumerate(singles):
            k = idx[n]
            out[g] = (frames[n], rel[n : n + 1], shapes[k].mass, shapes[k].principal_moments)
    for g, parts in enumerate(groups):
        if len(parts) > 1:
            mass, com, axes, moments = group_inertia(shapes, poses, parts)
            frame = np.concatenate([com, P.matrix_to_quat(axes)])
            out[g] = (frame, P.compose(P.inverse(frame)[None], poses[parts]), mass, moments)
    return out


class PhysicsScene:
    """Owns a PyBullet DIRECT client and builds worlds of parts in it.

    Args:
        obj_dir: folder holding the hulls' OBJ files (written there on demand).
        client: an existing PyBullet client id to reuse (not disconnected by :meth:`close`);
            default: connect a DIRECT client of its own on first use in each process.
        config: time step, friction and solver settings (default :class:`PhysicsConfig`).
    """

    def __init__(
        self,
        obj_dir: str | Path | None = None,
        client: int | None = None,
        config: PhysicsConfig | None = None,
    ) -> None:
        self.obj_dir = Path(obj_dir) if obj_dir is not None else default_obj_dir()
        self.config = config or PhysicsConfig()
        self._client = client
        self._owned = client is None
        self._pid = os.getpid() if client is not None else None
        self.bodies: list[Body] = []
        self.n_parts = 0

    def __getstate__(self) -> dict[str, Any]:
        return {"obj_dir": self.obj_dir, "config": self.config}

    def __setstate__(self, state: dict[str, Any]) -> None:
        # A client id means nothing in another process: connect anew there.
        self.__init__(state["obj_dir"], config=state["config"])

    @property
    def client(self) -> int:
        """The PyBullet client id, connecting on first use in this process."""
        if self._client is None or self._pid != os.getpid():
            self._client = pb.connect(pb.DIRECT)
            self._owned = True
            self._pid = os.getpid()
            self.bodies = []
        return self._client

    def close(self) -> None:
        """Disconnect the client if this scene created it."""
        if self._client is not None and self._owned and self._pid == os.getpid():
            try:
                pb.disconnect(physicsClientId=self._client)
            except pb.error:
                pass
        self._client = None
        self.bodies = []

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass

    def reset(self) -> None:
        """Empty the world and add the ground plane."""
        c = self.client
        pb.resetSimulation(physicsClientId=c)
        pb.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=c)
        pb.setTimeStep(self.config.time_step, physicsClientId=c)
        pb.setPhysicsEngineParameter(
            deterministicOverlappingPairs=1,
            numSolverIterations=self.config.solver_iterations,
            enableConeFriction=int(self.config.cone_friction),
            physicsClientId=c,
        )
        plane = pb.createCollisionShape(pb.GEOM_PLANE, planeNormal=[0, 0, 1], physicsClientId=c)
        ground = pb.createMultiBody(0.0, plane, physicsClientId=c)
        pb.changeDynamics(ground, -1, lateralFriction=math.sqrt(self.config.friction), restitution=0.0,
                          physicsClientId=c)
        self.bodies = []

    def build(self, shapes: list[PartShape], poses: np.ndarray, groups: list[list[int]]) -> list[Body]:
        """Rebuild the world: the ground plus one rigid body per group of parts.

        Args:
            shapes: per part collision shape (every part, even those left out).
            poses: ``(N, 7)`` world poses of the parts.
            groups: disjoint lists of part indices; each becomes one body. Parts in no group
                are left out of the world.
        """
        poses = np.asarray(poses, dtype=np.float64)
        self.reset()
        self.n_parts = len(shapes)
        frames = body_frames(shapes, poses, groups)
        for parts, (frame, rel, mass, moments) in zip(groups, frames, strict=True):
            if len(parts) <= MAX_SHAPES_PER_LINK:
                uid = self._create_body(shapes, parts, frame, rel, mass, moments)
            else:
                uid, frame = self._create_chunked_body(shapes, poses, parts)
                rel = P.compose(P.inverse(frame)[None], poses[parts])
            self.bodies.append(Body(uid, list(parts), rel, mass))
        return self.bodies

    def _collision_shape(self, shapes: list[PartShape], parts: list[int], rel: np.ndarray) -> int:
        """One collision shape of at most 16 parts, posed by ``rel`` ``(n, 7)`` in its frame."""
        c = self.client
        files = [str(shapes[k].obj_path(self.obj_dir)) for k in parts]
        positions = rel[:, :3].tolist()
        orientations = P.wxyz_to_xyzw(rel[:, 3:]).tolist()
        if len(parts) == 1:
            shape = pb.createCollisionShape(
                pb.GEOM_MESH, fileName=files[0], collisionFramePosition=positions[0],
                collisionFrameOrientation=orientations[0], physicsClientId=c,
            )
        else:
            shape = pb.createCollisionShapeArray(
                [pb.GEOM_MESH] * len(parts), fileNames=files, collisionFramePositions=positions,
                collisionFrameOrientations=orientations, physicsClientId=c,
            )
        if shape < 0:
            raise RuntimeError(f"PyBullet could not load the collision shape of parts {parts}")
        return shape

    def _set_dynamics(self, uid: int, link: int, mass: float, moments: np.ndarray) -> None:
        pb.changeDynamics(
            uid, link, mass=mass, localInertiaDiagonal=moments.tolist(),
            lateralFriction=math.sqrt(self.config.friction), restitution=0.0,
            collisionMargin=COLLISION_MARGIN,
            frictionAnchor=1, activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING,
            physicsClientId=self.client,
        )

    def _create_body(
        self, shapes: list[PartShape], parts: list[int], frame: np.ndarray, rel: np.ndarray, mass: float,
        moments: np.ndarray,
    ) -> int:
        """A floating-base multibody carrying ``parts`` (at most 16), its frame the inertial frame."""
        shape = self._collision_shape(shapes, parts, rel)
        uid = pb.createMultiBody(
            mass, shape, basePosition=frame[:3].tolist(), baseOrientation=P.wxyz_to_xyzw(frame[3:]).tolist(),
            useMaximalCoordinates=False, physicsClientId=self.client,
        )
        self._set_dynamics(uid, -1, mass, moments)
        return uid

    def _create_chunked_body(
        self, shapes: list[PartShape], poses: np.ndarray, parts: list[int]
    ) -> tuple[int, np.ndarray]:
        """A rigid body of more than 16 parts: PyBullet keeps only the first 16 entries of a
        collision shape array, so the parts go 16 at a time onto the base and onto links on fixed
        joints (no degree of freedom: the whole stays exactly rigid). Each piece carries the exact
        mass and inertia of its own parts, so the whole has those of all of them. Returns the body
        id and the base frame ``(7,)`` (the first piece's inertial frame)."""
        chunks = [parts[i : i + MAX_SHAPES_PER_LINK] for i in range(0, len(parts), MAX_SHAPES_PER_LINK)]
        pieces = []
        for chunk in chunks:
            mass, com, axes, moments = group_inertia(shapes, poses, chunk)
            frame = np.concatenate([com, P.matrix_to_quat(axes)])
            shape = self._collision_shape(shapes, chunk, P.compose(P.inverse(frame)[None], poses[chunk]))
            pieces.append((frame, shape, mass, moments))
        base, links = pieces[0], pieces[1:]
        in_base = P.compose(P.inverse(base[0])[None], np.stack([f for f, _, _, _ in links]))
        n = len(links)
        uid = pb.createMultiBody(
            base[2], base[1], basePosition=base[0][:3].tolist(),
            baseOrientation=P.wxyz_to_xyzw(base[0][3:]).tolist(),
            linkMasses=[m for _, _, m, _ in links], linkCollisionShapeIndices=[sh for _, sh, _, _ in links],
            linkVisualShapeIndices=[-1] * n, linkPositions=in_base[:, :3].tolist(),
            linkOrientations=P.wxyz_to_xyzw(in_base[:, 3:]).tolist(),
            linkInertialFramePositions=[[0.0, 0.0, 0.0]] * n,
            linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
            linkParentIndices=[0] * n, linkJointTypes=[pb.JOINT_FIXED] * n,
            linkJointAxis=[[0.0, 0.0, 1.0]] * n, useMaximalCoordinates=False, physicsClientId=self.client,
        )
        # The base last: setting a link's mass and inertia in one call also overwrites the base's
        # mass (PyBullet 3.2.7, measured).
        for link, (_, _, mass, moments) in reversed(list(enumerate(pieces))):
            self._set_dynamics(uid, link - 1, mass, moments)
        return uid, base[0]

    def step(self, count: int = 1) -> None:
        """Advance the simulation by ``count`` time steps."""
        c = self.client
        for _ in range(count):
            pb.stepSimulation(physicsClientId=c)

    def body_poses(self) -> np.ndarray:
        """``(B, 7)`` world pose of each body frame (wxyz)."""
        c = self.client
        out = np.empty((len(self.bodies), 7))
        for k, body in enumerate(self.bodies):
            pos, orn = pb.getBasePositionAndOrientation(body.uid, physicsClientId=c)
            out[k, :3] = pos
            out[k, 3:] = P.xyzw_to_wxyz(np.asarray(orn))
        return out

    def body_speeds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(B,)`` linear speed (m/s) and ``(B,)`` angular speed (rad/s) of each body."""
        c = self.client
        lin = np.empty(len(self.bodies))
        ang = np.empty(len(self.bodies))
        for k, body in enumerate(self.bodies):
            v, w = pb.getBaseVelocity(body.uid, physicsClientId=c)
            lin[k] = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
            ang[k] = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
        return lin, ang

    def part_poses(self, body_poses: np.ndarray | None = None, base: np.ndarray | None = None) -> np.ndarray:
        """``(N, 7)`` world pose of every part from the body poses ``(B, 7)`` (default: current).

        Parts not in the world keep their pose from ``base`` ``(N, 7)`` (NaN when not given).
        """
        body_poses = self.body_poses() if body_poses is None else body_poses
        out = np.full((self.n_parts, 7), np.nan) if base is None else np.array(base, dtype=np.float64)
        for body, bp in zip(self.bodies, body_poses, strict=True):
            out[body.parts] = P.compose(bp[None], body.rel)
        return out
