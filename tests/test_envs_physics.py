"""The envs' physics: the project's judge on the placed parts, beside the ground truth of their slots."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import trimesh

import envs
from assembly_sim import build_assembly
from assembly_sim.physics.verdict import RECORD_KEYS, Verdict
from envs.action import pose_to_action
from envs.placement_physics import PlacementPhysics
from tests.common import box_stack


def _place_all(asm, poses, order=None, **kw):
    """Infos of an episode of the order env placing ``asm``'s parts at ``poses`` in ``order``."""
    env = gym.make(envs.ORDER_CHOSEN_ID, assemblies=[asm], image_size=40, n_points=32, max_parts=4, **kw)
    env.reset(seed=0)
    infos = []
    for part in order or asm.order:
        scores = -np.ones(4, np.float32)
        scores[part] = 1.0
        infos.append(env.step(np.concatenate([pose_to_action(poses[part]), scores]))[-1])
    env.close()
    return infos


def test_step_info_carries_every_record_field_of_the_verdict():
    asm = box_stack(2)
    info = _place_all(asm, asm.poses)[-1]
    assert {f"physics_{k}" for k in RECORD_KEYS} <= set(info)
    assert info["physics_plausible"] and info["physics_jointed_stable"] and info["physics_welded_stable"]
    assert info["physics_free_stable"] is None and "new_displaced_parts" not in info  # free not run
    assert info["physics_interpenetrating_pairs"] == [] and not info["new_unstable"]


def test_a_part_placed_3_cm_into_another_is_a_new_interpenetration_and_penalised():
    asm = box_stack(2)
    bottom, top = asm.order
    poses = asm.poses.copy()
    poses[top, 2] -= 0.03
    info = _place_all(asm, poses)[-1]
    assert info["interpenetrating_parts"] == [bottom] and info["new_interpenetrations"] == 1
    assert info["physics_new_interpenetrating_pairs"] == [sorted((bottom, top))]
    assert info["penetration_depth"] == pytest.approx(0.03, abs=0.004)
    assert info["reward_penetration"] == -0.5
    assert not info["physics_plausible"]


def test_a_hovering_part_is_unsupported_and_unstable():
    asm = box_stack(2)
    bottom, top = asm.order
    poses = asm.poses.copy()
    poses[top, 2] += 0.1
    first, second = _place_all(asm, poses)
    assert not first["new_unstable"] and first["reward_stability"] == 0.0
    assert second["physics_unsupported_parts"] == [top] and second["new_unsupported_parts"] == [top]
    assert not second["physics_connected"] and not second["physics_jointed_stable"]
    assert second["new_unstable"] and second["reward_stability"] == -1.0
    assert second["new_interpenetrations"] == 0 and second["reward_penetration"] == 0.0


def _overlapping_stack():
    """Three equal cubes stacked, each sunk 8 mm (about 12 mm once normalised) into the one below:
    the product's own joints, which the ground truth's verdict reports as interpenetrating."""
    meshes = []
    for k in range(3):
        m = trimesh.creation.box((0.2, 0.2, 0.2))
        m.apply_translation((0, 0, 0.1 + k * 0.192))
        meshes.append((m.vertices, m.faces))
    return build_assembly("sunk3", "storage", meshes, ["box"] * 3, share_geometry=[0] * 3)


def test_the_ground_truths_own_overlaps_are_no_new_interpenetration_whichever_part_fills_the_slot():
    asm = _overlapping_stack()
    bottom, middle, top = sorted(range(3), key=lambda i: asm.poses[i, 2])
    infos = _place_all(asm, asm.poses, order=[bottom, middle, top])
    assert infos[-1]["physics_interpenetrating_pairs"], "the ground truth overlaps (else this proves nothing)"
    assert all(i["new_interpenetrations"] == 0 and i["reward_penetration"] == 0.0 for i in infos)
    # Equivalent parts swapped: each claims the slot it is put in, and the slots' overlaps,
    # passed to the judge in the parts' own indices, still explain theirs.
    swapped = asm.poses[[top, bottom, middle]]  # part bottom in top's slot, and so on
    poses = np.empty_like(asm.poses)
    poses[[bottom, middle, top]] = swapped
    infos = _place_all(asm, poses, order=[middle, top, bottom])
    assert [i["matched_part"] for i in infos] == [bottom, middle, top]
    assert infos[-1]["interpenetrating_parts"] and all(i["new_interpenetrations"] == 0 for i in infos)
    # Sunk deeper than its slot by more than the tolerance: new.
    poses[bottom, 2] -= 0.02
    assert _place_all(asm, poses, order=[middle, top, bottom])[-1]["new_interpenetrations"] >= 1


def test_what_the_slots_ground_truth_does_itself_is_not_new():
    """A manual's order can leave a partial ground truth unsupported: the same is no fault."""
    same = PlacementPhysics(1, {0: 2, 1: 0}, Verdict(jointed_stable=False, unsupported_parts=[1]),
                            Verdict(jointed_stable=False, unsupported_parts=[0]))
    assert not same.new_unstable and same.new_unsupported == []
    worse = PlacementPhysics(1, {0: 2, 1: 0}, Verdict(jointed_stable=False, unsupported_parts=[0]),
                             Verdict(jointed_stable=True, unsupported_parts=[]))
    assert worse.new_unstable and worse.new_unsupported == [0]
    # Without the jointed mode the welded one decides; with no stability mode nothing does.
    assert PlacementPhysics(0, {0: 0}, Verdict(welded_stable=False), Verdict(welded_stable=True)).new_unstable
    assert not PlacementPhysics(0, {0: 0}, Verdict(), Verdict()).new_unstable


def test_free_mode_settles_the_placed_parts_and_reports_new_displacements():
    asm = box_stack(2)
    bottom, top = asm.order
    kw = dict(physics_modes=("jointed", "welded", "free"), settle_seconds=0.5)
    info = _place_all(asm, asm.poses, **kw)[-1]
    assert info["physics_free_stable"] and info["new_displaced_parts"] == []
    poses = asm.poses.copy()
    poses[top, 2] += 0.1
    info = _place_all(asm, poses, **kw)[-1]
    assert info["physics_free_stable"] is False and info["new_displaced_parts"] == [top]
    # (the judge may stop settling at the first displaced part: the figures are lower bounds)
    assert info["physics_displaced_parts"] == [top] and info["physics_max_displacement"] > 0.02


def test_physics_arguments_are_checked_and_the_old_ids_are_deprecated():
    with pytest.raises(ValueError, match="unknown physics modes"):
        gym.make(envs.ORDER_GIVEN_ID, assemblies=[box_stack(2)], physics_modes=("jointed", "wobbly"))
    with pytest.raises(ValueError, match="sequence of mode names"):
        gym.make(envs.ORDER_GIVEN_ID, assemblies=[box_stack(2)], physics_modes="jointed")
    env = gym.make(envs.ORDER_GIVEN_ID, assemblies=[box_stack(2)], physics_modes=["welded"],
                   settle_seconds=1.0)
    config = env.unwrapped.physics_config
    assert config.modes == ("welded",) and config.settle_seconds == 1.0
    for old in ("assembly_sim/ManualAssembly-v0", "assembly_sim/ManualAssemblyOrder-v0"):
        with pytest.raises(gym.error.DeprecatedEnv, match="-v1"), pytest.warns(DeprecationWarning):
            gym.make(old)
