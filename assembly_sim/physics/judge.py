"""One call that judges an assembly physically: the physics record P of DESIGN.md.

:func:`judge_assembly` lowers the posed assembly as a whole onto the ground, checks every part
pair for interpenetration, builds the contact graph, and settles the parts twice (welded, free),
returning plain JSON types. One proximity query serves both the interpenetration check and the
contact graph; one PyBullet client serves both settling runs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from assembly_sim import pose as P
from assembly_sim.physics.collision import HullCache
from assembly_sim.physics.contact import graph_from_proximity
from assembly_sim.physics.interpenetration import penetration_from_proximity
from assembly_sim.physics.proximity import DEFAULT_MARGIN, proximity
from assembly_sim.physics.scene import PhysicsScene
from assembly_sim.physics.shape import Hull, part_shapes
from assembly_sim.physics.stability import lower_to_ground, settle

if TYPE_CHECKING:
    from assembly_sim.assembly import Assembly


def judge_poses(
    hulls_per_part: list[list[Hull]],
    poses: np.ndarray,
    settle_seconds: float = 2.0,
    scene: PhysicsScene | None = None,
    obj_dir: str | None = None,
    fast: bool = False,
) -> dict[str, Any]:
    """The physics record of parts given by their hulls, posed by ``poses`` ``(N, 7)`` (wxyz, world).

    See :func:`judge_assembly` for the record's keys and ``fast``.
    """
    poses = np.asarray(poses, dtype=np.float64)
    problem = P.validate_poses(poses, len(hulls_per_part), unit_tol=1e-2)
    if problem:
        raise ValueError(problem)
    poses = np.concatenate([poses[:, :3], P.normalize_quat(poses[:, 3:])], axis=1)
    shapes = part_shapes(hulls_per_part)
    lowered = lower_to_ground(shapes, poses)
    prox = proximity(shapes, lowered, margin=DEFAULT_MARGIN)
    pen = penetration_from_proximity(shapes, prox)
    graph = graph_from_proximity(prox)
    own = scene is None
    scene = PhysicsScene(obj_dir) if own else scene
    try:
        welded = settle(
            hulls_per_part, lowered, "welded", settle_seconds, weld_pairs=graph.edges, scene=scene,
            stop_when_displaced=fast,
        )
        free = settle(hulls_per_part, lowered, "free", settle_seconds, scene=scene, stop_when_displaced=fast)
    finally:
        if own:
            scene.close()
    return {
        "max_penetration_depth": float(pen.max_depth),
        "max_overlap_fraction": float(pen.max_overlap_fraction),
        "interpenetrating_pairs": [[int(i), int(j)] for i, j in pen.pairs],
        "connected": bool(graph.connected),
        "rooted": bool(graph.rooted),
        "welded_stable": bool(welded.stable),
        "free_stable": bool(free.stable),
        "max_displacement": float(free.displacement.max()),
        "mean_displacement": float(free.displacement.mean()),
        "max_rotation_deg": float(free.rotation_deg.max()),
        "displaced_parts": free.displaced_parts,
        # Extra keys: what the report and the env use beyond the record P.
        "exploded": bool(welded.exploded or free.exploded),
        "free_exploded": bool(free.exploded),
        "welded_exploded": bool(welded.exploded),
        "welded_max_displacement": float(welded.displacement.max()),
        "welded_max_rotation_deg": float(welded.rotation_deg.max()),
        "welded_displaced_parts": welded.displaced_parts,
        "welded_components": welded.groups,
        "contact_edges": [[int(i), int(j)] for i, j in graph.edges],
        "ground_parts": [int(i) for i in graph.ground],
        "unrooted_parts": graph.unrooted,
        "lowered_by": float(poses[0, 2] - lowered[0, 2]),
        "start_poses": lowered.tolist(),
        "final_poses_free": free.final_poses.tolist(),
        "final_poses_welded": welded.final_poses.tolist(),
        "settle_steps_free": int(free.steps),
        "settle_steps_welded": int(welded.steps),
        "free_truncated": bool(fast and not free.stable),
        "welded_truncated": bool(fast and not welded.stable),
    }


def judge_assembly(
    assembly: Assembly,
    poses: np.ndarray | None = None,
    cache: HullCache | None = None,
    settle_seconds: float = 2.0,
    scene: PhysicsScene | None = None,
    fast: bool = False,
) -> dict[str, Any]:
    """The physics record P of ``assembly`` posed by ``poses`` ``(N, 7)`` (default: ground truth).

    Returns a dict of plain JSON types with the DESIGN.md keys
    (:data:`~assembly_sim.physics.record.RECORD_KEYS`): ``max_penetration_depth``,
    ``max_overlap_fraction``, ``interpenetrating_pairs`` ([[i, j], ...]),
    ``connected``, ``rooted``, ``welded_stable``, ``free_stable``, and from free settling
    ``max_displacement``, ``mean_displacement``, ``max_rotation_deg``, ``displaced_parts``; plus
    extra keys: ``exploded`` (either run blew up), ``welded_*`` figures, ``contact_edges``,
    ``ground_parts``, ``unrooted_parts``, ``lowered_by`` (how far the assembly was moved down),
    ``start_poses``, ``final_poses_free``, ``final_poses_welded`` (``(N, 7)`` lists, world frame
    after lowering) and the steps each run took.

    Args:
        cache: hull cache (default :class:`HullCache` at its default root).
        settle_seconds: longest settling time of each run.
        scene: a :class:`PhysicsScene` to reuse across calls (default: a temporary one).
        fast: each settling run stops at its first displaced part (``stop_when_displaced``):
            the flags are the same, but for an unstable run ``max_displacement``,
            ``mean_displacement``, ``max_rotation_deg``, ``displaced_parts`` (and the welded
            figures) are lower bounds, marked by ``"free_truncated"`` / ``"welded_truncated"``.
    """
    cache = cache if cache is not None else HullCache()
    hulls = cache.assembly_hulls(assembly)
    poses = assembly.poses if poses is None else poses
    return judge_poses(hulls, poses, settle_seconds, scene, str(cache.obj_dir), fast=fast)
