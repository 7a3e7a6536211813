"""Physics-aware refinement of one predicted assembly: :func:`refine_poses`.

Predicted poses are close but physically wrong (PA forgives about 0.07 of error,
interpenetration starts at 0.005). Each part moves a little, a translation and a small rotation
held near its prediction, keeping the manual's order, so that overlaps are pushed apart,
near-contacts closed into face contacts and floating parts lowered onto their supports
(DESIGN "Physics-aware refinement"). No ground truth is used, so it works on predictions of
real furniture.

How:

1. the parts are measured at the judge's surface samples, thinned
   (``RefineConfig.sample_spacing``, :func:`thinned`): the verdicts use every sample;
2. a Gauss-Newton pass refines every part against every other part and the floor z = 0
   (:func:`~assembly_sim.refine.solver.solve`: penetration, contact and floor terms with an
   anchor to the prediction; optionally first each part in the manual's order onto the parts
   placed before it, ``settle``);
3. the depenetration program (:func:`~assembly_sim.refine.projection.project`) takes out the
   overlaps that pass left, as constraints;
4. the judge (static check: interpenetration, contacts, jointed stability; judged alone, its
   joint allowance applies, none for an assembly whose parts are modelled touching:
   ``RefineConfig.judge_physics``) rates the prediction and both candidates, the Gauss-Newton poses
   and the projected ones (the program can open a contact the first pass held); steps 2 and 3
   run again from the projected poses, ``RefineConfig.rounds`` times in all, until a candidate
   is plausible and clear (the later rounds' candidates count only then: they move the parts
   farther);
5. when neither is plausible and clear, steps 2 to 4 run again from the prediction with its
   rotations squared: each within ``RefineConfig.square_deg`` of a rotation square to the
   assembly's axes starts from that one, and the bounds hold it near it (the furniture prior
   of :mod:`~assembly_sim.refine.alignment`: a frame tilted a few degrees stands on one leg);
6. when the best candidate still overlaps, steps 2 to 4 run once more from the prediction
   with wider bounds (``RefineConfig.wide_translation``, ``wide_rotation_deg``); their
   candidates count only when one is plausible and clear.

The best candidate (:func:`~assembly_sim.refine.ranking.candidate_rank`, then the one that moved
the parts' surfaces least from the prediction) is kept when it rates better than the prediction
and is plausible or clear of interpenetration (:func:`~assembly_sim.refine.ranking.keep_refinement`),
so the refinement never returns poses the judge rates worse. The parts it moved are then put back
towards their predictions as far as the judge allows (:func:`relax`): a refinement moves no part
farther than the verdict needs. When the result (or the prediction kept) is plausible but holds
pairs the judge forgives as joints, each is taken out by a last short move where the verdict
allows (:func:`~assembly_sim.refine.clearing.clear`). A prediction already plausible and clear of
interpenetration is left as it is.

The result is deterministic: the same inputs give the same poses, bit for bit.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from assembly_sim import pose as P
from assembly_sim.physics.judge import Judge, assembly_surfaces
from assembly_sim.physics.surface import PartSurface
from assembly_sim.physics.surface_query import PairCache
from assembly_sim.physics.verdict import Verdict
from assembly_sim.refine.alignment import square_rotations
from assembly_sim.refine.clearing import clear
from assembly_sim.refine.config import RefineConfig
from assembly_sim.refine.projection import project
from assembly_sim.refine.ranking import candidate_rank, keep_refinement, rank_before_statics, verdict_rank
from assembly_sim.refine.solver import radius, reach, solve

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
        refined: False when the prediction was kept (see :func:`keep_refinement`).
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


def _spread(surfaces: list[PartSurface], poses: np.ndarray, anchors: np.ndarray) -> float:
    """How far ``poses`` moved the parts' surfaces from ``anchors``: the area-weighted sum of
    each part's squared translation plus its rotation at its RMS radius squared (what SCD
    pays for a move)."""
    dt2 = np.sum((poses[:, :3] - anchors[:, :3]) ** 2, axis=1)
    turn = P.rotation_angle(poses[:, 3:], anchors[:, 3:])
    r = np.array([radius(s) for s in surfaces])
    return float(np.sum(np.array([s.area for s in surfaces]) * (dt2 + (r * turn) ** 2)))


def part_moves(reaches: np.ndarray, poses: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """``(N,)`` how far each part's surface moved from ``anchors`` to ``poses`` ``(N, 7)`` at
    most: its translation plus its turn at its farthest point, ``reaches`` ``(N,)`` from its
    centre."""
    dt = np.linalg.norm(poses[:, :3] - anchors[:, :3], axis=1)
    return dt + reaches * P.rotation_angle(poses[:, 3:], anchors[:, 3:])


def thinned(surface: PartSurface, spacing: float) -> PartSurface:
    """``surface`` with its samples thinned to about one per ``spacing`` squared of area (every
    vertex kept while they are fewer), each remaining sample standing for the area of those
    dropped beside it. The mesh and its key stay: the queries on it are the same."""
    n_vertices = int(np.count_nonzero(surface.areas == 0))
    count = max(int(surface.area / spacing**2), 1)
    if len(surface.points) <= count + n_vertices:
        return surface
    vertex_stride = max(1, -(-n_vertices // count))
    area_idx = np.arange(n_vertices, len(surface.points))
    stride = -(-len(area_idx) // count)
    keep = np.r_[np.arange(0, n_vertices, vertex_stride), area_idx[::stride]]
    areas = surface.areas[keep] * (surface.area / max(float(surface.areas[keep].sum()), 1e-30))
    return dataclasses.replace(surface, points=surface.points[keep], normals=surface.normals[keep],
                               areas=areas)


def default_order(surfaces: list[PartSurface], poses: np.ndarray) -> list[int]:
    """Bottom to top by each part's lowest point (the order when none is predicted)."""
    return sorted(range(len(surfaces)), key=lambda i: (_lowest(surfaces[i], poses[i]), i))


def _lowest(s: PartSurface, pose: np.ndarray) -> float:
    return float((s.vertices @ P.quat_to_matrix(pose[3:])[2]).min() + pose[2])


def _grounded(surfaces: list[PartSurface], poses: np.ndarray, capture: float) -> np.ndarray:
    """``(N,)`` bool: the parts reaching within ``capture`` of the floor."""
    return np.array([_lowest(s, pose) < capture for s, pose in zip(surfaces, poses, strict=True)])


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
    prediction = raw.copy()
    # The floor is z = 0 (the datasets' convention); an assembly floating as a whole is lowered
    # onto it while it is refined, as the judge would, and raised back after: the judge's
    # verdict does not depend on the height, the geometric metrics do.
    lowest = min(_lowest(surfaces[i], prediction[i]) for i in range(n))
    lowered = lowest if lowest > cfg.capture else 0.0
    prediction[:, 2] -= lowered
    work = [thinned(s, cfg.sample_spacing) for s in surfaces]
    reaches = np.array([reach(s) for s in surfaces])
    candidates, iterations = _candidates(surfaces, work, prediction, order, cfg, judge)
    if not max(c[1] for c in candidates)[0]:
        # Not plausible and clear: again from the predicted rotations squared (the furniture
        # prior of :mod:`~assembly_sim.refine.alignment`).
        squared = prediction.copy()
        squared[:, 3:], square = square_rotations(
            prediction[:, 3:], cfg.square_deg, reaches, cfg.square_move)
        if square.any():
            more, extra = _candidates(surfaces, work, squared, order, cfg, judge)
            candidates, iterations = candidates + more, iterations + extra
    best = max(c[1] for c in candidates)
    if not best[0] and not best[2]:
        # Still overlapping: again from the prediction with wider bounds (an overlap the
        # bounds would not let out). They count only when they get there: they move the
        # parts farther.
        wide = dataclasses.replace(cfg, max_translation=cfg.wide_translation,
                                   max_rotation_deg=cfg.wide_rotation_deg)
        more, extra = _candidates(surfaces, work, prediction, order, wide, judge)
        iterations += extra
        if max(c[1] for c in more)[0]:
            candidates += more
    current, _, after = max(candidates, key=lambda c: (c[1], -_spread(surfaces, c[0], prediction)))
    refined = keep_refinement(before, after)
    if refined and cfg.relax_move > 0:
        current, after = relax(surfaces, current, prediction, after, judge, reaches, cfg)
    candidate = after
    if not refined:
        current, after = prediction, before
    if cfg.clear_move > 0 and after.plausible and after.interpenetrating_pairs:
        cleared, after = clear(surfaces, current, prediction, after, judge, cfg)
        if cleared is not current:
            current, candidate, refined = cleared, after, True
    if refined:
        current = current.copy()
        current[:, 2] += lowered
    else:
        current, after = raw, before
    translation = np.linalg.norm(current[:, :3] - raw[:, :3], axis=1)
    rotation = np.degrees(P.rotation_angle(current[:, 3:], raw[:, 3:]))
    return Refinement(current, before, after, translation, rotation, refined, iterations,
                      time.perf_counter() - start, candidate)


# Of the way back to the prediction, tried in turn: the whole pose, then the rotation alone (a
# board turned to lie flat on its support slid there too; the slide may be needed, the turn not).
RELAX_TRIES = ((1.0, False), (0.5, False), (0.25, False), (0.125, False), (1.0, True), (0.5, True))


def relax(surfaces: list[PartSurface], poses: np.ndarray, prediction: np.ndarray, verdict: Verdict,
          judge: Judge, reaches: np.ndarray, cfg: RefineConfig) -> tuple[np.ndarray, Verdict]:
    """Refined ``poses`` ``(N, 7)`` judged ``verdict``, each part moved farther than
    ``cfg.relax_move`` from ``prediction`` ``(N, 7)`` (its surface, at most; ``reaches``
    ``(N,)`` as in :func:`part_moves`) put back towards it, farthest first, by the first of
    ``RELAX_TRIES`` (a fraction of the way, of the whole pose or of the rotation alone) that
    the judge rates no worse (:func:`candidate_rank`) with no overlap deeper by more than
    ``cfg.depth_tolerance`` than at the start of the pass; a trial its overlaps rule out is
    not weighed by the statics, and a step back shorter than ``cfg.relax_move`` is not tried.
    The parts are gone over again while a pass puts one back, at most ``cfg.relax_passes``
    times (a part put back can make room for another). Returns the poses and their verdict.

    The passes move every part that any term pulls on, and the contact terms pull on faces that
    need no contact (a shelf near a divider it does not rest on): a move the verdict does not
    need costs geometry for nothing. An overlap the judge forgives as a joint is no reason to
    move back into it: the ground truth may not have that joint.
    """
    rank = candidate_rank(verdict)
    cache = PairCache()  # a trial moves one part: the other pairs are measured once
    for _ in range(cfg.relax_passes):
        depth = {(a, b): d for a, b, d, _ in verdict.overlaps}

        def worth_statics(v: Verdict, depth: dict = depth) -> bool:
            deeper = any(d > depth.get((a, b), 0.0) + cfg.depth_tolerance for a, b, d, _ in v.overlaps)
            return not deeper and rank_before_statics(v) >= rank

        moved = False
        move = part_moves(reaches, poses, prediction)
        for i in np.argsort(-move, kind="stable"):
            if move[i] <= cfg.relax_move:
                break
            for fraction, turn_only in RELAX_TRIES:
                trial = poses.copy()
                trial[i] = P.interpolate(poses[i], prediction[i], fraction)
                if turn_only:
                    trial[i, :3] = poses[i, :3]
                if part_moves(reaches[i:i + 1], trial[i:i + 1], poses[i:i + 1])[0] <= cfg.relax_move:
                    continue  # too small a step back to be worth a verdict
                v = judge.judge_parts(surfaces, trial, screen=worth_statics, cache=cache)
                if v is not None and candidate_rank(v) >= rank:
                    poses, verdict, moved = trial, v, True
                    break
        if not moved:
            break
    return poses, verdict


def _candidates(surfaces: list[PartSurface], work: list[PartSurface], start: np.ndarray,
                order: list[int], cfg: RefineConfig, judge: Judge) -> tuple[list, int]:
    """The refinements of poses ``start`` ``(N, 7)`` (also the anchors), judged: the
    Gauss-Newton poses and those the depenetration program makes of them (it takes out what
    the Gauss-Newton pass left, but can open a contact it held), the two in turn
    ``RefineConfig.rounds`` times (a contact the program opened is closed again), until one is
    plausible and clear; when none is, the first round's. Each as ``(poses, rank, verdict)``
    (:func:`candidate_rank`), with the Gauss-Newton iterations run."""
    n = len(surfaces)
    current, anchors, iterations, out = start.copy(), start, 0, []
    grounded = _grounded(surfaces, current, cfg.capture)
    if cfg.settle:
        for k, i in enumerate(order):
            res = solve(work, current, anchors, cfg, grounded, list(order[:k + 1]), [i], cfg.iterations)
            current, iterations = res.poses, iterations + res.iterations

    def judged(poses: np.ndarray) -> bool:
        verdict = judge.judge_parts(surfaces, poses)
        out.append((poses, candidate_rank(verdict), verdict))
        return all(verdict_rank(verdict))

    first_round = 1
    for k in range(cfg.rounds):
        if cfg.joint_iterations:
            res = solve(work, current, anchors, cfg, grounded, list(range(n)), list(range(n)),
                        cfg.joint_iterations)
            current, iterations = res.poses, iterations + res.iterations
            if judged(current):
                return out, iterations
        if cfg.projection_iterations:
            current = project(work, current, anchors, _grounded(surfaces, current, cfg.capture), cfg)
            if judged(current):
                return out, iterations
        if k == 0:
            first_round = max(len(out), 1)
    if not out:  # no pass ran: the start itself
        judged(current)
    # The later rounds count only when they end plausible and clear: they move the parts
    # farther, and an assembly still overlapping after them loses geometry for nothing (a
    # storage unit predicted 0.009 too small throughout lost SR so).
    return out[:first_round], iterations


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
            ``config.judge_physics(assembly.parts_touch)``).
    Returns:
        A :class:`Refinement`: the refined poses, the verdicts before and after, how far each
        part moved.
    """
    config = config or RefineConfig()
    judge = judge or Judge(config.judge_physics(assembly.parts_touch))
    return refine_surfaces(assembly_surfaces(assembly), poses, order, config, judge)
