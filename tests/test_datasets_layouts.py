"""Loaders for the public layouts, on tiny fixtures written here in those layouts."""

import json

import numpy as np
import pytest

from assembly_sim import pose as P
from assembly_sim.datasets.layouts import Y_UP_TO_Z_UP
from assembly_sim.datasets.opener import load_dataset
from assembly_sim.errors import UserError
from assembly_sim.geometry.obj import write_obj
from tests.common import assert_close, box_table

Z_UP_TO_Y_UP = Y_UP_TO_Z_UP.T


def _ply(path, pts):
    props = "property float x\nproperty float y\nproperty float z\n"
    head = f"ply\nformat ascii 1.0\nelement vertex {len(pts)}\n{props}end_header\n"
    path.write_text(head + "\n".join(f"{x} {y} {z}" for x, y, z in pts) + "\n")


def write_manualpa_fixture(root, asm, shape_id="1042"):
    """The Manual-PA release layout: normalised parts, Y-up camera-frame poses per view and step."""
    d = root / "data" / shape_id
    (d / "objs_normalized").mkdir(parents=True)
    (d / "point_clouds_normalized").mkdir()
    meta, poses_y = {}, {}
    for i, part in enumerate(asm.parts):
        pid = str(i)
        write_obj(d / "objs_normalized" / f"{pid}.obj", part.vertices, part.faces)
        _ply(d / "point_clouds_normalized" / f"{pid}.ply", part.points)
        m = P.pose_to_matrix(asm.poses[i])
        m[:3, :3] = Z_UP_TO_Y_UP @ m[:3, :3]
        m[:3, 3] = Z_UP_TO_Y_UP @ m[:3, 3] + [0.0, 0.0, -2.0]  # the camera sits 2 units away
        poses_y[pid] = P.matrix_to_pose(m).tolist()
        group = next(g for g in asm.groups if i in g)
        meta[pid] = {"similar_parts": [str(k) for k in group], "bbox_size": np.ptp(part.vertices, 0).tolist()}
    order_ids = [str(i) for i in asm.order]
    steps = {str(s): {p: poses_y[p] for p in order_ids[: s + 1]} for s in range(len(order_ids))}
    (d / "meta.json").write_text(json.dumps(meta))
    (d / "order.json").write_text(json.dumps(order_ids))
    (d / "poses.json").write_text(json.dumps({"0": steps}))
    return d


def write_ikea_fixture(root, asm, category="Table", name="lack"):
    """The IKEA-Manual layout: main_data.json plus assembled, Y-up part OBJs."""
    d = root / "parts" / category / name
    d.mkdir(parents=True)
    for i in range(asm.n_parts):
        write_obj(d / f"{i:02d}.obj", asm.world_vertices(i) @ Z_UP_TO_Y_UP.T, asm.parts[i].faces)
    entry = {
        "category": category,
        "name": name,
        "parts_ct": asm.n_parts,
        "steps": [{"parts": ["1,2", "0"], "connections": [["1,2", "0"]], "page_id": 3, "step_id": 1}],
        "connection_relation": [[0, i] for i in range(1, asm.n_parts)],
        "geometric_equivalence_relation": [g for g in asm.groups if len(g) > 1],
        "assembly_tree": [],
    }
    (root / "main_data.json").write_text(json.dumps([entry]))
    return d


def test_manualpa_layout(tmp_path):
    asm = box_table()
    write_manualpa_fixture(tmp_path, asm)
    ds = load_dataset(tmp_path)
    assert ds.layout == "manual-pa" and ds.ids == ["1042"]
    got = ds[0]
    assert got.groups == asm.groups and got.order == asm.order
    # The assembled shape comes back in the Z-up world frame, point for point.
    assert_close(got.world_points(), asm.world_points(), atol=1e-5)
    with pytest.raises(UserError, match="read-only"):
        ds.assembly_dir("1042")


def test_ikea_layout(tmp_path):
    asm = box_table()
    write_ikea_fixture(tmp_path, asm)
    ds = load_dataset(tmp_path)
    assert ds.layout == "ikea-manual" and ds.ids == ["table_lack"]
    got = ds[0]
    assert got.category == "table" and got.groups == asm.groups
    assert got.metadata["connection_relation"][0] == [0, 1]
    v_got, _, _ = got.world_mesh()
    v_ref, _, _ = asm.world_mesh()
    assert_close(v_got, v_ref, atol=1e-6)


def test_manualpa_bad_order_file(tmp_path):
    d = write_manualpa_fixture(tmp_path, box_table())
    (d / "order.json").write_text('["0", "1"]')
    with pytest.raises(UserError, match="order.json does not list exactly"):
        load_dataset(tmp_path)[0]


def test_ikea_missing_parts(tmp_path):
    (tmp_path / "main_data.json").write_text(json.dumps([{"category": "Chair", "name": "ivar"}]))
    with pytest.raises(UserError, match="no part OBJs"):
        load_dataset(tmp_path)[0]


def test_convert_command_writes_project_layout(tmp_path, capsys):
    from assembly_sim.cli import main

    asm = box_table()
    write_manualpa_fixture(tmp_path / "src", asm)
    assert main(["convert", str(tmp_path / "src"), "--out", str(tmp_path / "out")]) == 0
    ds = load_dataset(tmp_path / "out")
    assert ds.layout == "assembly-sim-dataset" and ds.ids == ["1042"]
    assert_close(ds[0].world_points(), asm.world_points(), atol=1e-5)
    assert ds.assembly_dir("1042").is_dir()
    # A rerun keeps what is there.
    assert main(["convert", str(tmp_path / "src"), "--out", str(tmp_path / "out")]) == 0


def test_convert_bad_source_is_one_line_error(tmp_path, capsys):
    from assembly_sim.cli import main

    assert main(["convert", str(tmp_path / "missing"), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "dataset folder not found" in err


@pytest.mark.parametrize("name", ["../../x", "a/b", "..", ""])
def test_ikea_names_that_leave_parts_are_refused(tmp_path, name):
    (tmp_path / "main_data.json").write_text(json.dumps([{"category": "Chair", "name": name}]))
    with pytest.raises(UserError, match="is not a folder name") as err:
        load_dataset(tmp_path)
    assert str(err.value).startswith(str(tmp_path / "main_data.json"))


def test_ikea_ids_are_made_safe_and_entries_count_parts(tmp_path):
    asm = box_table()
    write_ikea_fixture(tmp_path, asm, category="Table", name="lack: v2")
    ds = load_dataset(tmp_path)
    assert ds.ids == ["table_lack__v2"] and ds.entries[0]["n_parts"] == asm.n_parts
    assert ds[0].id == "table_lack__v2"


def test_manualpa_entries_count_parts_without_reading_them(tmp_path):
    d = write_manualpa_fixture(tmp_path, box_table())
    (d / "meta.json").write_text("{broken")
    ds = load_dataset(tmp_path)  # lists shapes without parsing them
    assert ds.entries[0]["n_parts"] == 5
    with pytest.raises(UserError, match="malformed JSON"):
        ds[0]
