"""Damped Gauss-Newton over the poses of several parts at once, each bounded near its prediction.

The unknowns are, per movable part, a translation and a rotation vector about the part's centre,
applied on the left (``R <- exp(dw) R``, ``t <- t + dt``). Each iteration measures the residual
blocks of :mod:`~assembly_sim.refine.terms` between every pair of parts present (at least one of
them movable) and against the floor, adds an anchor per part (its displacement from the
prediction, the rotation measured at the part's RMS radius so both are lengths), and solves the
``6M x 6M`` normal equations with Levenberg-Marquardt damping. A part's step is capped at
``step``; the pose is then held within ``max_translation`` and ``max_rotation_deg`` of the
prediction. A step that raises the cost is taken back and the damping raised.

One part movable among fixed ones is the settling of a part onto those placed before it; every
part movable is the joint pass, where an overlap moves both parts of it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from assembly_sim import pose as P
from assembly_sim.physics.surface import PartSurface
from assembly_sim.refine.config import RefineConfig
from assembly_sim.refine.terms import Block, PairState, Posed, TermSettings, floor_block, pair_blocks


@dataclass
class SolveResult:
    """Outcome of :func:`solve`.

    Attributes:
        poses: ``(N, 7)`` the poses after solving (parts not movable unchanged).
        iterations: Gauss-Newton iterations run.
        pairs: per pair ``(i, j)`` within reach at the end, what its residuals say.
    """

    poses: np.ndarray
    iterations: int
    pairs: dict[tuple[int, int], PairState] = field(default_factory=dict)


def settings(cfg: RefineConfig) -> TermSettings:
    """The term settings of ``cfg``."""
    return TermSettings(cfg.clearance, cfg.hold, cfg.capture, float(np.cos(np.radians(cfg.parallel_deg))),
                        cfg.penetration_weight, cfg.contact_weight, cfg.floor_weight, cfg.contact_share,
                        cfg.physics.contact_distance, cfg.floor_capture)


def radius(surface: PartSurface) -> float:
    """RMS distance of a part's surface from its centre (what turns a rotation into a length)."""
    r2 = np.average(np.sum(surface.points**2, axis=1), weights=surface.areas + 1e-12)
    return max(float(np.sqrt(r2)), 1e-6)


def posed(surface: PartSurface, pose: np.ndarray) -> Posed:
    """``surface`` at ``pose`` ``(7,)``."""
    return Posed(surface, P.quat_to_matrix(pose[3:]), np.asarray(pose[:3], dtype=np.float64))


def reach(surface: PartSurface) -> float:
    """Distance of a part's farthest surface point from its centre (how far a turn moves it)."""
    return max(float(np.linalg.norm(surface.points, axis=1).max(initial=0.0)), 1e-6)


def bounded(rot: np.ndarray, t: np.ndarray, rot0: np.ndarray, t0: np.ndarray, cfg: RefineConfig):
    """The pose held within the bounds around the prediction ``(rot0, t0)``."""
    dt = t - t0
    norm = float(np.linalg.norm(dt))
    if norm > cfg.max_translation:
        t = t0 + dt * (cfg.max_translation / norm)
    w = P.quat_to_axis_angle(P.matrix_to_quat(rot @ rot0.T))
    angle = float(np.linalg.norm(w))
    limit = np.radians(cfg.max_rotation_deg)
    if angle > limit:
        rot = P.quat_to_matrix(P.axis_angle_to_quat(w * (limit / angle))) @ rot0
    return rot, t


CONVERGED = 1e-5  # a step that lowers the cost by less than this fraction ends the stage


class Problem:
    """The parts present, which of them move, and how their residuals are measured."""

    def __init__(self, surfaces: list[PartSurface], anchors: np.ndarray, present: list[int],
                 movable: list[int], grounded: np.ndarray, cfg: RefineConfig) -> None:
        self.surfaces = surfaces
        self.present = sorted(present)
        self.movable = sorted(movable)
        self.slot = {p: k for k, p in enumerate(self.movable)}
        self.grounded = grounded
        self.cfg = cfg
        self.terms = settings(cfg)
        self.rot0 = {i: P.quat_to_matrix(anchors[i, 3:]) for i in self.movable}
        self.t0 = {i: anchors[i, :3].astype(np.float64) for i in self.movable}
        self.radius = {i: radius(surfaces[i]) for i in self.movable}
        # Per part and degree of freedom (translation, then rotation at the part's radius).
        weights = np.r_[np.full(3, cfg.anchor_weight), np.full(3, cfg.rotation_anchor_weight)]
        # The same for every part (the parts' mean area): a big part held harder than the small
        # ones around it would make them move to it (legs up to a top floating above them).
        mean_area = float(np.mean([surfaces[i].area for i in self.present]))
        self.anchor = {i: weights * mean_area for i in self.movable}
        self.directions: dict[tuple[int, int], np.ndarray] = {}  # per overlapping pair, kept
        moving = set(self.movable)
        self.pairs = [(a, b) for k, a in enumerate(self.present) for b in self.present[k + 1:]
                      if a in moving or b in moving]

    def offsets(self, rot: dict, t: dict) -> dict[int, np.ndarray]:
        """Per movable part, ``[t - t0, radius * w]`` (its anchor residual)."""
        out = {}
        for i in self.movable:
            w = P.quat_to_axis_angle(P.matrix_to_quat(rot[i] @ self.rot0[i].T))
            out[i] = np.concatenate([t[i] - self.t0[i], self.radius[i] * w])
        return out

    def measure(self, rot: dict, t: dict) -> tuple[list[Block], dict, float, dict]:
        """Blocks, pair states, cost and anchor offsets at the poses ``rot``, ``t``."""
        parts = {i: Posed(self.surfaces[i], rot[i], t[i]) for i in self.present}
        blocks: list[Block] = []
        states: dict[tuple[int, int], PairState] = {}
        for a, b in self.pairs:
            found, state = pair_blocks(a, parts[a], b, parts[b], self.terms, self.directions)
            blocks += found
            if state is not None:
                states[(a, b)] = state
        for i in self.movable:
            blocks.append(floor_block(i, parts[i], self.terms, bool(self.grounded[i])))
        offsets = self.offsets(rot, t)
        cost = sum(float(b.loss.sum()) for b in blocks)
        cost += sum(0.5 * float(self.anchor[i] @ o**2) for i, o in offsets.items())
        return blocks, states, cost, offsets

    def step(self, blocks: list[Block], offsets: dict, damping: float) -> np.ndarray:
        """The damped Gauss-Newton step ``(M, 6)`` of the movable parts."""
        m = len(self.movable)
        h = np.zeros((6 * m, 6 * m))
        g = np.zeros(6 * m)
        for blk in blocks:
            idx = [(self.slot[p], rows) for p, rows in zip(blk.parts, blk.rows, strict=True)
                   if p in self.slot]
            for ka, ra in idx:
                wa = ra * blk.w[:, None]
                g[6 * ka:6 * ka + 6] += wa.T @ blk.r
                for kb, rb in idx:
                    h[6 * ka:6 * ka + 6, 6 * kb:6 * kb + 6] += wa.T @ rb
        for i, o in offsets.items():
            k = self.slot[i]
            scale = np.r_[np.ones(3), np.full(3, self.radius[i])]
            h[6 * k:6 * k + 6, 6 * k:6 * k + 6] += np.diag(self.anchor[i] * scale**2)
            g[6 * k:6 * k + 6] += self.anchor[i] * scale * o
        diag = np.maximum(np.diag(h), 1e-12)
        delta = -np.linalg.solve(h + damping * np.diag(diag) + 1e-12 * np.eye(6 * m), g)
        return delta.reshape(m, 6)


def solve(
    surfaces: list[PartSurface],
    start: np.ndarray,
    anchors: np.ndarray,
    cfg: RefineConfig,
    grounded: np.ndarray,
    present: list[int],
    movable: list[int],
    iterations: int,
) -> SolveResult:
    """Move the parts ``movable`` (among the parts ``present``) to lower the refinement's cost.

    Args:
        surfaces: per part its surface.
        start: ``(N, 7)`` the poses to start from.
        anchors: ``(N, 7)`` the predictions the anchor and the bounds hold the parts to.
        cfg: the settings.
        grounded: ``(N,)`` bool, the parts standing on the floor.
        present: the parts in the scene (others are ignored).
        movable: the parts that move (a subset of ``present``).
        iterations: most Gauss-Newton iterations per stage (see ``RefineConfig.stages``).
    """
    prob = Problem(surfaces, anchors, present, movable, grounded, cfg)
    poses = np.array(start, dtype=np.float64)
    rot = {i: P.quat_to_matrix(poses[i, 3:]) for i in prob.present}
    t = {i: poses[i, :3].copy() for i in prob.present}
    blocks, states, cost, offsets = prob.measure(rot, t)
    done = 0
    for stage in range(cfg.stages):
        if stage:
            # An overlap left, or a near contact left open, where the anchors and the other
            # terms pulled against it: it weighs more.
            deep = max((st.depth for st in states.values()), default=0.0) > cfg.depth_tolerance
            gaping = any(st.open for st in states.values())
            if not (deep or gaping):
                break
            terms = prob.terms
            prob.terms = dataclasses.replace(
                terms, penetration_weight=terms.penetration_weight * (cfg.stage_factor if deep else 1.0),
                contact_weight=terms.contact_weight * (cfg.stage_factor if gaping else 1.0))
            blocks, states, cost, offsets = prob.measure(rot, t)
        damping = 1e-3
        for _ in range(iterations):
            done += 1
            delta = prob.step(blocks, offsets, damping)
            new_rot, new_t = dict(rot), dict(t)
            longest = 0.0
            for i in prob.movable:
                d = delta[prob.slot[i]]
                move = float(max(np.abs(d[:3]).max(), prob.radius[i] * np.abs(d[3:]).max()))
                if move > cfg.step:
                    d = d * (cfg.step / move)
                longest = max(longest, min(move, cfg.step))
                r_new = P.quat_to_matrix(P.axis_angle_to_quat(d[3:])) @ rot[i]
                new_rot[i], new_t[i] = bounded(r_new, t[i] + d[:3], prob.rot0[i], prob.t0[i], cfg)
            new_blocks, new_states, new_cost, new_offsets = prob.measure(new_rot, new_t)
            if new_cost <= cost:
                gain = cost - new_cost
                rot, t, cost, offsets = new_rot, new_t, new_cost, new_offsets
                blocks, states = new_blocks, new_states
                damping = max(damping / 3.0, 1e-6)
                if longest < 1e-5 or gain <= CONVERGED * cost:
                    break
            else:
                damping *= 8.0
                if damping > 1e4:
                    break
    for i in prob.movable:
        poses[i] = np.concatenate([t[i], P.matrix_to_quat(rot[i])])
    return SolveResult(poses, done, states)

