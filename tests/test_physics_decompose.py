"""The ``decompose`` command and :func:`decompose_dataset`."""

import numpy as np
import pytest

from assembly_sim.cli import main
from assembly_sim.datasets.folder import index_entry, save_assembly, write_index
from assembly_sim.datasets.opener import load_dataset
from assembly_sim.physics import collision
from assembly_sim.physics.collision import HullCache, decompose_dataset
from tests.common import box_stack, box_table


@pytest.fixture
def dataset(tmp_path):
    asms = [box_table(), box_stack(3), box_table(leg="cylinder")]
    root = tmp_path / "data"
    for a in asms:
        a.id = f"{a.id}_{a.parts[1].vertices.shape[0]}"
        save_assembly(a, root / a.id)
    write_index(root, [index_entry(a, a.id) for a in asms])
    return root


def test_decompose_dataset_then_all_hits(dataset, tmp_path, monkeypatch):
    ds = load_dataset(dataset)
    s = decompose_dataset(ds, HullCache(tmp_path / "c"), workers=2, progress=False)
    assert s["assemblies"] == 3 and s["parts"] == 13 and s["failed"] == []
    assert s["misses"] >= 4 and s["methods"] == {"convex": s["misses"]}

    monkeypatch.setattr(collision, "decompose_meshes", lambda *a, **k: pytest.fail("decomposed again"))
    again = decompose_dataset(ds, HullCache(tmp_path / "c"), progress=False)
    assert s["misses"] == 4  # top, box leg, cube, cylinder leg (the two tables share their top)
    assert again["misses"] == 0 and again["hits"] == s["hits"] + s["misses"]


def test_decompose_command(dataset, tmp_path, capsys):
    cache_dir = tmp_path / "cache"
    args = ["decompose", str(dataset), "--cache", str(cache_dir), "--workers", "2", "--no-progress"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "3 assemblies, 13 parts" in out and "decomposed" in out
    assert list(cache_dir.glob("*/*.npz")) and list((cache_dir / "obj").glob("*.obj"))


def test_decompose_command_survives_a_damaged_cache(dataset, tmp_path, capsys):
    cache_dir = tmp_path / "cache"
    main(["decompose", str(dataset), "--cache", str(cache_dir), "--no-progress"])
    for entry in cache_dir.glob("*/*.npz"):
        entry.write_bytes(b"garbage")
    assert main(["decompose", str(dataset), "--cache", str(cache_dir), "--no-progress"]) == 0
    ds = load_dataset(dataset)
    cache = HullCache(cache_dir)
    for a in ds:
        for part in a.parts:
            assert cache.lookup(cache.key(part.vertices, part.faces)) is not None
    assert np.isfinite(cache.part_hulls(ds[0].parts[0])[0][0]).all()


def test_decompose_command_user_errors(tmp_path, capsys):
    assert main(["decompose", str(tmp_path / "missing")]) == 2
    assert "dataset folder not found" in capsys.readouterr().err
    assert main(["decompose", str(tmp_path), "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err
