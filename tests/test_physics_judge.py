"""The physics judge: known-answer scenes, the record contract, real-furniture behaviour.

Scenes are posed directly in the judge's frame (no normalisation), so their distances are the
judge's: the thresholds are 0.005 (depth, contact) and 0.02 (joint allowance).
"""

import json

import numpy as np
import pytest
import trimesh

from assembly_sim.datasets import procedural
from assembly_sim.physics.collision import HullCache, convex_hull_of
from assembly_sim.physics.config import PhysicsConfig
from assembly_sim.physics.judge import Judge, judge_assembly
from assembly_sim.physics.scene import PhysicsScene
from assembly_sim.physics.surface import part_surface
from assembly_sim.physics.verdict import RECORD_KEYS, Verdict
from tests.common import box_table
from tests.physics_scenes import pose


@pytest.fixture
def judge(tmp_path):
    cache = HullCache(tmp_path / "hulls")
    j = Judge(PhysicsConfig(), cache, PhysicsScene(cache.obj_dir))
    yield j
    j._scene.close()


def _box(x, y, z):
    return trimesh.creation.box((x, y, z))


def _judge_meshes(judge, meshes, poses, reference=None, own_reference=False) -> Verdict:
    surfaces = [part_surface(m.vertices, m.faces) for m in meshes]
    hulls = [[convex_hull_of(m.vertices)] for m in meshes]
    return judge.judge_parts(surfaces, np.stack(poses), hulls, reference=reference,
                             own_reference=own_reference)


SEAT = _box(0.5, 0.5, 0.4)  # a block seat standing on the floor, top at z = 0.4


def test_flush_face_contact_is_plausible(judge):
    v = _judge_meshes(judge, [SEAT, _box(0.2, 0.2, 0.2)], [pose((0, 0, 0.2)), pose((0, 0, 0.5))])
    assert v.plausible and v.connected and v.rooted and v.jointed_stable
    assert v.interpenetrating_pairs == [] and v.max_penetration_depth < 1e-9
    assert v.welded_stable and v.free_stable
    assert v.face_contacts and v.face_contacts[0][:2] == [0, 1]
    assert v.face_contacts[0][2] == pytest.approx(0.04, rel=0.35)  # the 0.2 x 0.2 face


def test_part_hovering_1_5_cm_is_not_plausible(judge):
    v = _judge_meshes(judge, [SEAT, _box(0.2, 0.2, 0.2)], [pose((0, 0, 0.2)), pose((0, 0, 0.515))])
    assert not v.plausible
    assert not v.connected and v.unrooted_parts == [1]
    assert v.jointed_stable is False and v.unsupported_parts == [1]


def test_plank_touching_the_seat_along_an_edge_breaks_in_the_jointed_mode(judge):
    plank = _box(0.4, 0.02, 0.3)
    # Tilted 30 degrees about x, resting on the seat top with one bottom edge only.
    tilt = np.radians(30.0)
    lowest = 0.5 * (0.02 * np.sin(tilt) + 0.3 * np.cos(tilt))
    v = _judge_meshes(judge, [SEAT, plank], [pose((0, 0, 0.2)), pose((0, 0.1, 0.4 + lowest), (tilt, 0, 0))])
    assert v.connected and v.rooted  # it touches ...
    assert v.face_contacts == []  # ... but joins no face
    assert v.jointed_stable is False and not v.plausible
    # The same plank standing upright on its narrow face is a joint, and holds.
    upright = _judge_meshes(judge, [SEAT, plank], [pose((0, 0, 0.2)), pose((0, 0.1, 0.55))])
    assert upright.jointed_stable and upright.plausible


def test_3_cm_overlap_is_interpenetrating_and_not_welded_through(judge):
    v = _judge_meshes(judge, [SEAT, _box(0.2, 0.2, 0.2)], [pose((0, 0, 0.2)), pose((0, 0, 0.47))])
    assert v.interpenetrating_pairs == [[0, 1]] and v.new_interpenetrating_pairs == [[0, 1]]
    assert v.max_penetration_depth == pytest.approx(0.03, abs=2e-3)
    assert v.max_overlap_fraction == pytest.approx(0.15, rel=0.05)  # 0.2 x 0.2 x 0.03 of the cube
    assert not v.plausible
    assert [0, 1] not in [c[:2] for c in v.face_contacts]  # an overlap is not a joint ...
    assert sorted(v.welded_components) == [[0], [1]]  # ... nor welded


def test_dowel_in_its_hole_is_not_a_new_interpenetration(judge):
    board = _box(0.6, 0.3, 0.04)
    dowel = trimesh.creation.cylinder(0.01, 0.06)  # reaches 0.01 into the board above it
    post = _box(0.1, 0.1, 0.4)
    meshes = [post, board, dowel]
    gt = [pose((0, 0, 0.2)), pose((0, 0, 0.42)), pose((0.2, 0, 0.46))]
    truth = _judge_meshes(judge, meshes, gt, own_reference=True)
    assert truth.interpenetrating_pairs == [[1, 2]]  # reported ...
    assert truth.new_interpenetrating_pairs == []  # ... as the product's own joint
    depth, _ = truth.overlap_of(1, 2)
    assert depth == pytest.approx(0.01, abs=1.5e-3)
    same = _judge_meshes(judge, meshes, gt, reference=truth)
    assert same.new_interpenetrating_pairs == [] and same.plausible == truth.plausible
    deeper = list(gt)
    deeper[2] = pose((0.2, 0, 0.45))  # 1 cm deeper than the ground truth's own pair
    assert _judge_meshes(judge, meshes, deeper, reference=truth).new_interpenetrating_pairs == [[1, 2]]
    # Judged alone (no ground truth), the 1 cm overlap is within the joint allowance.
    assert _judge_meshes(judge, meshes, gt).new_interpenetrating_pairs == []


def test_closed_mesh_overlap_matches_manifold3d(judge):
    ring = trimesh.creation.annulus(r_min=0.1, r_max=0.2, height=0.1)
    block = _box(0.3, 0.1, 0.1)
    poses = [pose((0, 0, 0.05)), pose((0.1, 0.02, 0.08), (0.0, 0.3, 0.2))]
    v = _judge_meshes(judge, [ring, block], poses)
    moved = [m.copy() for m in (ring, block)]
    from assembly_sim import pose as P

    lowered = np.array(v.start_poses)
    for m, p in zip(moved, lowered, strict=True):
        m.apply_transform(P.pose_to_matrix(p))
    expected = trimesh.boolean.intersection(moved, engine="manifold").volume / min(ring.volume, block.volume)
    assert part_surface(ring.vertices, ring.faces).closed
    assert v.max_overlap_fraction == pytest.approx(expected, rel=1e-3)


def test_open_and_double_sided_meshes_are_repaired():
    box = _box(0.2, 0.3, 0.4)
    doubled_v = np.concatenate([box.vertices, box.vertices])
    doubled_f = np.concatenate([box.faces, box.faces[:, ::-1] + len(box.vertices)])
    s = part_surface(doubled_v, doubled_f)  # every face twice, once per side: winding numbers cancel
    assert s.closed and s.volume == pytest.approx(0.024, rel=1e-6)
    assert s.inside(np.array([[0.0, 0.0, 0.0]]))[0] and not s.inside(np.array([[0.0, 0.0, 0.3]]))[0]
    top = box.faces[np.argmax(box.triangles_center[:, 2])]
    keep = np.array([not np.array_equal(f, top) for f in box.faces])
    opened = part_surface(box.vertices, box.faces[keep])  # one triangle of the top missing
    assert not opened.closed
    assert opened.volume == pytest.approx(0.024, rel=0.25)
    assert opened.inside(np.array([[0.0, 0.0, -0.1]]))[0]


def test_record_contract(judge):
    v = judge(box_table())
    rec = v.record()
    assert tuple(rec) == RECORD_KEYS
    json.dumps(rec, allow_nan=False)
    json.dumps(v.details(), allow_nan=False)
    assert rec["plausible"] and rec["welded_stable"] and rec["interpenetrating_pairs"] == []
    assert len(v.final_poses_free) == 5 and v.welded_components == [[0, 1, 2, 3, 4]]


def test_modes_can_be_left_out(tmp_path):
    v = judge_assembly(box_table(), config=PhysicsConfig(modes=("jointed",)), cache=HullCache(tmp_path))
    assert v.plausible and v.welded_stable is None and v.free_stable is None and v.max_displacement is None
    with pytest.raises(ValueError, match="unknown physics modes"):
        PhysicsConfig(modes=("jointed", "glued"))


@pytest.mark.parametrize("category,seed", [("chair", 1), ("chair", 4), ("table", 0), ("storage", 0)])
def test_procedural_ground_truth_is_plausible_and_noise_is_caught(judge, category, seed):
    from assembly_sim.evaluation.predictions import noisy_poses

    asm = procedural.generate(category, seed)
    truth = judge(asm)
    assert truth.plausible, truth.record()
    noisy = judge(asm, noisy_poses(asm, 0.01, np.random.default_rng(seed)), reference=truth)
    assert not noisy.plausible


def test_verdict_is_deterministic(judge):
    asm = procedural.generate("storage", 3)
    a, b = judge(asm).record(), judge(asm).record()
    assert a == b


def test_a_screen_stops_the_judge_before_the_statics_or_changes_nothing(judge, monkeypatch):
    meshes = [SEAT, _box(0.2, 0.2, 0.2)]
    surfaces = [part_surface(m.vertices, m.faces) for m in meshes]
    overlapping = np.stack([pose((0, 0, 0.2)), pose((0, 0, 0.48))])  # 2 cm into the seat
    config = PhysicsConfig(modes=("jointed",))
    full = Judge(config).judge_parts(surfaces, overlapping)
    seen = []
    passed = Judge(config).judge_parts(surfaces, overlapping, screen=lambda v: seen.append(v) or True)
    assert passed.record() == full.record() and seen[0].interpenetrating_pairs == [[0, 1]]

    def no_statics(*args):
        raise AssertionError("the statics ran after the screen said no")

    stopped = Judge(config)
    monkeypatch.setattr(stopped, "_statics", no_statics)
    assert stopped.judge_parts(surfaces, overlapping, screen=lambda v: not v.interpenetrating_pairs) is None


def test_a_pair_cache_gives_the_same_verdicts_and_measures_only_the_pairs_that_moved(monkeypatch):
    from assembly_sim.physics import surface_query as sq
    from assembly_sim.physics.judge import assembly_surfaces

    asm = procedural.generate("storage", 3)
    surfaces, judge = assembly_surfaces(asm), Judge(PhysicsConfig(modes=("jointed",)))
    moved = asm.poses.copy()
    moved[1, 0] += 0.003
    measured, measure = [], sq._pairs_geometry
    monkeypatch.setattr(sq, "_pairs_geometry",
                        lambda s, f, pairs, *a: measured.append(pairs) or measure(s, f, pairs, *a))
    cache = sq.PairCache()
    for poses in (asm.poses, moved, asm.poses):
        cached = judge.judge_parts(surfaces, poses, cache=cache)
        assert cached.record() == judge.judge_parts(surfaces, poses).record()
    cached = measured[0::2]
    assert cached[1] and all(1 in pair for pair in cached[1])  # only the pairs of the part that moved
    assert len(cached[1]) < len(cached[0]) and cached[2] == cached[1]  # and back: those again
