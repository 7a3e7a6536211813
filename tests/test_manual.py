"""Tests of the manual renderer: rasteriser, line drawing, manuals, contact sheets and the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from assembly_sim.camera import Camera, view_camera
from assembly_sim.errors import UserError
from assembly_sim.manual import (
    LineStyle,
    Manual,
    contact_sheet,
    frame_camera,
    highlight,
    render_assembly,
    render_manual,
    render_parts,
    render_parts_ids,
)
from assembly_sim.manual.lines import dilate
from assembly_sim.manual.raster import rasterize, rasterize_meshes
from tests.common import box_stack, box_table

K100 = np.array([[100.0, 0.0, 50.0], [0.0, 100.0, 50.0], [0.0, 0.0, 1.0]])


def _square(z: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    v = np.array([[-0.5, -0.5, z], [0.5, -0.5, z], [0.5, 0.5, z], [-0.5, 0.5, z]])
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def _camera(eye, target, size: int = 128) -> Camera:
    up = np.array([0.0, 0.0, 1.0])
    return Camera(np.asarray(eye, float), np.asarray(target, float), up, 40.0, size, size)


# --- rasteriser -------------------------------------------------------------------------------


def test_square_coverage_and_depth_are_exact():
    v, f = _square()
    r = rasterize(v, f, K100, 100, 100)
    # Projects onto [25, 75]^2: pixel centres 25.5 .. 74.5 -> 50 x 50 pixels, no cracks on the diagonal.
    assert r.origin == (25, 25)
    assert r.covered.sum() == 2500 and r.covered.all()
    assert np.allclose(r.depth, 2.0)
    assert set(np.unique(r.face)) == {0, 1}


def test_tilted_plane_depth_matches_ray_intersection():
    # Plane z = 2 + 0.5 x seen through a pinhole: depth at pixel u is 2 / (1 - 0.5 (u - cx) / f).
    v = np.array([[-0.5, -0.5, 1.75], [0.5, -0.5, 2.25], [0.5, 0.5, 2.25], [-0.5, 0.5, 1.75]])
    r = rasterize(v, np.array([[0, 1, 2], [0, 2, 3]]), K100, 100, 100)
    rows, cols = np.nonzero(r.covered)
    u = cols + r.origin[1] + 0.5
    expected = 2.0 / (1.0 - 0.5 * (u - 50.0) / 100.0)
    np.testing.assert_allclose(r.depth[rows, cols], expected, rtol=1e-5)


def test_tall_and_wide_triangles_cover_the_same_pixels_as_their_transpose():
    rng = np.random.default_rng(3)
    v = np.column_stack([rng.uniform(-1, 1, (60, 2)), rng.uniform(2, 3, 60)])
    f = rng.integers(0, 60, (40, 3))
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    a = rasterize(v, f, K100, 100, 100, cull=False)
    b = rasterize(v[:, [1, 0, 2]], f, K100, 100, 100, cull=False)
    assert a.origin == b.origin[::-1]
    np.testing.assert_array_equal(a.covered, b.covered.T)
    np.testing.assert_allclose(a.depth[a.covered], b.depth.T[a.covered], rtol=1e-6)


def test_back_face_culling_and_winding_do_not_change_the_visible_surface():
    box = trimesh.creation.box((0.6, 0.4, 0.3))
    rot = trimesh.transformations.rotation_matrix(0.5, (1, 1, 0))
    v = trimesh.transform_points(box.vertices, rot) + (0.0, 0.0, 2.5)
    culled = rasterize(v, box.faces, K100, 100, 100, cull=True)
    full = rasterize(v, box.faces, K100, 100, 100, cull=False)
    flipped = box.faces.copy()
    flipped[::3] = flipped[::3, ::-1]  # inconsistent winding: culling must switch itself off
    messy = rasterize(v, flipped, K100, 100, 100, cull=True)
    for other in (full, messy):
        np.testing.assert_array_equal(culled.covered, other.covered)
        np.testing.assert_allclose(culled.depth[culled.covered], other.depth[other.covered], rtol=1e-6)


def test_meshes_rasterised_together_match_one_at_a_time():
    a, b = _square(2.0), _square(3.0)
    b = (b[0] + (0.3, 0.1, 0.0), b[1])
    together = rasterize_meshes([a[0], b[0]], [a[1], b[1]], K100, 100, 100)
    for (v, f), r in zip((a, b), together, strict=True):
        alone = rasterize(v, f, K100, 100, 100)
        assert r.origin == alone.origin
        np.testing.assert_array_equal(r.face, alone.face)


def test_mesh_outside_the_image_or_behind_the_camera_is_empty():
    v, f = _square(2.0)
    assert rasterize(v + (10.0, 0.0, 0.0), f, K100, 100, 100).covered.sum() == 0
    assert rasterize(v * (1, 1, -1), f, K100, 100, 100).covered.sum() == 0


# --- line drawings ----------------------------------------------------------------------------


def _box(ext, at):
    m = trimesh.creation.box(ext)
    m.apply_translation(at)
    return m


def test_drawing_is_white_paper_with_black_lines():
    asm = box_table()
    image, ids = render_assembly(asm)
    assert image.shape == (224, 224) and image.dtype == np.uint8
    assert image[0, 0] == 255 and image[-1, -1] == 255 and np.median(image) == 255
    assert image.min() == 0
    assert ids.dtype == np.int16 and set(np.unique(ids)) == {-1, 0, 1, 2, 3, 4}


def test_crease_edges_are_drawn_and_smooth_surfaces_have_none():
    cam = _camera((1.6, -2.2, 1.4), (0, 0, 0))
    cube = trimesh.creation.box((1.0, 1.0, 1.0))
    image, ids = render_parts_ids([cube.vertices], [cube.faces], cam)
    inside = ~dilate(ids < 0, 3)
    # The three visible faces meet along creases: dark pixels well inside the silhouette.
    assert (image[inside] < 128).sum() > 100
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.6)
    image, ids = render_parts_ids([sphere.vertices], [sphere.faces], cam)
    inside = ~dilate(ids < 0, 3)
    assert (image[inside] < 200).sum() == 0
    assert (image < 128).sum() > 100  # its silhouette is drawn


def test_crease_threshold_controls_which_edges_are_drawn():
    cam = _camera((0.0, -3.0, 1.0), (0, 0, 0))
    cyl = trimesh.creation.cylinder(0.5, 1.0, sections=8)  # 45 degrees between side facets
    image_30, ids = render_parts_ids([cyl.vertices], [cyl.faces], cam, LineStyle(crease_deg=30))
    image_60, _ = render_parts_ids([cyl.vertices], [cyl.faces], cam, LineStyle(crease_deg=60))
    inside = ~dilate(ids < 0, 3)
    assert (image_30[inside] < 128).sum() > 3 * max(1, (image_60[inside] < 128).sum())


def test_hidden_part_contributes_no_pixels():
    cam = _camera((0.0, -3.0, 0.0), (0, 0, 0))
    front = _box((1.0, 0.2, 1.0), (0, -0.5, 0))
    hidden = _box((0.4, 0.2, 0.4), (0.1, 0.3, 0.05))  # entirely behind the front plate
    alone = render_parts([front.vertices], [front.faces], cam)
    both, ids = render_parts_ids([front.vertices, hidden.vertices], [front.faces, hidden.faces], cam)
    np.testing.assert_array_equal(alone, both)
    assert not (ids == 1).any()
    # Moved beside the plate it shows up.
    moved = [front.vertices, hidden.vertices + (1.0, 0, 0)]
    seen, ids = render_parts_ids(moved, [front.faces, hidden.faces], cam)
    assert (ids == 1).sum() > 50 and (seen != alone).sum() > 50


def test_hidden_part_step_of_a_manual_has_an_empty_diff():
    from assembly_sim import build_assembly

    front = _box((1.0, 0.2, 1.0), (0, -0.5, 0.5))
    hidden = _box((0.4, 0.2, 0.4), (0.1, 0.0, 0.5))
    meshes = [(front.vertices, front.faces), (hidden.vertices, hidden.faces)]
    asm = build_assembly("hidden", "storage", meshes)
    # View 0 looks from -y: the small box sits behind the plate.
    m = render_manual(asm, order=[0, 1])
    assert m.diffs[0].max() > 0
    assert m.diffs[1].max() == 0 and not m.masks[1].any()
    assert not (m.part_masks[1] == 1).any()


def test_self_occlusion_inside_one_part_is_outlined_like_two_parts():
    cam = _camera((0.0, -3.0, 0.4), (0, 0, 0))
    a = _box((0.6, 0.1, 0.6), (-0.15, -0.4, 0.0))
    b = _box((0.6, 0.1, 0.6), (0.15, 0.2, 0.1))
    one = trimesh.util.concatenate([a, b])
    merged = render_parts([one.vertices], [one.faces], cam)
    separate = render_parts([a.vertices, b.vertices], [a.faces, b.faces], cam)
    assert (merged < 128).sum() > 100
    assert np.abs(merged.astype(int) - separate).max() <= 64


def test_image_size_is_configurable_and_rectangular():
    asm = box_table()
    image, ids = render_assembly(asm, size=(96, 160))
    assert image.shape == ids.shape == (96, 160)
    assert (image < 128).sum() > 50


def test_highlight_tints_only_the_chosen_part():
    asm = box_table()
    image, ids = render_assembly(asm)
    rgb = highlight(image, ids, {0: (255, 0, 0)})
    assert rgb.shape == (224, 224, 3)
    top_paper = (ids == 0) & (image == 255)
    assert (rgb[top_paper, 0] == 255).all() and (rgb[top_paper, 1] < 255).all()
    other = (ids != 0) & (image == 255)
    assert (rgb[other] == 255).all()


def test_bad_input_is_rejected():
    v, f = _square()
    cam = _camera((0, -3, 0), (0, 0, 0))
    with pytest.raises(ValueError, match="no faces"):
        render_parts([v], [np.zeros((0, 3), int)], cam)
    with pytest.raises(ValueError, match="positive"):
        render_assembly(box_table(), size=0)
    with pytest.raises(ValueError, match="positive"):
        render_assembly(box_table(), size=(-4, 10))
    with pytest.raises(ValueError, match="positive"):
        rasterize(v, f, K100, 0, 100)
    with pytest.raises(ValueError, match="out of range"):
        render_assembly(box_table(), view=9)
    with pytest.raises(ValueError, match="out of range"):
        frame_camera([v], view=-1)
    with pytest.raises(ValueError, match="supersample"):
        render_parts([v], [f], cam, LineStyle(supersample=0))
    with pytest.raises(ValueError, match="vertex arrays"):
        render_parts([v, v], [f], cam)


# --- manuals ----------------------------------------------------------------------------------


def _generated(category: str, seed: int = 0):
    from assembly_sim.datasets import procedural

    return procedural.generate(category, seed)


def _check_steps_add_their_parts(m: Manual) -> None:
    """Every step visibly adds exactly its new part(s): its difference image has line pixels, and all
    changed pixels lie on the new part(s) (2 px slack for anti-aliasing)."""
    for k in range(m.n_steps):
        near = dilate(m.masks[k], 2)
        changed = m.diffs[k] > 0
        outside = changed & ~near
        assert not outside.any(), f"step {k}: {outside.sum()} changed pixels outside the new part(s)"
        lines = (m.diffs[k] > 128) & near
        assert lines.sum() >= 5, f"step {k} (parts {m.step_parts[k]}) adds no visible lines"


def _check_ground_truth_manual(asm) -> None:
    m = render_manual(asm)
    assert m.images.shape == (asm.n_parts, 224, 224)
    assert m.step_parts == [[i] for i in asm.order] and m.views == [0] * asm.n_parts
    _check_steps_add_their_parts(m)
    # Step k shows exactly the parts of steps 0..k.
    for k in range(m.n_steps):
        shown = set(np.unique(m.part_masks[k]).tolist()) - {-1}
        assert shown <= set(m.order[: k + 1])


@pytest.mark.parametrize("category", ["chair", "table", "storage"])
def test_ground_truth_manual_steps_add_exactly_their_new_parts(category):
    # Seeds 0..7 draw every template of each category (a block of n seeds uses each of n once).
    for seed in range(8):
        _check_ground_truth_manual(_generated(category, seed))


@pytest.mark.parametrize("template", ["cabinet", "drawers", "wardrobe", "chest"])
def test_no_closed_storage_part_is_hidden_at_its_step(template):
    """Fronts, doors and end faces are where parts hide from view 0 (shelves behind doors, rails
    behind drawer fronts, a handle behind the body): each of these templates, over a few seeds."""
    from assembly_sim.datasets import procedural

    for seed in (101, 202, 303):
        _check_ground_truth_manual(procedural.generate("storage", seed, template=template))


@pytest.mark.slow
@pytest.mark.parametrize("category", ["chair", "table", "storage"])
def test_ground_truth_manuals_of_many_generated_assemblies(category):
    for seed in range(8, 60):
        _check_ground_truth_manual(_generated(category, seed))


def test_multi_part_manual_has_one_step_per_group():
    asm = box_table()
    m = render_manual(asm, multi_part=True)
    gid = asm.group_ids
    assert len(m.step_parts) == len(asm.groups)
    assert sorted(i for s in m.step_parts for i in s) == list(range(asm.n_parts))
    for step in m.step_parts:
        assert len({int(gid[i]) for i in step}) == 1
    firsts = []
    for i in asm.order:
        if int(gid[i]) not in firsts:
            firsts.append(int(gid[i]))
    assert [int(gid[s[0]]) for s in m.step_parts] == firsts
    assert [s for s in m.step_parts if len(s) > 1][0] == [i for i in asm.order if gid[i] == gid[1]]
    _check_steps_add_their_parts(m)


def test_multi_view_manual_is_seeded_and_ends_on_view_0():
    asm = box_stack(4)
    a = render_manual(asm, views="multi", seed=5)
    b = render_manual(asm, views="multi", seed=5)
    assert a.views == b.views and np.array_equal(a.images, b.images)
    assert a.views[-1] == 0 and all(1 <= v <= 8 for v in a.views[:-1])
    seqs = {tuple(render_manual(asm, views="multi", seed=s).views) for s in range(6)}
    assert len(seqs) > 1
    cam = a.cameras[0].to_json()
    assert np.asarray(cam["intrinsic"]).shape == (3, 3) and np.asarray(cam["extrinsic"]).shape == (4, 4)
    # A step's camera is the view camera framing the whole assembled shape.
    pts = np.concatenate([asm.world_vertices(i) for i in range(asm.n_parts)])
    ref = view_camera(a.views[0], pts.min(0), pts.max(0))
    np.testing.assert_allclose(a.cameras[0].extrinsic, ref.extrinsic)
    # The last step (view 0) matches the single-view manual's last step.
    np.testing.assert_array_equal(a.images[-1], render_manual(asm).images[-1])


def test_manual_is_deterministic_and_custom_order_is_followed():
    asm = box_table()
    order = [0, 4, 3, 2, 1]
    m1, m2 = render_manual(asm, order=order), render_manual(asm, order=order)
    assert np.array_equal(m1.images, m2.images) and m1.step_parts == [[i] for i in order]
    assert m1.masks[0].sum() > m1.masks[1].sum()  # the top is the biggest part
    with pytest.raises(ValueError, match="permutation"):
        render_manual(asm, order=[0, 1, 2])
    with pytest.raises(ValueError, match="views"):
        render_manual(asm, views="sideways")
    with pytest.raises(ValueError, match="out of range"):
        render_manual(asm, views=[0, 0, 0, 0, 9])
    with pytest.raises(ValueError, match="positive"):
        render_manual(asm, size=-1)


def test_diffs_start_from_a_blank_page():
    m = render_manual(box_stack(3))
    np.testing.assert_array_equal(m.diffs[0], 255 - m.images[0])
    np.testing.assert_array_equal(m.diffs[2], np.abs(m.images[2].astype(int) - m.images[1]).astype(np.uint8))


def test_save_and_load_round_trip(tmp_path):
    m = render_manual(box_table(), views="multi", seed=2)
    m.save(tmp_path / "manual")
    names = sorted(p.name for p in (tmp_path / "manual").iterdir())
    assert names == ["diff_00.png", "diff_01.png", "diff_02.png", "diff_03.png", "diff_04.png", "manual.json",
                     "masks.npz", "step_00.png", "step_01.png", "step_02.png", "step_03.png", "step_04.png"]
    back = Manual.load(tmp_path / "manual")
    for name in ("images", "diffs", "masks", "part_masks"):
        np.testing.assert_array_equal(getattr(back, name), getattr(m, name))
    assert back.step_parts == m.step_parts and back.views == m.views
    np.testing.assert_allclose(back.cameras[1].intrinsic, m.cameras[1].intrinsic)
    np.testing.assert_allclose(back.cameras[1].extrinsic, m.cameras[1].extrinsic)
    with np.load(tmp_path / "manual" / "masks.npz", allow_pickle=False) as z:
        assert z["masks"].dtype == bool and z["part_masks"].dtype == np.int16


def test_loading_a_broken_manual_raises_user_error(tmp_path):
    with pytest.raises(UserError, match="not found"):
        Manual.load(tmp_path / "nothing")
    m = render_manual(box_stack(2))
    m.save(tmp_path / "m")
    (tmp_path / "m" / "step_01.png").unlink()
    with pytest.raises(UserError, match="step_01.png"):
        Manual.load(tmp_path / "m")
    (tmp_path / "m" / "manual.json").write_text("{not json")
    with pytest.raises(UserError, match="malformed"):
        Manual.load(tmp_path / "m")


def test_contact_sheet_shows_every_step_with_the_new_part_tinted():
    asm = box_table()
    m = render_manual(asm)
    sheet = contact_sheet(m, labels=[p.label for p in asm.parts], title="table")
    assert sheet.ndim == 3 and sheet.shape[2] == 3 and sheet.dtype == np.uint8
    assert sheet.shape[1] >= 3 * 224 and sheet.shape[0] >= 2 * 224
    tinted = (sheet[..., 0] > 200) & (sheet[..., 2] < 150)
    assert tinted.sum() > m.masks.sum() // 2


# --- CLI --------------------------------------------------------------------------------------


def _dataset(root):
    from assembly_sim.datasets.folder import index_entry, save_assembly, write_index

    entries = []
    for asm in (box_table(), box_stack(3)):
        save_assembly(asm, root / asm.id)
        entries.append(index_entry(asm, asm.id))
    write_index(root, entries)
    return root


def test_render_command_writes_manuals_and_resumes(tmp_path, capsys):
    from assembly_sim.cli import main

    root = _dataset(tmp_path / "ds")
    assert main(["render", str(root)]) == 0
    folder = root / "box_table" / "manual"
    meta = json.loads((folder / "manual.json").read_text())
    assert meta["n_steps"] == 5 and len(meta["cameras"]) == 5
    assert (folder / "contact_sheet.png").exists() and (folder / "diff_04.png").exists()
    assert "2 rendered" in capsys.readouterr().out
    stamp = (folder / "manual.json").stat().st_mtime_ns
    assert main(["render", str(root)]) == 0
    assert "0 rendered, 2 already present" in capsys.readouterr().out
    assert (folder / "manual.json").stat().st_mtime_ns == stamp
    assert main(["render", str(root), "--overwrite", "--size", "64"]) == 0
    assert Manual.load(folder).images.shape == (5, 64, 64)
    assert main(["render", str(root), "--views", "multi", "--multi-part"]) == 0
    m = Manual.load(root / "box_table" / "manual_multi_multipart")
    assert len(m.step_parts) == 2 and m.views[-1] == 0


def test_render_command_bad_input_exits_2(tmp_path, capsys):
    from assembly_sim.cli import main

    assert main(["render", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err
    assert "error" in err and "missing" in err and "Traceback" not in err
    root = _dataset(tmp_path / "ds")
    assert main(["render", str(root), "--size", "0"]) == 2


def test_preview_tints_each_group_and_is_written_as_png(tmp_path):
    from PIL import Image

    from assembly_sim.manual.preview import preview_image, render_preview

    asm = box_table()
    rgb = preview_image(asm, size=160)
    assert rgb.shape == (160, 160, 3)
    image, ids = render_assembly(asm, size=160)
    paper = image == 255
    top = {tuple(c) for c in rgb[paper & (ids == 0)]}
    legs = {tuple(c) for c in rgb[paper & (ids >= 1)]}
    # One flat tint per group: the top's differs from the legs' (one group), both differ from white.
    assert len(top) == 1 and len(legs) == 1 and top != legs
    assert (255, 255, 255) not in top | legs
    path = render_preview(asm, tmp_path / "p.png", size=96)
    assert np.asarray(Image.open(path)).shape == (96, 96, 3)
