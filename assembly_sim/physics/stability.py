"""Gravity settling: do the posed parts stay where they are?

:func:`settle` builds a :class:`~assembly_sim.physics.scene.PhysicsScene` world and steps it for
up to ``seconds`` (2.0 by default, 240 Hz). Two modes (DESIGN "Physics validation"):

- ``"welded"``: parts in contact (the contact graph, or ``weld_pairs``) are joined rigidly, each
  connected component becoming one compound body;
- ``"free"``: every part is its own body.

A part is displaced when its frame moves more than 0.02 or turns more than 5 degrees; the world
is stable when no part is displaced and nothing blew up.

Early stop: the run ends once every body has been at rest for ``rest_seconds`` (0.25 s, i.e. 60
consecutive steps) with linear speed < 1e-3 m/s and angular speed < 1e-2 rad/s, and not before
``min_seconds`` (0.5 s). A body that is truly balanced stays below these; one that tips keeps
accelerating (a 0.02 x 0.2 x 1.0 plank standing on end tilted by 2 degrees passes 1e-2 rad/s after
about 5 steps, tilted by 0.1 degree after about 0.35 s, hence the minimum time). Only a body
balanced within a few hundredths of a degree of its tipping point can end a run "at rest" while
it is still picking up speed.

``stop_when_displaced`` ends the run at the first check (every 8 steps) that finds a displaced
part: the verdict (unstable) is then known, and the displacement figures are lower bounds. It
buys speed where only the verdict matters (free settling of real furniture seldom comes to rest:
its loose parts fall and roll for the whole run).

A blow-up is a result, not an exception: non-finite state, a body more than 2.0 from where it
started (the shape's diagonal is 1) or a body's centre below z = -0.05 (fell through the floor)
ends the run with ``exploded=True``; the poses reported are the last finite ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from assembly_sim import pose as P
from assembly_sim.physics.contact import components, contact_graph
from assembly_sim.physics.scene import PhysicsScene
from assembly_sim.physics.shape import Hull, PartShape, part_shapes

DISPLACEMENT_THRESHOLD = 0.02
ROTATION_THRESHOLD_DEG = 5.0
REST_LINEAR = 1e-3
REST_ANGULAR = 1e-2
REST_SECONDS = 0.25
MIN_SECONDS = 0.5
EJECT_DISTANCE = 2.0
FLOOR_LIMIT = -0.05
_POSE_CHECK_EVERY = 8


@dataclass
class SettleResult:
    """Outcome of :func:`settle`.

    Attributes:
        final_poses: ``(N, 7)`` part poses at the end (parts not simulated keep their start pose).
        start_poses: ``(N, 7)`` poses the run started from (after lowering, when asked).
        displacement: ``(N,)`` distance each part's frame moved (0 for parts not simulated).
        rotation_deg: ``(N,)`` angle each part turned, degrees.
        exploded: the simulation blew up (NaN, a part ejected or through the floor).
        steps: time steps simulated.
        groups: the part groups that were simulated as one body each.
        time_step: the simulation's time step (s).
        displacement_threshold: a part moved farther than this is displaced.
        rotation_threshold_deg: ... or turned by more than this.
    """

    final_poses: np.ndarray
    start_poses: np.ndarray
    displacement: np.ndarray
    rotation_deg: np.ndarray
    exploded: bool
    steps: int
    groups: list[list[int]]
    time_step: float = 1.0 / 240.0
    displacement_threshold: float = DISPLACEMENT_THRESHOLD
    rotation_threshold_deg: float = ROTATION_THRESHOLD_DEG

    @property
    def displaced(self) -> np.ndarray:
        """``(N,)`` bool: moved or turned more than the thresholds."""
        moved = self.displacement > self.displacement_threshold
        return moved | (self.rotation_deg > self.rotation_threshold_deg)

    @property
    def displaced_parts(self) -> list[int]:
        """Indices of the displaced parts."""
        return [int(k) for k in np.flatnonzero(self.displaced)]

    @property
    def stable(self) -> bool:
        """No part displaced and no blow-up."""
        return not self.exploded and not bool(self.displaced.any())

    @property
    def seconds(self) -> float:
        """Simulated time."""
        return self.steps * self.time_step


def lower_to_ground(
    shapes: list[PartShape], poses: np.ndarray, indices: list[int] | None = None
) -> np.ndarray:
    """``poses`` ``(N, 7)`` translated as a whole along z so the lowest hull point of the parts
    ``indices`` (default all) is at z = 0."""
    poses = np.array(poses, dtype=np.float64)
    idx = range(len(shapes)) if indices is None else indices
    rots = P.quat_to_matrix(poses[:, 3:])
    lowest = min(float((shapes[i].stacked @ rots[i, 2]).min() + poses[i, 2]) for i in idx)
    poses[:, 2] -= lowest
    return poses


def settle(
    hulls_per_part: list[list[Hull]],
    poses: np.ndarray,
    mode: str = "welded",
    seconds: float = 2.0,
    weld_pairs: list[tuple[int, int]] | None = None,
    indices: list[int] | np.ndarray | None = None,
    scene: PhysicsScene | None = None,
    lower: bool = False,
    early_stop: bool = True,
    rest_seconds: float = REST_SECONDS,
    min_seconds: float = MIN_SECONDS,
    stop_when_displaced: bool = False,
    displacement_threshold: float = DISPLACEMENT_THRESHOLD,
    rotation_threshold_deg: float = ROTATION_THRESHOLD_DEG,
) -> SettleResult:
    """Let the posed parts settle under gravity and measure how far each one moves.

    Args:
        hulls_per_part: per part its convex hulls in the canonical frame.
        poses: ``(N, 7)`` world poses (wxyz); parts should not be below z = 0.
        mode: ``"welded"`` (contacting parts joined into one body) or ``"free"``.
        seconds: longest simulated time.
        weld_pairs: welded mode: the part pairs to join (default: the contact graph's edges).
        indices: parts to simulate (default all); the others are left out of the world.
        scene: a scene (PyBullet client) to reuse; default a temporary one of its own.
        lower: first translate the assembly as a whole so its lowest point is at z = 0.
        early_stop: stop once every body has been at rest for ``rest_seconds`` (and at least
            ``min_seconds`` have passed).
        stop_when_displaced: stop as soon as a part is displaced (figures become lower bounds).
        displacement_threshold, rotation_threshold_deg: what counts as displaced.
    """
    if mode not in ("welded", "free"):
        raise ValueError(f"mode must be 'welded' or 'free', got {mode!r}")
    shapes = part_shapes(hulls_per_part)
    poses = np.asarray(poses, dtype=np.float64)
    idx = sorted(int(i) for i in (range(len(shapes)) if indices is None else indices))
    if lower and idx:
        poses = lower_to_ground(shapes, poses, idx)
    if mode == "free":
        groups = [[i] for i in idx]
    else:
        if weld_pairs is None:
            weld_pairs = contact_graph(hulls_per_part, poses, idx).edges
        chosen = set(idx)
        groups = components(idx, [(i, j) for i, j in weld_pairs if i in chosen and j in chosen])
    own = scene is None
    scene = PhysicsScene() if own else scene
    try:
        result = _run(scene, shapes, poses, groups, seconds, early_stop, rest_seconds, min_seconds,
                      stop_when_displaced, (displacement_threshold, rotation_threshold_deg))
    finally:
        if own:
            scene.close()
    result.displacement_threshold = displacement_threshold
    result.rotation_threshold_deg = rotation_threshold_deg
    return result


def _run(
    scene: PhysicsScene,
    shapes: list,
    poses: np.ndarray,
    groups: list[list[int]],
    seconds: float,
    early_stop: bool,
    rest_seconds: float,
    min_seconds: float,
    stop_when_displaced: bool,
    thresholds: tuple[float, float],
) -> SettleResult:
    n = len(shapes)
    dt = scene.config.time_step
    if not groups:
        zeros = np.zeros(n)
        return SettleResult(poses.copy(), poses.copy(), zeros, zeros.copy(), False, 0, [], dt)
    scene.build(shapes, poses, groups)
    start = scene.body_poses()
    last_good = start
    max_steps = max(0, int(round(seconds / dt)))
    rest_needed = max(1, int(round(rest_seconds / dt)))
    min_steps = int(round(min_seconds / dt))
    rest, steps, exploded = 0, 0, False
    while steps < max_steps:
        scene.step()
        steps += 1
        lin, ang = scene.body_speeds()
        if not (np.all(np.isfinite(lin)) and np.all(np.isfinite(ang))):
            exploded = True
            break
        if steps % _POSE_CHECK_EVERY == 0 or steps == max_steps:
            now = scene.body_poses()
            if not _sane(now, start):
                exploded = True
                break
            last_good = now
            if stop_when_displaced and _any_displaced(scene, now, poses, thresholds):
                break
        rest = rest + 1 if (lin.max() < REST_LINEAR and ang.max() < REST_ANGULAR) else 0
        if early_stop and rest >= rest_needed and steps >= min_steps:
            break
    if not exploded:
        now = scene.body_poses()
        if _sane(now, start):
            last_good = now
        else:
            exploded = True
    final = scene.part_poses(last_good, base=poses)
    disp = np.linalg.norm(final[:, :3] - poses[:, :3], axis=1)
    rot = np.degrees(P.rotation_angle(poses[:, 3:], final[:, 3:]))
    return SettleResult(final, poses.copy(), disp, rot, exploded, steps, [list(g) for g in groups], dt)


def _any_displaced(
    scene: PhysicsScene, body_poses: np.ndarray, start_parts: np.ndarray, thresholds: tuple[float, float]
) -> bool:
    now = scene.part_poses(body_poses, base=start_parts)
    moved = np.linalg.norm(now[:, :3] - start_parts[:, :3], axis=1)
    turned = np.degrees(P.rotation_angle(start_parts[:, 3:], now[:, 3:]))
    return bool(np.any(moved > thresholds[0]) or np.any(turned > thresholds[1]))


def _sane(body_poses: np.ndarray, start: np.ndarray) -> bool:
    if not np.all(np.isfinite(body_poses)):
        return False
    moved = np.linalg.norm(body_poses[:, :3] - start[:, :3], axis=1)
    return bool(moved.max() <= EJECT_DISTANCE and body_poses[:, 2].min() >= FLOOR_LIMIT)
