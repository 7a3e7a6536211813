"""Physics-aware refinement (assembly_sim.refine): known answers on small scenes, and its promises.

The scenes are built with the project's conventions (normalised: the shape's diagonal is 1, it
stands on z = 0), so the distances below are the judge's: interpenetration beyond 0.005 deep,
contact within 0.005. The ground truth is used only to measure, never by the refinement.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from assembly_sim import pose as P
from assembly_sim.datasets import procedural
from assembly_sim.evaluation.predictions import noisy_poses
from assembly_sim.metrics import assembly_metrics
from assembly_sim.physics.config import PhysicsConfig
from assembly_sim.physics.judge import Judge, assembly_surfaces
from assembly_sim.physics.verdict import Verdict
from assembly_sim.refine import RefineConfig, refine_poses
from assembly_sim.refine.ranking import candidate_rank, keep_refinement
from assembly_sim.refine.refinement import part_moves, relax, thinned
from assembly_sim.refine.solver import reach
from tests.common import box_table, boxes_assembly

STATIC = PhysicsConfig(modes=("jointed",))


def _block_and_cube():
    """A block standing on the floor with a cube resting on it (the ground truth)."""
    block, cube = ((0.5, 0.5, 0.4), (0, 0, 0.2)), ((0.2, 0.2, 0.2), (0, 0, 0.5))
    return boxes_assembly("block_cube", "storage", [[block], [cube]], ["block", "cube"])


def _moved(poses: np.ndarray, part: int, dz: float) -> np.ndarray:
    out = poses.copy()
    out[part, 2] += dz
    return out


def _judged(asm, poses) -> tuple:
    """The verdict on ``poses`` judged as evaluate does (the ground truth as reference)."""
    judge = Judge(STATIC)
    return judge(asm, poses, judge(asm))


def test_a_known_overlap_is_pushed_apart():
    asm = _block_and_cube()
    sunk = _moved(asm.poses, 1, -0.02)  # the cube 2 cm into the block
    assert _judged(asm, sunk).new_interpenetrating_pairs == [[0, 1]]
    r = refine_poses(asm, sunk, asm.order)
    assert r.refined and r.after.plausible and r.after.interpenetrating_pairs == []
    v = _judged(asm, r.poses)
    assert v.plausible and v.max_penetration_depth < 0.001
    # Apart along the overlap (up), by about its depth, without turning.
    assert r.poses[1, 2] - sunk[1, 2] > 0.015
    assert np.abs(r.poses[:, :2] - sunk[:, :2]).max() < 2e-3 and r.rotation_deg.max() < 1.0
    assert r.translation.max() == pytest.approx(np.linalg.norm(r.poses[:, :3] - sunk[:, :3], axis=1).max())


def test_a_known_gap_is_closed_into_a_face_contact():
    asm = _block_and_cube()
    hovering = _moved(asm.poses, 1, 0.012)  # 1.2 cm above the block: no contact, not plausible
    before = _judged(asm, hovering)
    assert not before.plausible and not before.connected
    r = refine_poses(asm, hovering, asm.order)
    v = _judged(asm, r.poses)
    assert r.refined and v.plausible and v.connected and v.face_contacts
    gap = r.poses[1, 2] - asm.poses[1, 2]
    assert 0.0 <= gap < STATIC.contact_distance  # down onto the block, not into it
    assert v.interpenetrating_pairs == []


def test_a_floating_part_is_lowered_onto_its_supports():
    asm = box_table()
    top = int(np.argmax(asm.poses[:, 2]))
    floating = _moved(asm.poses, top, 0.015)  # the table top 1.5 cm above its legs
    before = _judged(asm, floating)
    assert not before.plausible and top in before.unrooted_parts
    r = refine_poses(asm, floating, asm.order)
    v = _judged(asm, r.poses)
    assert r.refined and v.plausible and v.rooted and sorted(v.ground_parts) == sorted(set(range(5)) - {top})
    assert r.poses[top, 2] < floating[top, 2] - 0.01
    # The legs stay on the floor: the top came down to them, not they up to it.
    legs = [i for i in range(5) if i != top]
    assert np.abs(r.poses[legs, :3] - floating[legs, :3]).max() < 3e-3


def _frame():
    """A frame (two side panels and a rail, one part) standing on the floor, and a seat on it."""
    frame = [((0.04, 0.3, 0.4), (x, 0, 0.2)) for x in (-0.2, 0.2)] + [((0.36, 0.3, 0.04), (0, 0, 0.38))]
    return boxes_assembly("frame", "chair", [frame, [((0.44, 0.3, 0.03), (0, 0, 0.415))]], ["frame", "seat"])


def _tilted(asm):
    """The frame and its seat turned 4 degrees about the left foot's outer edge: the right foot lifts."""
    tilted = asm.poses.copy()
    feet = P.apply_pose(asm.poses[0], asm.parts[0].vertices)
    pivot = feet[np.argmin(feet[:, 0])]
    turn = P.axis_angle_to_quat(np.radians([0.0, -4.0, 0.0]))
    for i in range(2):
        tilted[i, :3] = P.quat_to_matrix(turn) @ (tilted[i, :3] - pivot) + pivot
        tilted[i, 3:] = P.quat_multiply(turn, tilted[i, 3:])
    return tilted


def test_a_tilted_part_puts_its_lifted_foot_down():
    asm = _frame()
    assert _judged(asm, asm.poses).plausible
    tilted = _tilted(asm)
    before = _judged(asm, tilted)
    assert not before.plausible and before.jointed_stable is False
    # Not squared (that would undo the tilt, see the next test): the floor capture alone.
    r = refine_poses(asm, tilted, asm.order, RefineConfig(floor_capture=0.05, square_deg=0))
    assert r.refined and _judged(asm, r.poses).plausible
    lifted = P.apply_pose(tilted[0], asm.parts[0].vertices)[:, 2].max() - P.apply_pose(
        asm.poses[0], asm.parts[0].vertices)[:, 2].max()
    assert 0.02 < lifted < 0.05  # the right foot: within this floor capture, beyond the default
    assert not refine_poses(asm, tilted, asm.order, RefineConfig(floor_capture=0.02, square_deg=0)).refined


def test_a_frame_tilted_a_few_degrees_is_squared():
    asm = _frame()
    tilted = _tilted(asm)
    r = refine_poses(asm, tilted, asm.order)
    assert r.refined and _judged(asm, r.poses).plausible
    # Square again: the ground truth's rotations, the tilt undone.
    assert np.degrees(P.rotation_angle(r.poses[:, 3:], asm.poses[:, 3:])).max() < 0.5
    assert not refine_poses(asm, tilted, asm.order, RefineConfig(square_deg=3)).refined


def test_a_plausible_assembly_is_left_as_it_is():
    asm = box_table()
    r = refine_poses(asm, asm.poses, asm.order)
    assert r.before.plausible and r.after.plausible and not r.refined
    assert np.array_equal(r.poses, asm.poses) and r.translation.max() == 0.0


def test_a_joint_deep_overlap_is_kept_only_where_parts_may_overlap_at_joints():
    # 0.012 deep: within the judge's joint allowance (0.02), beyond its interpenetration depth.
    asm = _block_and_cube()
    sunk = _moved(asm.poses, 1, -0.012)
    asm.metadata["source"] = "parts-tree"  # a real product's meshes may overlap at a joint
    kept = refine_poses(asm, sunk, asm.order)
    assert kept.before.interpenetrating_pairs == [[0, 1]] and not kept.before.new_interpenetrating_pairs
    asm.metadata["source"] = "procedural"  # the generator's parts touch: no joint to keep
    assert asm.parts_touch
    r = refine_poses(asm, sunk, asm.order)
    assert r.before.new_interpenetrating_pairs == [[0, 1]] and not r.before.plausible
    assert r.refined and r.after.plausible and r.after.interpenetrating_pairs == []
    assert r.poses[1, 2] - sunk[1, 2] > 0.008
    none = RefineConfig(touching_joint_depth=None)  # the allowance for every assembly
    assert refine_poses(asm, sunk, asm.order, none).before.new_interpenetrating_pairs == []


def test_moves_stay_within_the_bounds():
    asm = _block_and_cube()
    cfg = RefineConfig(max_translation=0.01, max_rotation_deg=2.0,
                       wide_translation=0.02, wide_rotation_deg=3.0)
    deep = _moved(asm.poses, 1, -0.05)  # 5 cm deep: more than a part may move, even in the wider try
    r = refine_poses(asm, deep, asm.order, cfg)
    assert r.translation.max() <= 0.02 + 1e-9 and r.rotation_deg.max() <= 3.0 + 1e-6


def test_a_floating_assembly_keeps_its_height():
    """The judge lowers an assembly floating as a whole onto the floor; the refinement does too
    while it works, and gives it back its height: only the parts' relative poses change."""
    asm = _block_and_cube()
    raised = _moved(asm.poses, 1, -0.02)
    raised[:, 2] += 0.05  # all 5 cm above the floor, the cube 2 cm into the block
    r = refine_poses(asm, raised, asm.order)
    assert r.refined and r.after.plausible
    assert r.poses[0, 2] == pytest.approx(raised[0, 2], abs=2e-3)  # the block stays where it was
    assert r.poses[1, 2] - r.poses[0, 2] > raised[1, 2] - raised[0, 2] + 0.015  # the cube came out


def test_thinned_samples_stand_for_the_whole_surface():
    surface = assembly_surfaces(box_table())[0]
    thin = thinned(surface, 2 * 0.008)
    assert len(thin.points) < 0.4 * len(surface.points) and thin.key == surface.key
    assert thin.areas.sum() == pytest.approx(surface.area)
    n_vertices = int(np.count_nonzero(surface.areas == 0))
    np.testing.assert_array_equal(thin.points[:n_vertices], surface.points[:n_vertices])  # corners kept
    assert np.allclose(np.linalg.norm(thin.normals, axis=1), 1.0)
    assert thinned(surface, 0.001) is surface  # denser than the judge's: as it is


def test_candidates_rank_plausible_and_clear_first_then_the_fewer_overlaps():
    clear = Verdict(plausible=True)
    joint = Verdict(plausible=True, interpenetrating_pairs=[[0, 1]])
    two = Verdict(plausible=True, interpenetrating_pairs=[[0, 1], [1, 2]])
    bad = Verdict(plausible=False)
    assert candidate_rank(clear) > candidate_rank(joint) > candidate_rank(two) > candidate_rank(bad)
    assert keep_refinement(two, joint) and not keep_refinement(joint, two) and not keep_refinement(clear, bad)


def test_a_refinement_that_only_takes_the_overlaps_out_is_kept():
    overlapping = Verdict(plausible=False, interpenetrating_pairs=[[0, 1]])
    clear = Verdict(plausible=False)  # e.g. still not connected
    assert keep_refinement(overlapping, clear)
    assert not keep_refinement(clear, clear)  # no better: left as it is
    assert not keep_refinement(overlapping, Verdict(plausible=False, interpenetrating_pairs=[[0, 2]]))


def test_a_part_move_counts_the_turn_at_the_farthest_point():
    surfaces = assembly_surfaces(box_table())
    poses = np.tile(P.IDENTITY_POSE, (len(surfaces), 1))
    moved = poses.copy()
    moved[0, :3] += [0.01, 0.0, 0.0]
    moved[1, 3:] = P.axis_angle_to_quat(np.radians([0.0, 0.0, 2.0]))
    reaches = np.array([reach(s) for s in surfaces])
    moves = part_moves(reaches, moved, poses)
    assert moves[0] == pytest.approx(0.01) and moves[1] == pytest.approx(reach(surfaces[1]) * np.radians(2.0))
    np.testing.assert_array_equal(part_moves(reaches, poses, poses), 0.0)


def test_an_overlap_deeper_than_the_bounds_is_taken_out_within_the_wider_ones():
    asm = _block_and_cube()
    sunk = _moved(asm.poses, 1, -0.05)  # deeper than max_translation: 0.04 up leaves 0.01 in
    narrow = refine_poses(asm, sunk, asm.order, RefineConfig(wide_translation=0.04, wide_rotation_deg=6.0))
    assert narrow.after.interpenetrating_pairs
    r = refine_poses(asm, sunk, asm.order)
    assert r.refined and r.after.plausible and not r.after.interpenetrating_pairs
    assert 0.04 < r.translation.max() <= RefineConfig().wide_translation + 1e-9


def test_relax_puts_back_the_moves_the_verdict_does_not_need():
    asm = _block_and_cube()
    surfaces, judge = assembly_surfaces(asm), Judge(STATIC)
    reaches = np.array([reach(s) for s in surfaces])
    prediction = asm.poses.copy()
    prediction[1, 0] += 0.03  # the cube 3 cm aside on the block: plausible and clear
    refined = asm.poses.copy()  # a refinement that moved it back to the middle for nothing
    poses, verdict = relax(surfaces, refined, prediction, judge.judge_parts(surfaces, refined),
                           judge, reaches, RefineConfig(relax_move=1e-3))
    assert np.allclose(poses, prediction) and verdict.plausible and not verdict.interpenetrating_pairs
    sunk = _moved(asm.poses, 1, -0.02)  # the prediction overlaps: the refinement took it out
    lifted = asm.poses.copy()
    lifted_verdict, statics, weighed = judge.judge_parts(surfaces, lifted), judge._statics, []
    judge._statics = lambda *args: weighed.append(args) or statics(*args)
    poses, verdict = relax(surfaces, lifted, sunk, lifted_verdict, judge, reaches,
                           RefineConfig(relax_move=1e-3))
    assert not verdict.interpenetrating_pairs and verdict.plausible
    assert len(weighed) <= 1  # all and half the way back overlap: ruled out before the statics
    assert poses[1, 2] - sunk[1, 2] >= 0.015 - 1e-9  # a quarter of the way back at most: still clear
    assert np.array_equal(poses[0], lifted[0])


def test_relax_goes_over_the_parts_again_when_one_put_back_makes_room():
    block, cube = ((0.6, 0.5, 0.4), (0, 0, 0.2)), (0.15, 0.15, 0.15)
    asm = boxes_assembly("block_two_cubes", "storage", [[block], [(cube, (-0.08, 0, 0.475))],
                                                        [(cube, (0.08, 0, 0.475))]], ["block", "a", "b"])
    surfaces, judge = assembly_surfaces(asm), Judge(STATIC)
    reaches = np.array([reach(s) for s in surfaces])
    prediction = asm.poses.copy()
    prediction[1:, 0] += [0.035, 0.03]  # both cubes slid the same way: plausible and clear
    refined = asm.poses.copy()  # a refinement that slid them back for nothing
    verdict = judge.judge_parts(surfaces, refined)
    once, _ = relax(surfaces, refined, prediction, verdict, judge, reaches,
                    RefineConfig(relax_move=1e-3, relax_passes=1))
    assert not np.allclose(once[1], prediction[1])  # cube b, not yet back, stood in a's way
    poses, verdict = relax(surfaces, refined, prediction, verdict, judge, reaches,
                           RefineConfig(relax_move=1e-3))
    assert np.allclose(poses, prediction) and verdict.plausible and not verdict.interpenetrating_pairs


def test_relax_puts_back_a_turn_the_verdict_does_not_need_when_the_slide_is_needed():
    asm = _block_and_cube()
    surfaces, judge = assembly_surfaces(asm), Judge(STATIC)
    reaches = np.array([reach(s) for s in surfaces])
    prediction = _moved(asm.poses, 1, -0.02)  # sunk into the block and turned 10 degrees about z
    prediction[1, 3:] = P.quat_multiply(P.axis_angle_to_quat(np.radians([0.0, 0.0, 10.0])), asm.poses[1, 3:])
    lifted = asm.poses.copy()  # a refinement that took it out and squared it
    poses, verdict = relax(surfaces, lifted, prediction, judge.judge_parts(surfaces, lifted), judge, reaches,
                           RefineConfig(relax_move=1e-3))
    assert verdict.plausible and not verdict.interpenetrating_pairs
    np.testing.assert_array_equal(poses[1, :3], lifted[1, :3])  # the slide stays
    assert P.rotation_angle(poses[1:2, 3:], prediction[1:2, 3:])[0] < 1e-6  # the turn went back


def _noisy_procedural() -> list[tuple]:
    rng = np.random.default_rng(7)
    out = []
    for category, seed in (("table", 11), ("chair", 12), ("storage", 13)):
        asm = procedural.generate(category, seed)
        out.append((asm, noisy_poses(asm, 0.01, rng)))
    return out


@functools.cache
def _refined_fixed_set(rounds: int) -> tuple:
    """The refinements of :func:`_noisy_procedural` (shared by the tests that read them)."""
    cfg = RefineConfig(rounds=rounds)
    return tuple(refine_poses(asm, poses, asm.order, cfg) for asm, poses in _noisy_procedural())


def test_pa_and_sr_are_never_worse_on_a_fixed_set():
    """Noisy ground truth (sigma 0.01) of a few procedural assemblies: the ground truth only
    measures the result."""
    plausible_before = plausible_after = 0
    for (asm, poses), r in zip(_noisy_procedural(), _refined_fixed_set(RefineConfig().rounds), strict=True):
        before, after = assembly_metrics(asm, poses), assembly_metrics(asm, r.poses)
        assert after["pa"] >= before["pa"] and after["sr"] >= before["sr"], asm.id
        assert after["scd"] <= 1.25 * before["scd"] + 1e-6, asm.id
        plausible_before += _judged(asm, poses).plausible
        plausible_after += _judged(asm, r.poses).plausible
    assert plausible_after > plausible_before


def test_more_rounds_never_rank_worse():
    """The rounds go on from where the last stopped, and the first round's candidates stand
    unless a later one is plausible and clear: the kept refinement ranks no worse."""
    assert RefineConfig().rounds > 1
    for (asm, _), one, more in zip(_noisy_procedural(), _refined_fixed_set(1),
                                   _refined_fixed_set(RefineConfig().rounds), strict=True):
        assert candidate_rank(more.after) >= candidate_rank(one.after), asm.id


def test_refinement_is_deterministic():
    asm, poses = _noisy_procedural()[0]
    first = _refined_fixed_set(RefineConfig().rounds)[0]  # refined in a test above, or now
    second = refine_poses(asm, poses.copy(), list(asm.order))
    assert np.array_equal(first.poses, second.poses)
    assert first.summary() | {"seconds": 0} == second.summary() | {"seconds": 0}


def test_refined_poses_are_unit_quaternions_and_the_input_is_untouched():
    asm, poses = _noisy_procedural()[1]
    kept = poses.copy()
    r = refine_poses(asm, poses, None)  # no predicted order: bottom to top
    assert np.array_equal(poses, kept)
    assert r.poses.shape == poses.shape and np.allclose(np.linalg.norm(r.poses[:, 3:], axis=1), 1.0)
    assert P.validate_poses(r.poses, asm.n_parts) is None


def test_bad_input_is_refused():
    asm = _block_and_cube()
    with pytest.raises(ValueError, match="permutation"):
        refine_poses(asm, asm.poses, [0, 0])
    with pytest.raises(ValueError):
        refine_poses(asm, asm.poses[:1], [0])
    with pytest.raises(ValueError, match="clearance"):
        RefineConfig(hold=0.01)
    with pytest.raises(ValueError, match="rounds"):
        RefineConfig(rounds=0)
    with pytest.raises(ValueError, match="touching_joint_depth"):
        RefineConfig(touching_joint_depth=-0.01)


def test_a_forgiven_overlap_is_taken_out_by_the_least_move():
    """Judged alone, a pair within the joint allowance is forgiven, but the ground truth may
    not have that joint: the last step takes it out, moving the smaller part as little as it
    can, and keeps the parts in contact."""
    from assembly_sim.refine.clearing import clear

    cfg = RefineConfig()
    judge = Judge(cfg.physics)  # judged alone, the joint allowance applies
    asm = _block_and_cube()
    surfaces = assembly_surfaces(asm)
    sunk = _moved(asm.poses, 1, -0.012)  # resting on the block, 1.2 cm into it
    v = judge.judge_parts(surfaces, sunk)
    assert v.plausible and v.interpenetrating_pairs == [[0, 1]]
    poses, after = clear(surfaces, sunk, sunk, v, judge, cfg)
    assert after.plausible and after.interpenetrating_pairs == []
    assert 0.006 < poses[1, 2] - sunk[1, 2] <= 0.012 and np.array_equal(poses[0], sunk[0])
    short = clear(surfaces, sunk, sunk, v, judge, RefineConfig(clear_move=0.004))  # 0.007 needed
    assert short[0] is sunk and short[1] is v
    # Off the floor, held only by its joint in the block's side: out, and still held.
    block, cube = ((0.5, 0.5, 0.4), (0, 0, 0.2)), ((0.2, 0.2, 0.2), (0.35, 0, 0.2))
    side = boxes_assembly("block_side_cube", "storage", [[block], [cube]], ["block", "cube"])
    surfaces = assembly_surfaces(side)
    hung = side.poses.copy()
    hung[1, 0] -= 0.012
    v = judge.judge_parts(surfaces, hung)
    assert v.plausible and v.interpenetrating_pairs == [[0, 1]] and 1 not in v.ground_parts
    poses, after = clear(surfaces, hung, hung, v, judge, cfg)
    assert after.plausible and after.interpenetrating_pairs == [] and after.connected
    assert 0.006 < poses[1, 0] - hung[1, 0] <= 0.012
    with pytest.raises(ValueError, match="clear_move"):
        RefineConfig(clear_move=-1)
