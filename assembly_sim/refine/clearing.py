"""Forgiven overlaps taken out: the last step of a refinement that ends plausible (:func:`clear`).

Judged alone, the judge forgives a pair reaching up to ``joint_depth`` into each other as a joint
of the product (a dowel in its hole), since without a ground truth it cannot tell one from an
overlap. The refinement's passes take every overlap out where they can; where the verdict needs
one of its parts to stay, they may leave several such pairs, deeper than the interpenetration
thresholds. Against its ground truth, one that the product does not have is a new
interpenetration. So each pair still interpenetrating is tried once more, alone: one of its
parts moved by the least translation that takes the pair out of interpenetration (the depth and
overlap thresholds), along one of a few directions, and the move is kept when the judge rates
the whole assembly better (:func:`~assembly_sim.refine.ranking.candidate_rank`: plausible
still, and a pair fewer). A joint the verdict needs (the assembly would fall apart without it)
stays.
"""

from __future__ import annotations

import numpy as np

from assembly_sim import pose as P
from assembly_sim.physics.judge import Judge
from assembly_sim.physics.surface import PartSurface
from assembly_sim.physics.surface_query import PairCache, surface_query
from assembly_sim.physics.verdict import Verdict
from assembly_sim.refine.config import RefineConfig
from assembly_sim.refine.ranking import candidate_rank

BISECTIONS = 7  # the least move along a direction, to 1/128 of cfg.clear_move
PASSES = 2  # over the pairs: a part moved can make room for another


def _interpenetrating(judge: Judge, surfaces: list[PartSurface], poses: np.ndarray, a: int, b: int) -> bool:
    """Whether parts ``a`` and ``b`` interpenetrate at ``poses``, measured on the pair alone."""
    cfg = judge.config
    g = surface_query(surfaces, poses, [a, b], cfg.contact_distance, cfg.ground_distance).pairs.get((a, b))
    return g is not None and cfg.interpenetrates(g.depth, g.overlap_fraction)


def _directions(rot: np.ndarray) -> list[np.ndarray]:
    """The world axes and a part's own axes (columns of ``rot`` ``(3, 3)``), both ways, without repeats."""
    out: list[np.ndarray] = []
    for d in (*np.eye(3), *rot.T):
        for v in (d, -d):
            if all(float(v @ u) < 0.999 for u in out):
                out.append(v)
    return out


def _least_move(judge: Judge, surfaces: list[PartSurface], poses: np.ndarray, k: int, d: np.ndarray,
                a: int, b: int, longest: float) -> np.ndarray | None:
    """``poses`` with part ``k`` moved along ``d`` ``(3,)`` by the least distance (at most
    ``longest``) that takes the pair ``(a, b)`` out of interpenetration, or None when none does."""
    def moved(s: float) -> np.ndarray:
        trial = poses.copy()
        trial[k, :3] += s * d
        return trial

    if _interpenetrating(judge, surfaces, moved(longest), a, b):
        return None
    lo, hi = 0.0, longest
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        if _interpenetrating(judge, surfaces, moved(mid), a, b):
            lo = mid
        else:
            hi = mid
    return moved(hi)


def clear(surfaces: list[PartSurface], poses: np.ndarray, prediction: np.ndarray, verdict: Verdict,
          judge: Judge, cfg: RefineConfig) -> tuple[np.ndarray, Verdict]:
    """Plausible ``poses`` ``(N, 7)`` judged ``verdict``, their interpenetrating pairs taken out
    where the verdict allows (see the module docstring).

    For each pair in turn, each of its two parts is tried along the world axes and its own axes,
    both ways, moved at most ``cfg.clear_move`` and never farther than ``cfg.wide_translation``
    from ``prediction`` ``(N, 7)``; of the moves the judge rates better than the poses so far, the
    cheapest is kept (a small part moved rather than a big one: the part's area times its
    squared move). Twice over the pairs at most. Returns the poses and their verdict
    (``poses`` and ``verdict`` themselves when nothing was kept).
    """
    rank = candidate_rank(verdict)
    cache = PairCache()  # a trial moves one part: the other pairs are measured once
    for _ in range(PASSES):
        cleared = False
        for a, b in [tuple(p) for p in verdict.interpenetrating_pairs]:
            if [a, b] not in verdict.interpenetrating_pairs:  # taken out with another pair
                continue
            best: tuple[float, np.ndarray, Verdict] | None = None
            for k in (a, b):
                for d in _directions(P.quat_to_matrix(poses[k, 3:])):
                    trial = _least_move(judge, surfaces, poses, k, d, a, b, cfg.clear_move)
                    if trial is None or (np.linalg.norm(trial[k, :3] - prediction[k, :3])
                                         > cfg.wide_translation):
                        continue
                    # What the move costs the geometry: the part's area times its squared move.
                    move = surfaces[k].area * float(np.sum((trial[k, :3] - poses[k, :3]) ** 2))
                    if best is not None and move >= best[0]:
                        continue
                    v = judge.judge_parts(surfaces, trial, cache=cache)
                    if candidate_rank(v) > rank:
                        best = (move, trial, v)
            if best is not None:
                _, poses, verdict = best
                rank, cleared = candidate_rank(verdict), True
        if not cleared:
            break
    return poses, verdict
