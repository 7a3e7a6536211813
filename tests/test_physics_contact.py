import numpy as np

from assembly_sim.physics.collision import HullCache
from assembly_sim.physics.contact import components, contact_graph
from tests.common import box_stack, box_table
from tests.physics_scenes import box_hulls, pose


def test_flush_stack_is_connected_and_rooted(tmp_path):
    asm = box_stack(3)
    g = contact_graph(HullCache(tmp_path).assembly_hulls(asm), asm.poses)
    order = np.argsort(asm.poses[:, 2])  # parts bottom to top
    expected = sorted(tuple(sorted((int(order[k]), int(order[k + 1])))) for k in range(2))
    assert g.edges == expected
    assert g.ground == [int(order[0])]
    assert g.connected and g.rooted and g.unrooted == []


def test_floating_part_is_not_rooted():
    cube = box_hulls(0.2, 0.2, 0.2)
    poses = np.stack([pose((0, 0, 0.1)), pose((0, 0, 0.45))])  # 0.05 above the lower cube
    g = contact_graph([cube, cube], poses)
    assert g.edges == [] and g.ground == [0]
    assert not g.connected and not g.rooted and g.unrooted == [1]


def test_connected_but_not_rooted():
    cube = box_hulls(0.2, 0.2, 0.2)
    poses = np.stack([pose((0, 0, 0.3)), pose((0, 0, 0.5))])  # a stack hovering 0.2 above the floor
    g = contact_graph([cube, cube], poses)
    assert g.connected and not g.rooted and g.unrooted == [0, 1]


def test_contact_distance_threshold():
    cube = box_hulls(0.2, 0.2, 0.2)
    near = contact_graph([cube, cube], np.stack([pose((0, 0, 0.1)), pose((0.204, 0, 0.1))]))
    far = contact_graph([cube, cube], np.stack([pose((0, 0, 0.1)), pose((0.206, 0, 0.1))]))
    assert near.edges == [(0, 1)] and far.edges == []
    assert near.ground == far.ground == [0, 1]


def test_ground_threshold_and_sunk_parts():
    cube = box_hulls(0.2, 0.2, 0.2)
    g = contact_graph([cube] * 3, np.stack([pose((0, 0, 0.104)), pose((1, 0, 0.106)), pose((2, 0, 0.05))]))
    assert g.ground == [0, 2]


def test_overlapping_parts_are_in_contact():
    cube = box_hulls(0.2, 0.2, 0.2)
    g = contact_graph([cube, cube], np.stack([pose((0, 0, 0.1)), pose((0.1, 0, 0.1))]))
    assert g.edges == [(0, 1)]


def test_indices_subset():
    cube = box_hulls(0.2, 0.2, 0.2)
    poses = np.stack([pose((0, 0, 0.1 + 0.2 * k)) for k in range(3)])
    g = contact_graph([cube] * 3, poses, indices=[0, 2])
    assert g.indices == [0, 2] and g.edges == [] and g.unrooted == [2]


def test_table_legs_touch_top(tmp_path):
    asm = box_table()
    g = contact_graph(HullCache(tmp_path).assembly_hulls(asm), asm.poses)
    top = asm.parts.index(next(p for p in asm.parts if p.label == "top"))
    assert len(g.edges) == 4 and all(top in e for e in g.edges)
    assert sorted(g.ground) == sorted(set(range(5)) - {top})
    assert g.connected and g.rooted


def test_components():
    assert components([0, 1, 2, 3, 4], [(3, 4), (0, 2)]) == [[0, 2], [1], [3, 4]]
    assert components([], []) == []
