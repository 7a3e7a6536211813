"""The ``decompose`` command and :func:`decompose_dataset`."""

import numpy as np
import pytest

from assembly_sim import atomic_io
from assembly_sim.cli import main
from assembly_sim.datasets.folder import index_entry, save_assembly, write_index
from assembly_sim.datasets.opener import load_dataset
from assembly_sim.physics import collision
from assembly_sim.physics.collision import HullCache, decompose_dataset
from assembly_sim.physics.shape import hulls_key
from tests.common import box_stack, box_table
from tests.physics_scenes import l_shape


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


def test_a_fallback_is_used_for_the_run_but_never_cached(tmp_path):
    lm = l_shape()
    cache = HullCache(tmp_path / "c", timeout=0.05)  # CoACD cannot finish: the convex hull stands in
    with pytest.warns(RuntimeWarning, match=r"timed out after 0\.05 s.*not cached"):
        hulls = cache.mesh_hulls(lm.vertices, lm.faces)
    assert len(hulls) == 1 and cache.methods == {"fallback": 1}
    assert cache.mesh_hulls(lm.vertices, lm.faces) is hulls  # this run keeps using it, no second try
    key = cache.key(lm.vertices, lm.faces)
    assert not cache.entry_path(key).exists()
    later = HullCache(tmp_path / "c")  # a later run, with time enough: CoACD runs and its hulls are kept
    real = later.mesh_hulls(lm.vertices, lm.faces)
    assert later.methods == {"coacd": 1} and len(real) >= 2 and later.entry_path(key).exists()


def test_a_fallback_an_older_version_cached_is_not_served(tmp_path):
    lm = l_shape()
    cache = HullCache(tmp_path / "c")
    key = cache.key(lm.vertices, lm.faces)
    (v, f) = collision.convex_hull_of(lm.vertices)
    atomic_io.save_npz(cache.entry_path(key), version=np.array(collision.CACHE_VERSION), key=np.array(key),
                       method=np.array("fallback"), count=np.array(1),
                       checksum=np.array(hulls_key([(v, f)])), v0=v, f0=f)
    assert cache.lookup(key) is None
    assert len(cache.mesh_hulls(lm.vertices, lm.faces)) >= 2 and cache.methods == {"coacd": 1}


def test_a_coacd_crash_warning_shows_what_the_subprocess_wrote(tmp_path):
    lm = l_shape()
    cache = HullCache(tmp_path / "c", params={"no_such_parameter": 1})  # the worker dies on it
    with pytest.warns(RuntimeWarning, match="exited with status 1: TypeError: .*no_such_parameter"):
        cache.mesh_hulls(lm.vertices, lm.faces)
    assert cache.methods == {"fallback": 1} and not list((tmp_path / "c").glob("??/*.npz"))
