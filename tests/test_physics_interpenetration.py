import time

import numpy as np
import pytest
import trimesh

from assembly_sim import pose as P
from assembly_sim.physics.collision import HullCache
from assembly_sim.physics.interpenetration import interpenetration
from tests.common import box_stack, box_table
from tests.physics_scenes import box_hulls, pose


def test_overlapping_boxes_depth_and_fraction():
    cube = box_hulls(0.2, 0.2, 0.2)
    poses = np.stack([pose((0, 0, 0.1)), pose((0.05, 0.0, 0.27))])  # 0.03 vertical overlap, 0.05 offset
    res = interpenetration([cube, cube], poses)
    assert res.pairs == [(0, 1)]
    assert res.depth[(0, 1)] == pytest.approx(0.03, abs=1e-3)
    # Overlap 0.15 x 0.2 x 0.03 of a 0.2^3 cube.
    assert res.overlap_fraction[(0, 1)] == pytest.approx(0.15 * 0.2 * 0.03 / 0.008, rel=0.02)
    assert res.max_depth == res.depth[(0, 1)]
    assert res.interpenetrating_parts == [0, 1]
    assert res.depth_matrix(2)[1, 0] == res.depth[(0, 1)]


def test_fraction_is_relative_to_the_smaller_part():
    big, small = box_hulls(0.4, 0.4, 0.2), box_hulls(0.1, 0.1, 0.1)
    poses = np.stack([pose((0, 0, 0.1)), pose((0, 0, 0.2))])  # the small cube half sunk into the big box
    res = interpenetration([big, small], poses)
    assert res.overlap_fraction[(0, 1)] == pytest.approx(0.5, rel=0.01)
    assert res.depth[(0, 1)] == pytest.approx(0.05, abs=1e-3)


def test_rotated_overlap_matches_mesh_boolean():
    cube = box_hulls(0.2, 0.2, 0.2)
    poses = np.stack([pose((0, 0, 0.1)), pose((0.02, 0.01, 0.26), (0.3, 0.2, np.pi / 5))])
    res = interpenetration([cube, cube], poses)
    meshes = []
    for p in poses:
        m = trimesh.creation.box((0.2, 0.2, 0.2))
        m.apply_transform(P.pose_to_matrix(p))
        meshes.append(m)
    exact = meshes[0].intersection(meshes[1]).volume / 0.008
    assert res.overlap_fraction[(0, 1)] == pytest.approx(exact, rel=1e-3)


def test_crossing_bars_without_vertex_inside():
    # No vertex of either bar lies in the other: the interior point comes from the LP.
    bar_x, bar_y = box_hulls(1.0, 0.1, 0.1), box_hulls(0.1, 1.0, 0.1)
    poses = np.stack([pose((0, 0, 0.05)), pose((0, 0, 0.06))])
    res = interpenetration([bar_x, bar_y], poses)
    assert res.overlap_fraction[(0, 1)] == pytest.approx(0.1 * 0.1 * 0.09 / 0.01, rel=1e-6)


def test_flush_contact_is_not_interpenetration():
    cache_free = [box_hulls(0.2, 0.2, 0.2)] * 3
    poses = np.stack([pose((0, 0, 0.1 + 0.2 * k)) for k in range(3)])
    res = interpenetration(cache_free, poses)
    assert res.pairs == [] and res.max_depth < 1e-9 and res.max_overlap_fraction == 0.0


def test_small_overlap_below_thresholds():
    cube = box_hulls(0.2, 0.2, 0.2)
    poses = np.stack([pose((0, 0, 0.1)), pose((0, 0, 0.2985))])  # 0.0015 deep, 0.75 % of the volume
    res = interpenetration([cube, cube], poses)
    assert res.pairs == [] and res.depth[(0, 1)] == pytest.approx(0.0015, abs=1e-6)
    assert res.overlap_fraction[(0, 1)] == pytest.approx(0.0075, rel=1e-6)
    deeper = interpenetration([cube, cube], np.stack([pose((0, 0, 0.1)), pose((0, 0, 0.294))]))
    assert deeper.pairs == [(0, 1)]  # 0.006 deep


def test_indices_restrict_the_check():
    cube = box_hulls(0.2, 0.2, 0.2)
    poses = np.stack([pose((0, 0, 0.1)), pose((0, 0, 0.15)), pose((1, 0, 0.1))])
    assert interpenetration([cube] * 3, poses).pairs == [(0, 1)]
    assert interpenetration([cube] * 3, poses, indices=[0, 2]).pairs == []


def test_ground_truth_furniture_does_not_interpenetrate(tmp_path):
    cache = HullCache(tmp_path)
    for asm in (box_table(), box_table(leg="cylinder"), box_stack(3)):
        res = interpenetration(cache.assembly_hulls(asm), asm.poses)
        assert res.pairs == [], asm.id


def test_twenty_parts_are_fast():
    cube = box_hulls(0.1, 0.1, 0.1)
    grid = np.stack([pose((0.1 * (k % 5), 0.1 * (k // 5), 0.05)) for k in range(20)])  # 20 touching cubes
    interpenetration([cube] * 20, grid)
    t = time.perf_counter()
    res = interpenetration([cube] * 20, grid)
    elapsed = time.perf_counter() - t
    assert res.pairs == []
    assert elapsed < 0.5  # about 5 ms on one core; generous for a loaded CI machine
