"""The depenetration program (assembly_sim.refine.projection): overlaps come out, contacts stay."""

from __future__ import annotations

import numpy as np

from assembly_sim.physics.judge import Judge, assembly_surfaces
from assembly_sim.refine import RefineConfig
from assembly_sim.refine.projection import project
from tests.common import boxes_assembly
from tests.test_refine import STATIC


def _between_panels(name: str, thickness: float, x: float, board_z: float, label: str):
    """Two side panels (``thickness`` thick, centred at -x and x) standing on the floor, and a
    0.56 wide board of the same thickness at height ``board_z`` touching both inner faces."""
    sides = [[((thickness, 0.3, 0.4), (cx, 0, 0.2))] for cx in (-x, x)]
    board = [((0.56, 0.3, thickness), (0, 0, board_z))]
    return boxes_assembly(name, "storage", [*sides, board], ["side", "side", label])


def _squeezed():
    """A top between two side panels; the ground truth touches flush."""
    return _between_panels("squeezed", 0.04, 0.3, 0.38, "top")


def test_an_overlap_the_anchors_hold_is_taken_out_and_the_contacts_stay():
    asm = _squeezed()
    surfaces = assembly_surfaces(asm)
    poses = asm.poses.copy()
    poses[0, 0] += 0.012  # the left panel pushed 1.2 cm into the top
    judge = Judge(STATIC)
    assert judge(asm, poses, judge(asm)).new_interpenetrating_pairs
    grounded = np.ones(3, dtype=bool)
    out = project(surfaces, poses, poses, grounded, RefineConfig())
    v = judge(asm, out, judge(asm))
    assert v.new_interpenetrating_pairs == [] and v.max_penetration_depth < 0.002
    assert v.connected and v.rooted
    moved = np.linalg.norm(out[:, :3] - poses[:, :3], axis=1)
    assert 0.008 < moved.sum() < 0.03  # about the overlap, not more


def test_an_assembly_without_overlap_or_gap_does_not_move():
    asm = _squeezed()
    out = project(assembly_surfaces(asm), asm.poses, asm.poses, np.ones(3, dtype=bool), RefineConfig())
    np.testing.assert_allclose(out, asm.poses, atol=1e-6)


def _shelf_between_panels():
    """A shelf between two side panels, touching both inner faces."""
    return _between_panels("shelf", 0.02, 0.29, 0.2, "shelf")


def test_a_part_poking_through_another_goes_back_the_way_it_came():
    asm = _shelf_between_panels()
    surfaces = assembly_surfaces(asm)
    poses = asm.poses.copy()
    poses[2, 0] += 0.035  # the shelf's end through the right panel and 1.5 cm out of it
    judge = Judge(STATIC)
    assert judge(asm, poses, judge(asm)).new_interpenetrating_pairs == [[1, 2]]
    out = project(surfaces, poses, poses, np.array([True, True, False]), RefineConfig())
    v = judge(asm, out, judge(asm))
    assert v.new_interpenetrating_pairs == [] and v.max_penetration_depth < 0.002
    assert v.connected and v.rooted
    # back through the panel, not on through it: the shelf's end ends inside the cabinet
    shelf_end = out[2, 0] + 0.28
    right_inner = out[1, 0] - 0.01
    assert shelf_end <= right_inner + 0.002
