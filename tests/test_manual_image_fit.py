"""Tests of the fit of predicted poses to the manual's step drawings."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import distance_transform_edt

from assembly_sim import pose as P
from assembly_sim.manual import render_manual
from assembly_sim.manual.image_fit import (
    ImageFitConfig,
    LineTarget,
    _truncated_distances,
    best_shift,
    fit_to_manual,
)
from assembly_sim.metrics.assembly_metrics import assembly_metrics
from tests.common import box_table, boxes_assembly


def _steps(order: list[int]) -> np.ndarray:
    steps = np.empty(len(order), dtype=np.int64)
    steps[np.asarray(order)] = np.arange(len(order))
    return steps


@pytest.fixture(scope="module")
def table():
    asm = box_table()
    return asm, render_manual(asm)


def _image_plane_offset(manual, step: int, du: float, dv: float, depth_of: np.ndarray) -> np.ndarray:
    """The world translation that moves a point at ``depth_of`` by ``(du, dv)`` pixels in the
    camera of ``step`` at the same depth."""
    cam = manual.cameras[step]
    ext, k = cam.extrinsic, cam.intrinsic
    depth = float((ext[:3, :3] @ depth_of + ext[:3, 3])[2])
    return ext[:3, :3].T @ np.array([du / k[0, 0] * depth, dv / k[1, 1] * depth, 0.0])


def test_a_part_shifted_in_the_image_plane_is_moved_back(table):
    asm, manual = table
    steps = _steps(manual.order)
    poses = asm.poses.copy()
    top = 0
    centre = asm.world_points()[top].mean(axis=0)
    offset = _image_plane_offset(manual, int(steps[top]), 7.0, -5.0, centre)
    poses[top, :3] += offset
    fit = fit_to_manual(asm, manual, poses, steps)
    assert fit.moved[top] and not fit.moved[1:].any() and not (fit.turned | fit.tilted).any()
    assert np.allclose(fit.shifts_px[top], [-7.0, 5.0], atol=1.0)
    # Back to within about a pixel's footprint of the ground truth, and the part's cost fell.
    assert np.linalg.norm(fit.poses[top, :3] - asm.poses[top, :3]) < 0.2 * np.linalg.norm(offset)
    assert fit.cost_after[top] < fit.cost_before[top]
    assert np.array_equal(fit.poses[:, 3:], poses[:, 3:])  # rotations are never changed


@pytest.fixture(scope="module")
def bench():
    asm = boxes_assembly("bench", "bench", [
        [((0.06, 0.3, 0.4), (-0.5, 0.0, 0.2))], [((0.06, 0.3, 0.4), (0.5, 0.0, 0.2))],
        [((1.1, 0.35, 0.05), (0.0, 0.0, 0.425))]], ["leg", "leg", "seat"])
    return asm, render_manual(asm)


def test_a_part_turned_a_quarter_turn_is_turned_back(bench):
    # A bench seat (a long, wide board) drawn turned a quarter turn about its thin axis is a
    # different drawing; the turn search finds the square turn that undoes it.
    asm, manual = bench
    poses = asm.poses.copy()
    seat = 2
    thin = int(np.argmin(np.ptp(asm.parts[seat].vertices, axis=0)))
    quarter = P.axis_angle_to_quat(np.eye(3)[thin] * np.pi / 2)
    poses[seat, 3:] = P.quat_multiply(poses[seat, 3:], quarter)
    fit = fit_to_manual(asm, manual, poses, _steps(manual.order))
    assert fit.turned[seat] and not fit.turned[:seat].any()
    assert np.degrees(P.rotation_angle(fit.poses[seat, 3:], asm.poses[seat, 3:])) < 1e-6 or \
        assembly_metrics(asm, fit.poses)["pa"] == 1.0
    assert fit.cost_after[seat] < fit.cost_before[seat]


@pytest.mark.parametrize("axis,degrees", [(1, 10.0), (0, -5.0)])
def test_a_tilted_part_is_tilted_back(bench, axis, degrees):
    # The seat tilted about a world axis through its centre, as the network tilts parts by a
    # few degrees: one of the tilts tried undoes it, the legs stay.
    asm, manual = bench
    seat = 2
    q = P.axis_angle_to_quat(np.eye(3)[axis] * np.radians(degrees))
    centre = asm.world_vertices(seat, asm.poses).mean(axis=0)
    poses = asm.poses.copy()
    poses[seat] = P.compose(np.r_[centre - P.quat_to_matrix(q) @ centre, q], asm.poses[seat])
    fit = fit_to_manual(asm, manual, poses, _steps(manual.order))
    assert fit.tilted[seat] and not fit.moved[:seat].any()
    assert np.degrees(P.rotation_angle(fit.poses[seat, 3:], asm.poses[seat, 3:])) < 1e-6
    assert np.linalg.norm(fit.poses[seat, :3] - asm.poses[seat, :3]) < 1e-3
    assert fit.cost_after[seat] < fit.cost_before[seat]


def test_ground_truth_poses_stay_where_they_are(table):
    asm, manual = table
    fit = fit_to_manual(asm, manual, asm.poses, _steps(manual.order))
    assert not fit.moved.any()
    assert np.array_equal(fit.poses, asm.poses)
    assert np.nanmax(fit.cost_before) < 0.5


def test_a_part_in_the_wrong_step_matches_nothing_well_and_stays(table):
    asm, manual = table
    order = list(manual.order)
    top = order.index(0)
    order[0], order[top] = order[top], order[0]  # the top drawn first, a leg last
    fit = fit_to_manual(asm, manual, asm.poses, _steps(order))
    assert not fit.moved[0]
    assert fit.cost_before[0] > ImageFitConfig().accept_px


def test_multi_part_steps_are_left_alone():
    asm = box_table()
    manual = render_manual(asm, multi_part=True)
    steps = np.array([next(k for k, s in enumerate(manual.step_parts) if i in s) for i in range(asm.n_parts)])
    poses = asm.poses.copy()
    poses[1:, 0] += 0.03
    fit = fit_to_manual(asm, manual, poses, steps)
    legs = [i for i in range(asm.n_parts) if len(manual.step_parts[steps[i]]) > 1]
    assert legs and not fit.moved[legs].any() and np.isnan(fit.cost_before[legs]).all()


def test_multi_view_manuals_are_drawn_as_the_manual_draws_them():
    # Each step is drawn from its own camera with every earlier part: the ground truth matches
    # every step exactly. After a change of view a step's new ink is its whole image (the
    # manual's own diff), so a shifted part is only pulled towards its place there.
    asm = box_table()
    manual = render_manual(asm, views="multi", seed=2)
    assert len(set(manual.views)) > 1
    steps = _steps(manual.order)
    truth = fit_to_manual(asm, manual, asm.poses, steps)
    assert not truth.moved.any() and np.allclose(truth.cost_before, 0.0)
    top = 0
    poses = asm.poses.copy()
    offset = _image_plane_offset(manual, int(steps[top]), -6.0, 4.0, asm.world_points()[top].mean(axis=0))
    poses[top, :3] += offset
    fit = fit_to_manual(asm, manual, poses, steps)
    assert fit.cost_after[top] < fit.cost_before[top]
    assert np.linalg.norm(fit.poses[top, :3] - asm.poses[top, :3]) < np.linalg.norm(offset)


def test_best_shift_finds_a_known_shift_of_a_drawing():
    img = np.zeros((64, 64), dtype=bool)
    img[20:40, 20] = img[20:40, 39] = img[20, 20:40] = img[39, 20:40] = True
    moved = np.roll(np.roll(img, 4, axis=1), -6, axis=0)
    before, after, shift = best_shift(img, moved, ImageFitConfig())
    assert np.array_equal(shift, [4.0, -6.0])
    assert after == 0.0 < before


def test_distances_computed_around_the_lines_are_the_whole_images():
    """The truncated distance map is computed only around a mask's lines: it must equal the
    whole image's, lines at the border and no lines at all included."""
    cfg, pad = ImageFitConfig(), ImageFitConfig().window_px + ImageFitConfig().coarse_px
    rng = np.random.default_rng(0)
    masks = [np.zeros((48, 64), dtype=bool), rng.random((48, 64)) < 0.002]
    for r, c in ((0, 0), (47, 63), (20, 30)):
        m = np.zeros((48, 64), dtype=bool)
        m[max(r - 3, 0):r + 3, max(c - 10, 0):c + 2] = True
        masks.append(m)
    for mask in masks:
        whole = np.pad(np.minimum(distance_transform_edt(~mask), cfg.truncate_px), pad,
                       constant_values=cfg.truncate_px).ravel()
        assert np.array_equal(_truncated_distances(mask, cfg), whole)


def test_a_line_target_matches_as_its_mask():
    cfg = ImageFitConfig()
    img = np.zeros((64, 64), dtype=bool)
    img[20:40, 20] = img[20:40, 39] = img[20, 20:40] = True
    target = LineTarget(np.roll(img, 3, axis=0), cfg)
    for drawn in (img, np.roll(img, -5, axis=1), img[::-1]):
        got, want = best_shift(drawn, target, cfg), best_shift(drawn, target.mask, cfg)
        assert got[:2] == want[:2] and np.array_equal(got[2], want[2])
    with pytest.raises(ValueError, match="other settings"):
        best_shift(img, target, ImageFitConfig(window_px=8))


def test_bad_input_is_rejected(table):
    asm, manual = table
    steps = _steps(manual.order)
    with pytest.raises(ValueError, match="poses"):
        fit_to_manual(asm, manual, asm.poses[:2], steps)
    with pytest.raises(ValueError, match="steps must be"):
        fit_to_manual(asm, manual, asm.poses, steps + 10)
    with pytest.raises(ValueError):
        ImageFitConfig(window_px=0)
    with pytest.raises(ValueError):
        ImageFitConfig(accept_px=0.0)
    with pytest.raises(ValueError):
        ImageFitConfig(turn_margin_px=-1.0)
    with pytest.raises(ValueError, match="tilt_deg"):
        ImageFitConfig(tilt_deg=(0.0,))
