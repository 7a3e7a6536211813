"""Tests of the step matching: each part, posed for each step, against the lines that step adds."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from assembly_sim.datasets.procedural import generate
from assembly_sim.manual import render_manual
from assembly_sim.manual.step_match import StepMatchConfig, StepMatcher


def _true_steps(manual) -> np.ndarray:
    steps = np.empty(sum(len(p) for p in manual.step_parts), dtype=np.int64)
    for k, parts in enumerate(manual.step_parts):
        steps[parts] = k
    return steps


@pytest.mark.parametrize("category, seed", [("chair", 3), ("storage", 5)])
def test_parts_at_their_true_poses_match_their_own_steps(category, seed):
    asm = generate(category, seed=seed)
    manual = render_manual(asm)
    truth = _true_steps(manual)
    # Every part at its true pose whichever step it is tried in: the drawings alone must then
    # say which step adds it (up to equivalent parts, which draw alike).
    costs = StepMatcher(asm, manual).costs(np.repeat(asm.poses[:, None], manual.n_steps, axis=1))
    assert costs.shape == (asm.n_parts, manual.n_steps)
    assert np.all(costs[np.arange(asm.n_parts), truth] < 1.0)
    rows, cols = linear_sum_assignment(costs)
    matched = np.empty(asm.n_parts, dtype=np.int64)
    matched[rows] = cols
    groups = np.asarray(asm.group_ids)
    for g in np.unique(groups):
        members = groups == g
        assert sorted(matched[members]) == sorted(truth[members]), (g, matched, truth)
    assert len(np.unique(groups)) < asm.n_parts  # the equivalent parts were exercised


def test_a_part_out_of_view_costs_the_most():
    asm = generate("table", seed=1)
    manual = render_manual(asm)
    poses = np.repeat(asm.poses[:, None], manual.n_steps, axis=1)
    cfg = StepMatchConfig()
    matcher = StepMatcher(asm, manual, cfg)
    before = matcher.costs(poses)
    poses[0, :, :3] += 100.0  # out of every step's view
    costs = matcher.costs(poses)
    assert np.all(costs[0] == 2 * cfg.shift.truncate_px) and before[0].min() < 1.0
    assert np.array_equal(costs[1:], before[1:])  # each part is drawn alone


def test_bad_input_is_refused():
    asm = generate("table", seed=1)
    manual = render_manual(asm)
    with pytest.raises(ValueError, match="poses"):
        StepMatcher(asm, manual).costs(asm.poses)
    with pytest.raises(ValueError, match="weight"):
        StepMatchConfig(weight=-1.0)


def test_a_part_given_a_square_turn_matches_again_in_its_turns():
    from assembly_sim import pose as P

    asm = generate("chair", seed=3)
    manual = render_manual(asm)
    truth = _true_steps(manual)
    # The most elongated part, whose square turns draw other outlines.
    extents = np.array([np.ptp(p.vertices, axis=0) for p in asm.parts])
    i = int(np.argmax(extents.max(axis=1) / extents.min(axis=1)))
    k = int(truth[i])
    pose = asm.poses[i].copy()
    turned = np.r_[pose[:3], P.matrix_to_quat(P.quat_to_matrix(pose[3:]) @ P.CUBE_ROTATIONS[1])]
    poses = np.repeat(asm.poses[:, None], manual.n_steps, axis=1)
    poses[i, k] = turned
    matcher = StepMatcher(asm, manual)
    assert matcher.costs(poses)[i, k] > 1.0  # the turn draws another outline ...
    assert matcher.turned_cost(i, turned, k) < 1.0  # ... and one of its turns is the part's own
