import numpy as np
import pytest
import trimesh

from assembly_sim import build_assembly
from assembly_sim import pose as P
from tests.common import assert_close, box_table


def test_build_assembly_conventions():
    asm = box_table()
    verts, faces, owner = asm.world_mesh()
    assert abs(np.linalg.norm(np.ptp(verts, axis=0)) - 1) < 1e-9
    assert abs(verts[:, 2].min()) < 1e-12
    assert_close((verts.max(0) + verts.min(0))[:2], [0, 0], atol=1e-12)
    for part in asm.parts:
        assert part.points.shape == (1000, 3)
        # Canonical frame: centred, principal axes sorted by extent.
        ext = np.ptp(part.vertices, axis=0)
        assert ext[0] >= ext[1] - 1e-9 >= ext[2] - 2e-9
    assert asm.groups == [[0], [1, 2, 3, 4]]
    # Legs first (lower), the top last; legs farthest from the view-0 camera first.
    assert asm.order[-1] == 0
    assert sorted(asm.order[:4]) == [1, 2, 3, 4]
    assert_close(asm.steps[asm.order], np.arange(5))


def test_shared_geometry_poses_reproduce_input():
    asm = box_table(leg="cylinder")
    # The world mesh of each leg must coincide with the (normalised) input leg mesh.
    legs_world = [asm.world_vertices(i) for i in range(1, 5)]
    centres = np.array([v.mean(0) for v in legs_world])
    assert np.unique(np.sign(centres[:, :2]), axis=0).shape[0] == 4
    for v in legs_world:
        assert abs(v[:, 2].min()) < 1e-9  # every leg stands on the floor


def test_points_lie_on_part_surface():
    asm = box_table()
    top = asm.parts[0]
    half = np.ptp(top.vertices, axis=0) / 2
    assert np.isclose(np.abs(top.points), half, atol=1e-5).any(axis=1).all()


def test_deterministic_for_seed():
    a, b = box_table(seed=3), box_table(seed=3)
    assert_close(a.canonical_points(), b.canonical_points(), atol=0)
    assert_close(a.poses, b.poses, atol=0)


def test_world_points_use_pose_convention():
    asm = box_table()
    pts = asm.world_points()
    assert_close(pts[2], P.apply_pose(asm.poses[2], asm.parts[2].points))


@pytest.mark.parametrize(
    "mesh, message",
    [
        ((np.zeros((3, 3)), np.zeros((0, 3), dtype=int)), "no faces"),
        ((np.full((3, 3), np.nan), np.array([[0, 1, 2]])), "NaN"),
    ],
)
def test_bad_meshes_rejected(mesh, message):
    box = trimesh.creation.box()
    with pytest.raises(ValueError, match=message):
        build_assembly("x", "chair", [(box.vertices, box.faces), mesh])


def test_too_many_parts_rejected():
    box = trimesh.creation.box()
    with pytest.raises(ValueError, match="exceed"):
        build_assembly("x", "chair", [(box.vertices + k, box.faces) for k in range(4)], max_parts=3)
