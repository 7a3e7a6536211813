"""Physics-aware refinement of one predicted assembly: :func:`refine_poses`.

Predicted poses are close but physically wrong (PA forgives about 0.07 of error,
interpenetration starts at 0.005). Each part moves a little, a translation and a small rotation
held near its prediction, keeping the manual's order, so that overlaps are pushed apart,
near-contacts closed into face contacts and floating parts lowered onto their supports
(DESIGN "Physics-aware refinement"). No ground truth is used, so it works on predictions of
real furniture.

How:

1. the parts are taken in the manual's order (the predicted ``order``; without one, bottom to
   top); each is settled onto the parts placed before it and onto the floor z = 0
   (:func:`~assembly_sim.refine.solver.refine_part`: penetration, contact and floor terms with an
   anchor to the prediction);
2. further passes refine each part again against every other part, so an overlap with a part
   placed later is pushed apart too;
3. the judge (static check: interpenetration, contacts, jointed stability; judged alone, its
   joint allowance applies) rates the prediction and the refined poses (:func:`verdict_rank`);
   the refinement is kept only when it rates better, so it never returns poses the judge rates
   worse than the prediction, nor moves parts for nothing. A prediction already plausible and
   clear of interpenetration is left as it is.

The result is deterministic: the same inputs give the same poses, bit for bit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from assembly_sim import pose as P
from assembly_sim.physics.judge import Judge, assembly_surfaces
from assembly_sim.physics.surface import PartSurface
from assembly_sim.physics.verdict import Verdict
from assembly_sim.refine.config import RefineConfig
from assembly_sim.refine.projection import project
from assembly_sim.refine.solver import solve

if TYPE_CHECKING:
    from assembly_sim.assembly import Assembly


@dataclass
class Refinement:
    """The outcome of :func:`refine_poses`.

    Attributes:
        poses: ``(N, 7)`` refined poses (unit quaternions, wxyz), in the assembly's part order.
        before: the judge's verdict on the prediction.
        after: its verdict on ``poses``.
        translation: ``(N,)`` how far each part moved from its prediction.
        rotation_deg: ``(N,)`` how far each part turned from its prediction (degrees).
        refined: False when the prediction was kept (the judge rated the refinement no better).
        iterations: Gauss-Newton iterations over all parts and passes.
        seconds: wall time of the refinement, judging included.
        candidate: the judge's verdict on the refined poses, kept or not (None when the
            prediction needed no refinement).
    """

    poses: np.ndarray
    before: Verdict
    after: Verdict
    translation: np.ndarray
    rotation_deg: np.ndarray
    refined: bool
    iterations: int = 0
    seconds: float = 0.0
    candidate: Verdict | None = None

    def summary(self) -> dict:
        """Plain JSON figures of this refinement (what ``assembly-sim refine`` records)."""
        return {
            "plausible_before": bool(self.before.plausible),
            "plausible_after": bool(self.after.plausible),
            "interpenetrating_before": len(self.before.interpenetrating_pairs),
            "interpenetrating_after": len(self.after.interpenetrating_pairs),
            "max_depth_before": float(self.before.max_penetration_depth),
            "max_depth_after": float(self.after.max_penetration_depth),
            "refined": bool(self.refined),
            "max_translation": float(self.translation.max(initial=0.0)),
            "max_rotation_deg": float(self.rotation_deg.max(initial=0.0)),
            "iterations": int(self.iterations),
            "seconds": float(self.seconds),
        }


def verdict_rank(v: Verdict) -> tuple[bool, bool, bool]:
    """What a refinement must improve: (plausible with no interpenetrating pair at all,
    plausible, no interpenetrating pair); larger is better."""
    clear = not v.interpenetrating_pairs
    return (bool(v.plausible) and clear, bool(v.plausible), clear)


def keep_refinement(before: Verdict, after: Verdict) -> bool:
    """Whether refined poses judged ``after`` replace a prediction judged ``before``: when they
    are plausible and rank better (:func:`verdict_rank`). A refinement that cannot make the
    assembly plausible only moves parts away from the prediction, at a risk to its geometry."""
    return bool(after.plausible) and verdict_rank(after) > verdict_rank(before)


def default_order(surfaces: list[PartSurface], poses: np.ndarray) -> list[int]:
    """Bottom to top by each part's lowest point (the order when none is predicted)."""
    return sorted(range(len(surfaces)), key=lambda i: (_lowest(surfaces[i], poses[i]), i))


def _lowest(s: PartSurface, pose: np.ndarray) -> float:
    return float((s.vertices @ P.quat_to_matrix(pose[3:])[2]).min() + pose[2])


def refine_surfaces(
    surfaces: list[PartSurface],
    poses: np.ndarray,
    order: list[int] | None = None,
    config: RefineConfig | None = None,
    judge: Judge | None = None,
) -> Refinement:
    """:func:`refine_poses` on parts given by their surfaces (canonical frame)."""
    start = time.perf_counter()
    cfg = config or RefineConfig()
    judge = judge or Judge(cfg.physics)
    n = len(surfaces)
    raw = np.asarray(poses, dtype=np.float64).copy()
    problem = P.validate_poses(raw, n, unit_tol=1e-2)
    if problem:
        raise ValueError(problem)
    raw[:, 3:] = P.normalize_quat(raw[:, 3:])
    if order is None:
        order = default_order(surfaces, raw)
    if sorted(int(i) for i in order) != list(range(n)):
        raise ValueError(f"order must be a permutation of 0..{n - 1}, got {list(order)}")
    before = judge.judge_parts(surfaces, raw)
    if all(verdict_rank(before)):  # nothing to improve: left as it is
        return Refinement(raw, before, before, np.zeros(n), np.zeros(n), False, 0,
                          time.perf_counter() - start)
    current = raw.copy()
    # The floor is z = 0 (the datasets' convention); an assembly floating as a whole is first
    # lowered onto it, as the judge would.
    lowest = min(_lowest(surfaces[i], current[i]) for i in range(n))
    if lowest > cfg.capture:
        current[:, 2] -= lowest
    anchors = current.copy()
    grounded = np.array([_lowest(surfaces[i], current[i]) < cfg.capture for i in range(n)])
    iterations = 0
    if cfg.settle:
        for k, i in enumerate(order):
            res = solve(surfaces, current, anchors, cfg, grounded, list(order[:k + 1]), [i], cfg.iterations)
            current, iterations = res.poses, iterations + res.iterations
    if cfg.joint_iterations:
        res = solve(surfaces, current, anchors, cfg, grounded, list(range(n)), list(range(n)),
                    cfg.joint_iterations)
        current, iterations = res.poses, iterations + res.iterations
    if cfg.projection_iterations:
        grounded = np.array([_lowest(surfaces[i], current[i]) < cfg.capture for i in range(n)])
        current = project(surfaces, current, anchors, grounded, cfg)
    candidate = after = judge.judge_parts(surfaces, current)
    refined = keep_refinement(before, after)
    if not refined:
        current, after = raw, before
    translation = np.linalg.norm(current[:, :3] - raw[:, :3], axis=1)
    rotation = np.degrees(P.rotation_angle(current[:, 3:], raw[:, 3:]))
    return Refinement(current, before, after, translation, rotation, refined, iterations,
                      time.perf_counter() - start, candidate)


def refine_poses(
    assembly: Assembly,
    poses: np.ndarray,
    order: list[int] | None = None,
    config: RefineConfig | None = None,
    judge: Judge | None = None,
) -> Refinement:
    """Refine predicted ``poses`` ``(N, 7)`` of ``assembly`` into a physically plausible assembly.

    Args:
        assembly: the parts (their ground-truth poses are not read).
        poses: ``(N, 7)`` predicted poses in the assembly's part order.
        order: the predicted placement sequence (default: bottom to top).
        config: the settings (default :class:`RefineConfig`).
        judge: the judge rating the prediction and the refinement (default: one built from
            ``config.physics``).
    Returns:
        A :class:`Refinement`: the refined poses, the verdicts before and after, how far each
        part moved.
    """
    return refine_surfaces(assembly_surfaces(assembly), poses, order, config, judge)
