"""The physics step of the assembly envs: interpenetration and brief welded settling after a placement.

After each placement one FCL proximity query over the placed parts' convex hulls gives both the
interpenetration of the new part with the others and the contact graph; the partial assembly is
then settled welded (parts in contact joined rigidly, the joints real furniture has) for the
env's ``settle_seconds`` in the env's own PyBullet world, rebuilt from the commanded poses.

Everything is judged against the ground truth's own behaviour (DESIGN "Physics validation":
each figure beside the ground truth's): a pair of placed parts interpenetrating is *new* only if
their matched ground-truth slots do not interpenetrate at the ground-truth poses, and a
displaced part is *new* only if its slot does not move when the same slots are settled at their
ground-truth poses (a manual's order can leave a part unsupported for a step). Reference
settles are cached per set of slots, across episodes.

The env hands :func:`check_placement` what it reads (a :class:`Placement`, the scene's
:class:`ScenePhysics` and the env's PyBullet world) and records what it returns; nothing here
writes the env's state.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

from assembly_sim.physics.collision import HullCache
from assembly_sim.physics.contact import graph_from_proximity
from assembly_sim.physics.interpenetration import interpenetration, penetration_from_proximity
from assembly_sim.physics.proximity import DEFAULT_MARGIN, proximity
from assembly_sim.physics.scene import PhysicsScene
from assembly_sim.physics.shape import Hull, part_shapes
from assembly_sim.physics.stability import settle

# Settling in the env is brief (0.25 s by default), so a run may stop once every body has been at
# rest for 0.05 s, after at least 0.1 s (the evaluation's 0.25 s / 0.5 s would never stop a 0.25 s
# run early). Brief settling catches parts that fall or topple within the step; a slow tip is left
# to the full evaluation (``assembly-sim evaluate``, 2 s).
REST_SECONDS = 0.05
MIN_SECONDS = 0.1
_REFERENCE_CACHE = 512


class ScenePhysics:
    """Per-furniture physics state: hulls and the ground truth's reference figures (picklable)."""

    def __init__(self, hulls: list[list[Hull]], gt_poses: np.ndarray) -> None:
        self.hulls = hulls
        self.gt_poses = np.asarray(gt_poses, dtype=np.float64)
        gt = interpenetration(hulls, self.gt_poses)
        self.gt_pairs = {tuple(p) for p in gt.pairs}
        self._gt_displaced: OrderedDict[tuple[frozenset, float], frozenset] = OrderedDict()

    @classmethod
    def for_assembly(cls, assembly: Any, cache: HullCache | None = None) -> ScenePhysics:
        """Hulls from the (disk-cached) CoACD decomposition of each part."""
        cache = cache or HullCache()
        return cls(cache.assembly_hulls(assembly), assembly.poses)

    def gt_displaced(self, slots: frozenset, settle_seconds: float, world: PhysicsScene) -> frozenset:
        """Slots that move when only ``slots`` stand at their ground-truth poses and settle welded."""
        key = (frozenset(slots), float(settle_seconds))
        if key in self._gt_displaced:
            self._gt_displaced.move_to_end(key)
            return self._gt_displaced[key]
        res = settle(
            self.hulls,
            self.gt_poses,
            mode="welded",
            seconds=settle_seconds,
            indices=sorted(slots),
            scene=world,
            rest_seconds=REST_SECONDS,
            min_seconds=MIN_SECONDS,
        )
        out = frozenset(res.displaced_parts) | (frozenset(slots) if res.exploded else frozenset())
        self._gt_displaced[key] = out
        if len(self._gt_displaced) > _REFERENCE_CACHE:
            self._gt_displaced.popitem(last=False)
        return out


@dataclass(frozen=True)
class Placement:
    """The partial assembly just after a placement, as the env hands it to :func:`check_placement`.

    Attributes:
        part: the part just placed.
        placed: every placed part (``part`` included), in index order.
        poses: ``(N, 7)`` commanded poses (those of unplaced parts are ignored).
        slot_of: ``(N,)`` ground-truth slot each placed part claimed.
        settle_seconds: settling time of the step.
    """

    part: int
    placed: list[int]
    poses: np.ndarray
    slot_of: np.ndarray
    settle_seconds: float


def check_placement(
    phys: ScenePhysics, world: PhysicsScene, placement: Placement
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Figures of one placement: ``(the step's info entries, the episode log entry)``."""
    part, placed, poses, slot = placement.part, placement.placed, placement.poses, placement.slot_of
    shapes = part_shapes(phys.hulls)
    prox = proximity(shapes, poses, placed, margin=DEFAULT_MARGIN)
    pen = penetration_from_proximity(shapes, prox)
    graph = graph_from_proximity(prox)
    partners = sorted(j for pair in pen.pairs if part in pair for j in pair if j != part)
    depth = max((d for pair, d in pen.depth.items() if part in pair), default=0.0)
    new_pen = [j for j in partners if tuple(sorted((int(slot[part]), int(slot[j])))) not in phys.gt_pairs]

    res = settle(
        phys.hulls,
        poses,
        mode="welded",
        seconds=placement.settle_seconds,
        weld_pairs=graph.edges,
        indices=placed,
        scene=world,
        rest_seconds=REST_SECONDS,
        min_seconds=MIN_SECONDS,
    )
    displaced = placed if res.exploded else res.displaced_parts
    ref = phys.gt_displaced(frozenset(int(slot[i]) for i in placed), placement.settle_seconds, world)
    new_disp = [i for i in displaced if int(slot[i]) not in ref]
    out = {
        "penetration_depth": float(depth),
        "interpenetrating_parts": partners,
        "new_interpenetrations": len(new_pen),
        "displaced_parts": [int(i) for i in displaced],
        "new_displaced": len(new_disp),
        "max_displacement": float(res.displacement[placed].max()),
        "exploded": bool(res.exploded),
        "settle_steps": int(res.steps),
    }
    log_entry = {
        "pairs": [(min(part, j), max(part, j)) for j in partners],
        "new_pairs": len(new_pen),
        "depth": float(depth),
        "displaced": list(out["displaced_parts"]),
        "new_displaced": len(new_disp),
        "connected": bool(graph.connected),
        "rooted": bool(graph.rooted),
        "stable": bool(res.stable),
    }
    return out, log_entry


def episode_physics(log: list[dict[str, Any]], phys: ScenePhysics) -> dict[str, Any]:
    """Physics summary of a finished episode from its per-step ``log`` (no extra simulation).

    Every pair of parts was checked when the later of the two was placed, so the pairs listed
    are exactly the interpenetrating pairs of the final assembly; ``connected``, ``rooted`` and
    ``welded_stable`` are those of the final (complete) assembly's check.
    """
    pairs = sorted({p for entry in log for p in entry["pairs"]})
    final = log[-1]
    return {
        "interpenetrating_pairs": [[int(i), int(j)] for i, j in pairs],
        "max_penetration_depth": float(max((e["depth"] for e in log), default=0.0)),
        "new_interpenetrations": int(sum(e["new_pairs"] for e in log)),
        "steps_with_displacement": int(sum(bool(e["displaced"]) for e in log)),
        "displaced_parts": sorted({int(i) for e in log for i in e["displaced"]}),
        "new_displaced": int(sum(e["new_displaced"] for e in log)),
        "connected": final["connected"],
        "rooted": final["rooted"],
        "welded_stable": final["stable"],
        "gt_interpenetrating_pairs": [[int(i), int(j)] for i, j in sorted(phys.gt_pairs)],
    }
