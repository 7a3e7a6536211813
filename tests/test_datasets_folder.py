import json

import numpy as np
import pytest

from assembly_sim.datasets.folder import index_entry, load_assembly, save_assembly, write_index
from assembly_sim.datasets.opener import load_dataset
from assembly_sim.errors import UserError
from tests.common import assert_close, box_stack, box_table


@pytest.fixture
def dataset(tmp_path):
    asms = [box_table(), box_stack(3)]
    for a in asms:
        save_assembly(a, tmp_path / a.id)
    write_index(tmp_path, [index_entry(a, a.id) for a in asms])
    return tmp_path, asms


def test_round_trip(dataset):
    root, asms = dataset
    ds = load_dataset(root)
    assert ds.ids == [a.id for a in asms]
    for a in asms:
        b = ds.get(a.id)
        assert (b.id, b.category, b.groups, b.order) == (a.id, a.category, a.groups, a.order)
        assert_close(b.poses, a.poses, atol=1e-11)
        assert_close(b.canonical_points(), a.canonical_points(), atol=0)
        for pa, pb in zip(a.parts, b.parts, strict=True):
            assert_close(pb.vertices, pa.vertices, atol=1e-8)
            assert (pb.faces == pa.faces).all() and pb.label == pa.label
    assert ds.assembly_dir(asms[0].id) == root / asms[0].id


def test_a_generated_assembly_keeps_its_metadata(tmp_path):
    from assembly_sim.datasets import procedural

    a = procedural.generate("chair", 5)
    b = load_assembly(save_assembly(a, tmp_path / a.id))
    assert b.metadata == a.metadata and b.parts_touch  # refine reads it: no joint allowance


def test_files_are_human_readable(dataset):
    root, asms = dataset
    meta = json.loads((root / asms[0].id / "assembly.json").read_text())
    assert meta["n_parts"] == 5 and len(meta["poses"][0]) == 7
    assert (root / asms[0].id / "parts" / "00.obj").read_text().startswith("v ")
    assert np.load(root / asms[0].id / "points.npy", allow_pickle=False).shape == (5, 1000, 3)


def test_missing_folder(tmp_path):
    with pytest.raises(UserError, match="dataset folder not found"):
        load_dataset(tmp_path / "nope")


def test_unknown_layout(tmp_path):
    with pytest.raises(UserError, match="not a dataset folder"):
        load_dataset(tmp_path)


def test_malformed_index(dataset):
    root, _ = dataset
    (root / "index.json").write_text("{not json")
    with pytest.raises(UserError, match=r"index.json: malformed JSON"):
        load_dataset(root)


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda d: (d / "points.npy").write_bytes((d / "points.npy").read_bytes()[:200]), "truncated"),
        (lambda d: (d / "points.npy").unlink(), "file not found"),
        (lambda d: (d / "parts" / "01.obj").write_text("v 1 2\n"), "malformed OBJ"),
        (lambda d: (d / "parts" / "01.obj").write_text("v nan 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\n"), "NaN"),
        (lambda d: (d / "parts" / "01.obj").write_text("v 0 0 0\n"), "no faces"),
        (lambda d: (d / "assembly.json").write_text('{"id": "x"}'), "missing or malformed field"),
    ],
)
def test_damaged_assembly_gives_one_line_error(dataset, damage, message):
    root, asms = dataset
    folder = root / asms[0].id
    damage(folder)
    with pytest.raises(UserError, match=message) as err:
        load_dataset(root).get(asms[0].id)
    assert "\n" not in str(err.value) and str(folder) in str(err.value)


def test_part_count_above_maximum(dataset):
    root, asms = dataset
    with pytest.raises(UserError, match="exceed the configured maximum of 4"):
        load_assembly(root / asms[0].id, max_parts=4)


@pytest.mark.parametrize(
    "bad_id, problem",
    [
        ("../../x", "path separator"),
        ("/tmp/x", "path separator"),
        ("a\\b", "path separator"),
        ("..", "'..'"),
        ("", "is empty"),
        (".hidden", "starts with '.'"),
        ("a:b", "unsafe in a file name"),
        ("a\nb", "unsafe in a file name"),
        (" x", "white space"),
        (7, "must be strings"),
    ],
)
def test_unsafe_ids_in_the_index_are_one_line_errors(dataset, bad_id, problem):
    root, asms = dataset
    entries = [index_entry(asms[0], asms[0].id)]
    entries[0]["id"] = bad_id
    write_index(root, entries)
    with pytest.raises(UserError, match=problem) as err:
        load_dataset(root)
    assert str(err.value).startswith(f"{root / 'index.json'}: ") and "\n" not in str(err.value)


def test_an_index_id_cannot_make_a_command_write_outside(dataset, tmp_path, capsys):
    from assembly_sim.cli import main

    root, asms = dataset
    entries = [index_entry(a, a.id) for a in asms]
    entries[0]["id"] = "../../x"
    write_index(root, entries)
    outside = root.parent.parent / "x"
    assert not outside.exists()
    assert main(["render", str(root), "--size", "32", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "index.json: entry 0: assembly id '../../x' contains a path separator" in err
    assert err.count("\n") == 1
    assert main(["convert", str(root), "--out", str(tmp_path / "cv"), "--no-progress"]) == 2
    assert not (tmp_path / "cv").exists() and not any((root / a.id / "manual").exists() for a in asms)
    assert not outside.exists()


def test_an_unsafe_id_inside_assembly_json(dataset):
    root, asms = dataset
    meta_path = root / asms[0].id / "assembly.json"
    meta = json.loads(meta_path.read_text())
    meta["id"] = "a/b"
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(UserError, match="assembly id 'a/b' contains a path separator") as err:
        load_assembly(root / asms[0].id)
    assert str(meta_path) in str(err.value)
