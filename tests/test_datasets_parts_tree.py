"""The parts-tree layout (``<Category>/<name>/*.obj``, no annotation file) and ``convert`` of it."""

import json
from pathlib import Path

import numpy as np
import pytest

from assembly_sim.cli import main
from assembly_sim.datasets.layouts import Y_UP_TO_Z_UP
from assembly_sim.datasets.opener import load_dataset
from assembly_sim.errors import UserError
from assembly_sim.geometry.obj import write_obj
from tests.common import assert_close, box_stack, box_table

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "ikea-parts"
CUBE_V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
CUBE_F = np.array(
    [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
     [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
)


def write_product(folder: Path, asm, up: str = "y", names=None) -> Path:
    """``asm``'s parts as assembled OBJs in ``folder`` (Y up unless ``up == "z"``)."""
    folder.mkdir(parents=True, exist_ok=True)
    to_file = Y_UP_TO_Z_UP.T if up == "y" else np.eye(3)
    for i in range(asm.n_parts):
        name = names[i] if names else f"{i:02d}.obj"
        write_obj(folder / name, asm.world_vertices(i) @ to_file.T, asm.parts[i].faces)
    return folder


def write_cubes(folder: Path, n: int) -> Path:
    """``n`` unit cubes stacked in z (Z-up files)."""
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        write_obj(folder / f"{i:02d}.obj", CUBE_V + [0, 0, i], CUBE_F)
    return folder


@pytest.fixture
def tree(tmp_path):
    """Table/lack (a box table) and Shelf/stack (a stack of 3), Y up as IKEA-Manual."""
    root = tmp_path / "tree"
    write_product(root / "Table" / "lack", box_table())
    write_product(root / "Shelf" / "stack", box_stack(3))
    (root / "README.md").write_text("not a product")
    (root / ".cache" / "x").mkdir(parents=True)  # hidden folders are not products
    return root


def test_full_tree_loads_with_ids_categories_and_derived_groups(tree):
    ds = load_dataset(tree)
    assert ds.layout == "parts-tree" and ds.ids == ["shelf_stack", "table_lack"]
    assert [(e["category"], e["n_parts"]) for e in ds.entries] == [("shelf", 3), ("table", 5)]
    ref = box_table()
    got = ds.get("table_lack")
    assert got.category == "table" and got.n_parts == 5
    # Y-up files come back Z-up; groups and order are derived from the geometry as build_assembly does.
    assert_close(got.world_mesh()[0], ref.world_mesh()[0], atol=1e-6)
    assert got.groups == ref.groups and got.order == ref.order
    assert got.metadata["source"] == "parts-tree" and got.metadata["files"][0] == "00.obj"
    assert not got.parts_touch  # a real product's meshes may overlap at a joint
    with pytest.raises(UserError, match="read-only; convert it first"):
        ds.assembly_dir("table_lack")


def test_one_category_level_and_one_product(tree):
    ds = load_dataset(tree / "Table")
    assert ds.ids == ["table_lack"] and ds[0].category == "table"
    one = load_dataset(tree / "Shelf" / "stack")
    assert one.ids == ["shelf_stack"] and one[0].n_parts == 3


def test_up_axis(tmp_path):
    ref = box_table()
    write_product(tmp_path / "Table" / "zup", ref, up="z")
    assert_close(load_dataset(tmp_path, up="z")[0].world_mesh()[0], ref.world_mesh()[0], atol=1e-6)
    lying = load_dataset(tmp_path)[0]  # read as Y up, the table lies on its side: y and z swap
    extent, ref_extent = np.ptp(lying.world_mesh()[0], axis=0), np.ptp(ref.world_mesh()[0], axis=0)
    assert abs(ref_extent[1] - ref_extent[2]) > 0.1
    assert_close(extent, ref_extent[[0, 2, 1]], atol=1e-6)
    with pytest.raises(UserError, match="up axis must be one of y, z"):
        load_dataset(tmp_path, up="x")


def test_parts_in_natural_file_order_and_labels_from_names(tmp_path):
    asm = box_stack(3)
    names = ["2.obj", "10.obj", "seat.OBJ"]
    write_product(tmp_path / "Misc" / "n", asm, names=names)
    got = load_dataset(tmp_path)[0]
    assert got.metadata["files"] == names
    assert [p.label for p in got.parts] == ["", "", "seat"]
    assert_close(got.world_mesh()[0], asm.world_mesh()[0], atol=1e-6)  # part i is file i


def test_ids_are_made_safe_and_collisions_refused(tmp_path):
    write_cubes(tmp_path / "Bench" / "My Bench (v2)", 2)
    assert load_dataset(tmp_path).ids == ["bench_my_bench__v2_"]
    write_cubes(tmp_path / "Bench" / "My_Bench _v2)", 2)
    with pytest.raises(UserError, match="both give assembly id 'bench_my_bench__v2_'"):
        load_dataset(tmp_path)


def test_broken_products_fail_alone_naming_the_file(tmp_path):
    write_cubes(tmp_path / "Misc" / "good", 3)
    bad = write_cubes(tmp_path / "Misc" / "cut", 3)
    (bad / "01.obj").write_text("v 0 0 0\nv 1 0\n")
    write_cubes(tmp_path / "Misc" / "single", 1)
    write_cubes(tmp_path / "Misc" / "huge", 21)
    (tmp_path / "Misc" / "empty").mkdir()
    ds = load_dataset(tmp_path)  # reads no mesh yet
    assert ds.ids == ["misc_cut", "misc_empty", "misc_good", "misc_huge", "misc_single"]
    assert ds.get("misc_good").n_parts == 3
    for asm_id, where, message in [
        ("misc_cut", bad / "01.obj", "malformed OBJ"),
        ("misc_single", tmp_path / "Misc" / "single", "only one part"),
        ("misc_huge", tmp_path / "Misc" / "huge", "21 parts exceed the configured maximum of 20"),
        ("misc_empty", tmp_path / "Misc" / "empty", "no part OBJs"),
    ]:
        with pytest.raises(UserError, match=message) as err:
            ds.get(asm_id)
        assert str(err.value).startswith(f"{where}: ") and "\n" not in str(err.value)


def test_not_a_tree_and_a_project_dataset_without_index(tmp_path):
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "a.txt").write_text("x")
    with pytest.raises(UserError, match="not a dataset folder"):
        load_dataset(tmp_path)
    asm_dir = tmp_path / "chair_000000"
    write_cubes(asm_dir / "parts", 2)
    (asm_dir / "assembly.json").write_text("{}")
    with pytest.raises(UserError, match="no index.json"):
        load_dataset(tmp_path)  # not misread as a parts tree of "<id>/parts" products


def test_up_axis_refused_for_other_layouts(tmp_path, capsys):
    assert main(["generate", "--count", "1", "--out", str(tmp_path / "g"), "--no-progress"]) == 0
    with pytest.raises(UserError, match="applies to a parts tree only"):
        load_dataset(tmp_path / "g", up="z")


# ---------------------------------------------------------------------------------- convert


def test_convert_a_tree_skips_broken_products_and_resumes(tmp_path, capsys):
    src, out = tmp_path / "src", tmp_path / "out"
    write_product(src / "Table" / "lack", box_table())
    write_product(src / "Shelf" / "stack", box_stack(3))
    write_cubes(src / "Shelf" / "single", 1)
    cut = write_cubes(src / "Shelf" / "cut", 2)
    (cut / "00.obj").write_text("f 1 2 3\n")
    assert main(["convert", str(src), "--out", str(out), "--no-progress"]) == 2
    captured = capsys.readouterr()
    warnings = captured.err.strip().splitlines()
    assert len(warnings) == 2 and all(w.startswith("warning: ") and w.endswith("; skipped") for w in warnings)
    assert str(cut / "00.obj") in warnings[0] and str(src / "Shelf" / "single") in warnings[1]
    assert "(2 assemblies, 2 skipped" in captured.out
    converted = load_dataset(out)
    assert converted.layout == "assembly-sim-dataset" and converted.ids == ["shelf_stack", "table_lack"]
    direct = load_dataset(src).get("table_lack")
    again = converted.get("table_lack")
    assert again.groups == direct.groups and again.order == direct.order
    assert_close(again.world_points(), direct.world_points(), atol=1e-6)
    assert converted.assembly_dir("table_lack").is_dir()
    index = json.loads((out / "index.json").read_text())
    assert index["up"] == "y" and index["converted_from"] == str(src.resolve())

    # Fixed at the source, a rerun converts what is missing and keeps the rest.
    stamp = (out / "table_lack" / "assembly.json").stat().st_mtime_ns
    write_cubes(cut, 2)
    assert main(["convert", str(src), "--out", str(out), "--no-progress"]) == 2  # "single" still skipped
    assert load_dataset(out).ids == ["shelf_cut", "shelf_stack", "table_lack"]
    assert (out / "table_lack" / "assembly.json").stat().st_mtime_ns == stamp
    capsys.readouterr()
    # Another up axis would mix orientations in one dataset.
    assert main(["convert", str(src), "--out", str(out), "--up", "z"]) == 2
    err = capsys.readouterr().err
    assert "up axis y, not z" in err and err.count("\n") == 1


def test_convert_progress_bar_and_no_progress(tmp_path, capsys):
    src = tmp_path / "src"
    write_cubes(src / "Misc" / "a", 2)
    assert main(["convert", str(src), "--out", str(tmp_path / "o1")]) == 0
    assert "convert" in capsys.readouterr().err
    assert main(["convert", str(src), "--out", str(tmp_path / "o2"), "--no-progress"]) == 0
    assert capsys.readouterr().err == ""


def test_other_commands_read_a_tree(tree, tmp_path, capsys):
    out = tmp_path / "ev"
    assert main(["evaluate", str(tree), "--predictions", "gt", "--no-physics", "--out", str(out),
                 "--no-progress"]) == 0
    ids = sorted(json.loads(line)["id"] for line in (out / "results.jsonl").read_text().splitlines())
    assert ids == ["shelf_stack", "table_lack"]
    assert main(["decompose", str(tree), "--cache", str(tmp_path / "hulls"), "--no-progress"]) == 0
    assert "2 assemblies, 8 parts" in capsys.readouterr().out
    assert main(["render", str(tree), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "read-only; convert it first" in err and err.count("\n") == 1
    assert not any(tree.rglob("manual*"))


# ------------------------------------------------------------------------------- real parts


@pytest.mark.skipif(not REAL.is_dir(), reason=f"the real IKEA parts tree is not here ({REAL})")
def test_real_products_load():
    """A few real products (open shells, duplicated faces) load as they are."""
    ds = load_dataset(REAL)
    assert ds.layout == "parts-tree" and len(ds) == 26
    for asm_id, n in [("bench_applaro", 4), ("desk_fredrik", 7), ("misc_satsumas", 7)]:
        asm = ds.get(asm_id)
        assert asm.n_parts == n and 1 <= len(asm.groups) <= n
        verts = asm.world_mesh()[0]  # normalised: on z = 0, AABB diagonal 1
        assert abs(verts[:, 2].min()) < 1e-9 and abs(np.linalg.norm(np.ptp(verts, axis=0)) - 1) < 1e-9
        assert np.all(np.isfinite(asm.world_points()))
