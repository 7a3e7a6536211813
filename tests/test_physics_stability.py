import pickle

import numpy as np
import pybullet as pb
import pytest

from assembly_sim.physics import scene as scene_module
from assembly_sim.physics.collision import HullCache
from assembly_sim.physics.scene import PhysicsScene, group_inertia
from assembly_sim.physics.shape import part_shapes
from assembly_sim.physics.stability import lower_to_ground, settle
from tests.common import box_stack, box_table
from tests.physics_scenes import box_hulls, pose


@pytest.fixture
def scene(tmp_path):
    s = PhysicsScene(tmp_path / "obj")
    yield s
    s.close()


@pytest.mark.parametrize("mode", ["free", "welded"])
def test_box_at_rest_stays_and_does_not_float(scene, mode):
    cube = box_hulls(0.2, 0.2, 0.2)
    res = settle([cube], pose((0, 0, 0.1))[None], mode=mode, scene=scene)
    assert res.stable and not res.exploded
    assert res.displacement[0] < 1e-3 and res.rotation_deg[0] < 0.1
    # The small collision margin: the box neither sinks nor hovers by more than 0.2 mm.
    assert abs(res.final_poses[0, 2] - 0.1) < 2e-4
    assert res.steps < 240  # early stop once at rest


@pytest.mark.parametrize("mode", ["free", "welded"])
def test_stack_stays_at_its_height(scene, mode):
    asm = box_stack(3)
    hulls = HullCache(scene.obj_dir.parent).assembly_hulls(asm)
    res = settle(hulls, asm.poses, mode=mode, scene=scene)
    assert res.stable
    assert np.abs(res.final_poses[:, 2] - asm.poses[:, 2]).max() < 5e-4
    assert len(res.groups) == (1 if mode == "welded" else 3)


def test_tilted_plank_tips_over(scene):
    plank = box_hulls(0.02, 0.2, 1.0)
    start = pose((0, 0, 0.5), (0, np.radians(2.0), 0))[None]
    res = settle([plank], start, mode="free", scene=scene, lower=True)
    assert not res.stable and res.displaced_parts == [0]
    assert res.rotation_deg[0] > 45.0
    upright = settle([plank], pose((0, 0, 0.5))[None], mode="free", scene=scene)
    assert upright.stable


def test_unbalanced_part_falls_unless_welded(scene):
    # A small bar stuck to the side of a cube, not touching the floor: it falls when free and
    # is held when welded (the union's centre of mass stays over the cube's footprint).
    cube, bar = box_hulls(0.2, 0.2, 0.2), box_hulls(0.2, 0.05, 0.05)
    poses = np.stack([pose((0, 0, 0.1)), pose((0.2, 0, 0.15))])
    free = settle([cube, bar], poses, mode="free", scene=scene)
    welded = settle([cube, bar], poses, mode="welded", scene=scene)
    assert 1 in free.displaced_parts and not free.stable
    assert welded.stable and welded.groups == [[0, 1]]
    unwelded = settle([cube, bar], poses, mode="welded", weld_pairs=[], scene=scene)
    assert not unwelded.stable


def test_floating_part_falls(scene):
    cube = box_hulls(0.2, 0.2, 0.2)
    res = settle([cube], pose((0, 0, 0.4))[None], mode="free", scene=scene)
    assert not res.stable and res.displacement[0] == pytest.approx(0.3, abs=2e-3)
    lowered = settle([cube], pose((0, 0, 0.4))[None], mode="free", scene=scene, lower=True)
    assert lowered.stable and lowered.start_poses[0, 2] == pytest.approx(0.1)


def test_indices_leave_other_parts_out(scene):
    cube = box_hulls(0.2, 0.2, 0.2)
    poses = np.stack([pose((0, 0, 0.1)), pose((0, 0, 0.3))])
    res = settle([cube, cube], poses, mode="free", indices=[1], scene=scene)
    assert res.displaced_parts == [1]  # part 1 falls: part 0 is not in the world
    assert np.array_equal(res.final_poses[0], poses[0]) and res.displacement[0] == 0.0


def test_deterministic(scene, tmp_path):
    cube = box_hulls(0.2, 0.2, 0.2)
    poses = np.stack([pose((0, 0, 0.1)), pose((0.08, 0.03, 0.29), (0.1, 0.2, 0.3))])  # overlapping
    a = settle([cube, cube], poses, mode="free", scene=scene)
    b = settle([cube, cube], poses, mode="free", scene=scene)
    c = settle([cube, cube], poses, mode="free", scene=PhysicsScene(tmp_path / "other"))
    assert np.array_equal(a.final_poses, b.final_poses) and np.array_equal(a.final_poses, c.final_poses)
    assert a.steps == b.steps == c.steps


def test_blow_up_is_a_result(scene):
    cube = box_hulls(0.2, 0.2, 0.2)
    res = settle([cube], pose((0, 0, -0.5))[None], mode="free", scene=scene)  # starts under the floor
    assert res.exploded and not res.stable
    assert np.all(np.isfinite(res.final_poses)) and np.all(np.isfinite(res.displacement))


def test_ground_truth_tables_are_stable(scene):
    cache = HullCache(scene.obj_dir.parent)
    for leg in ("box", "cylinder"):
        asm = box_table(leg=leg)
        hulls = cache.assembly_hulls(asm)
        welded = settle(hulls, asm.poses, mode="welded", scene=scene)
        free = settle(hulls, asm.poses, mode="free", scene=scene)
        assert welded.stable and welded.groups == [[0, 1, 2, 3, 4]], leg
        assert free.stable, (leg, free.displacement, free.rotation_deg)


def test_scene_pickles_and_reconnects(scene):
    cube = box_hulls(0.2, 0.2, 0.2)
    assert scene.client >= 0  # connected here
    clone = pickle.loads(pickle.dumps(scene))
    assert clone.obj_dir == scene.obj_dir and clone._client is None
    res = settle([cube], pose((0, 0, 0.1))[None], mode="free", scene=clone)
    assert res.stable and clone._client is not None
    clone.close()


def test_group_inertia_of_two_boxes():
    cube = box_hulls(0.2, 0.2, 0.2)
    shapes = part_shapes([cube, cube])
    poses = np.stack([pose((0, 0, 0.1)), pose((0, 0, 0.3))])
    mass, com, axes, moments = group_inertia(shapes, poses, [0, 1])
    assert mass == pytest.approx(2 * 0.008 * 600)
    np.testing.assert_allclose(com, [0, 0, 0.2], atol=1e-12)
    # A 0.2 x 0.2 x 0.4 box: (m / 12) * (0.2^2 + 0.4^2) twice, (m / 12) * 2 * 0.2^2 once.
    np.testing.assert_allclose(sorted(moments), sorted([mass / 12 * 0.08, mass / 12 * 0.2, mass / 12 * 0.2]))
    assert np.linalg.det(axes) == pytest.approx(1.0)


def test_lower_to_ground():
    cube = box_hulls(0.2, 0.2, 0.2)
    shapes = part_shapes([cube, cube])
    poses = np.stack([pose((0, 0, 0.5)), pose((1, 0, 0.3), (0, 0, 0.7))])
    low = lower_to_ground(shapes, poses)
    assert low[1, 2] == pytest.approx(0.1) and low[0, 2] == pytest.approx(0.3)


@pytest.mark.parametrize("per_link", [16, 8])
def test_welded_body_of_more_than_16_parts_keeps_every_part(scene, monkeypatch, per_link):
    # A top of 16 tiles on 4 legs, legs listed last: PyBullet's shape arrays keep only 16 entries,
    # so without the fixed-joint pieces the legs would have no collision and the top would drop.
    monkeypatch.setattr(scene_module, "MAX_SHAPES_PER_LINK", per_link)  # 8: three pieces
    tile, leg = box_hulls(0.05, 0.4, 0.02), box_hulls(0.04, 0.04, 0.3)
    hulls = [tile] * 16 + [leg] * 4
    poses = [pose((-0.375 + 0.05 * k, 0.0, 0.31)) for k in range(16)]
    poses += [pose((x, y, 0.15)) for x in (-0.38, 0.38) for y in (-0.18, 0.18)]
    poses = np.stack(poses)
    shapes = part_shapes(hulls)
    (body,) = scene.build(shapes, poses, [list(range(20))])
    np.testing.assert_allclose(scene.part_poses(), poses, atol=1e-9)
    c = scene.client
    masses = [pb.getDynamicsInfo(body.uid, link, physicsClientId=c)[0]
              for link in range(-1, pb.getNumJoints(body.uid, physicsClientId=c))]
    chunks = [range(i, min(i + per_link, 20)) for i in range(0, 20, per_link)]
    assert masses == pytest.approx([sum(shapes[k].mass for k in chunk) for chunk in chunks])
    assert body.mass == pytest.approx(sum(masses))
    res = settle(hulls, poses, mode="welded", weld_pairs=[(k, k + 1) for k in range(19)], scene=scene)
    assert res.groups == [list(range(20))]
    assert res.stable and res.displacement.max() < 1e-3, (res.displacement.max(), res.rotation_deg.max())
