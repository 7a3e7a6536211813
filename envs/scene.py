"""What an assembly env knows about one furniture, built once and reused by its episodes.

Built in the ManiSkill style: the expensive per-furniture work (manual diagrams, padded point
clouds, k-d trees; part surfaces, and collision hulls for free settling, on the first physics
step) happens once per furniture and is cached by the env across episodes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from assembly_sim import pose as P
from assembly_sim.assembly import Assembly
from assembly_sim.geometry import sampling
from envs.matching import PartClouds


@dataclass
class Scene:
    """Everything about one furniture that episodes reuse (built once, cached by source index)."""

    index: int
    assembly: Assembly
    images: np.ndarray  # (S, H, W) uint8 step diagrams
    diffs: np.ndarray  # (S, H, W) uint8 difference images
    obs_points: np.ndarray  # (M, K, 3) float32 canonical points, zero-padded
    mask: np.ndarray  # (M,) float32, 1 for real parts
    clouds: PartClouds  # canonical clouds with k-d trees and bound subsets
    gt_matrices: np.ndarray  # (N, 4, 4) ground-truth transforms
    group_of: np.ndarray  # (N,) group index per part
    physics: Any = None  # envs.placement_physics.ScenePhysics, built on the first physics step
    extra: dict = field(default_factory=dict)


def build_scene(
    index: int, asm: Assembly, images: np.ndarray, diffs: np.ndarray, max_parts: int, n_points: int
) -> Scene:
    """The scene of source entry ``index`` (its manual already drawn: ``images``, ``diffs``)."""
    n = asm.n_parts
    obs_points = np.zeros((max_parts, n_points, 3), np.float32)
    subsets: dict[int, np.ndarray] = {}
    for i, part in enumerate(asm.parts):
        pts = np.asarray(part.points, dtype=np.float64)
        # Equivalent parts share one points array: one subset serves the group.
        key = id(part.points)
        if key not in subsets:
            subsets[key] = sampling.farthest_point_sampling(pts, n_points)
        chosen = pts[subsets[key]]
        if len(chosen) < n_points:  # fewer points than asked: repeat them cyclically
            chosen = chosen[np.arange(n_points) % len(chosen)]
        obs_points[i] = np.clip(chosen, -1.0, 1.0)
    mask = np.zeros(max_parts, np.float32)
    mask[:n] = 1.0
    return Scene(
        index=index,
        assembly=asm,
        images=images,
        diffs=diffs,
        obs_points=obs_points,
        mask=mask,
        clouds=PartClouds([p.points for p in asm.parts]),
        gt_matrices=P.pose_to_matrix(asm.poses),
        group_of=asm.group_ids,
    )
