import warnings

import numpy as np
import pytest
import trimesh

from assembly_sim.physics import collision
from assembly_sim.physics.collision import (
    HullCache,
    concavity,
    decompose_mesh,
    decompose_meshes,
    simple_hulls,
)
from tests.common import box_table
from tests.physics_scenes import l_shape


def _volume(hulls):
    return sum(trimesh.Trimesh(v, f, process=False).volume for v, f in hulls)


def _same(a, b):
    if len(a) != len(b):
        return False
    return all(np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1]) for x, y in zip(a, b, strict=True))


def _no_coacd(monkeypatch):
    def fail(*args, **kwargs):
        raise AssertionError("CoACD must not run")

    monkeypatch.setattr(collision, "_run_coacd_subprocess", fail)


def test_convex_meshes_skip_coacd(monkeypatch):
    _no_coacd(monkeypatch)
    box = trimesh.creation.box((0.3, 0.2, 0.1))
    cyl = trimesh.creation.cylinder(0.05, 0.5)
    (bh, bm), (ch, cm) = decompose_meshes([(box.vertices, box.faces), (cyl.vertices, cyl.faces)])
    assert bm == cm == "convex" and len(bh) == len(ch) == 1
    assert _volume(bh) == pytest.approx(0.006, rel=1e-9)
    assert _volume(ch) == pytest.approx(cyl.volume, rel=1e-9)
    v, f = bh[0]
    assert v.dtype == np.float64 and f.dtype == np.int64 and v.shape[1] == f.shape[1] == 3


def test_near_convex_parts_and_convex_pieces_need_no_coacd():
    box = trimesh.creation.box((1, 1, 1))
    assert concavity(box.vertices, box.faces) == pytest.approx(0.0, abs=1e-12)
    assert simple_hulls(box.vertices, box.faces[:-1])[1] == "convex"  # open: still its own hull
    lm = l_shape()
    assert concavity(lm.vertices, lm.faces, lm.sample(2000, seed=0)) > 0.05  # the notch
    assert simple_hulls(lm.vertices, lm.faces) is None
    # Two separate bars in one part (a frame of pieces): one hull each.
    a, b = trimesh.creation.box((0.4, 0.1, 0.1)), trimesh.creation.box((0.1, 0.4, 0.1))
    b.apply_translation((0.5, 0.5, 0.0))
    two = trimesh.util.concatenate([a, b])
    hulls, method = simple_hulls(two.vertices, two.faces)
    assert method == "pieces" and len(hulls) == 2
    assert _volume(hulls) == pytest.approx(a.volume + b.volume, rel=1e-9)


def test_concave_mesh_goes_through_coacd():
    lm = l_shape()
    hulls = decompose_mesh(lm.vertices, lm.faces)
    assert len(hulls) >= 2
    # The hulls cover the L without filling its notch (the notch is 0.3 x 0.3 x 0.1 = 0.009).
    assert _volume(hulls) == pytest.approx(lm.volume, rel=0.05)
    # Same seed, same hulls.
    again = decompose_mesh(lm.vertices, lm.faces)
    assert _same(hulls, again)


def test_coacd_crash_falls_back_to_convex_hull():
    lm = l_shape()
    with pytest.warns(RuntimeWarning, match="CoACD failed"):
        # An unknown parameter makes the worker process die: isolation keeps this process alive.
        hulls = decompose_mesh(lm.vertices, lm.faces, params={"no_such_parameter": 1})
    assert len(hulls) == 1
    assert _volume(hulls) == pytest.approx(trimesh.Trimesh(lm.vertices).convex_hull.volume, rel=1e-9)


def test_coacd_timeout_falls_back():
    lm = l_shape()
    with pytest.warns(RuntimeWarning, match="CoACD failed"):
        hulls = decompose_mesh(lm.vertices, lm.faces, timeout=0.01)
    assert len(hulls) == 1


def test_cache_hit_does_not_run_coacd(tmp_path, monkeypatch):
    lm = l_shape()
    first = HullCache(tmp_path).mesh_hulls(lm.vertices, lm.faces)
    _no_coacd(monkeypatch)
    monkeypatch.setattr(collision, "decompose_meshes", lambda *a, **k: pytest.fail("decomposed on a hit"))
    cache = HullCache(tmp_path)  # fresh memory: the hit comes from disk
    second = cache.mesh_hulls(lm.vertices, lm.faces)
    assert (cache.hits, cache.misses) == (1, 0)
    assert _same(first, second)


def test_key_depends_on_mesh_and_parameters(tmp_path):
    box = trimesh.creation.box((1, 1, 1))
    a = HullCache(tmp_path)
    b = HullCache(tmp_path, params={"threshold": 0.2})
    assert a.key(box.vertices, box.faces) != b.key(box.vertices, box.faces)
    assert a.key(box.vertices, box.faces) != a.key(box.vertices * 1.01, box.faces)
    assert a.key(box.vertices, box.faces) == HullCache(tmp_path / "other").key(box.vertices, box.faces)


def test_identical_parts_decomposed_once(tmp_path):
    cache = HullCache(tmp_path)
    hulls = cache.assembly_hulls(box_table())
    assert len(hulls) == 5 and cache.misses == 2  # the top, and one leg shared by four parts
    assert all(h is hulls[1] for h in hulls[2:])


def test_corrupt_entry_is_recomputed(tmp_path):
    box = trimesh.creation.box((0.5, 0.2, 0.1))
    cache = HullCache(tmp_path)
    good = cache.mesh_hulls(box.vertices, box.faces)
    path = cache.entry_path(cache.key(box.vertices, box.faces))
    path.write_bytes(path.read_bytes()[:40])  # truncated, as by a crash without atomic writes
    fresh = HullCache(tmp_path)
    again = fresh.mesh_hulls(box.vertices, box.faces)
    assert fresh.misses == 1 and np.array_equal(again[0][0], good[0][0])
    assert HullCache(tmp_path).lookup(cache.key(box.vertices, box.faces)) is not None  # rewritten whole


def test_entry_with_wrong_checksum_is_rejected(tmp_path):
    box = trimesh.creation.box((0.5, 0.2, 0.1))
    cache = HullCache(tmp_path)
    cache.mesh_hulls(box.vertices, box.faces)
    key = cache.key(box.vertices, box.faces)
    with np.load(cache.entry_path(key), allow_pickle=False) as data:
        arrays = dict(data)
    arrays["v0"] = arrays["v0"] * 2.0
    np.savez(cache.entry_path(key), **arrays)
    assert HullCache(tmp_path).lookup(key) is None


def test_unwritable_root_still_returns_hulls(tmp_path):
    root = tmp_path / "file"
    root.write_text("not a folder")
    box = trimesh.creation.box((0.5, 0.2, 0.1))
    cache = HullCache(root)
    with pytest.warns(RuntimeWarning, match="cannot write the hull cache"):
        hulls = cache.mesh_hulls(box.vertices, box.faces)
    assert len(hulls) == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert cache.mesh_hulls(box.vertices, box.faces) is hulls  # served from memory, no new warning


def test_obj_has_one_group_per_hull(tmp_path):
    from assembly_sim.physics.shape import hulls_key

    lm = l_shape()
    cache = HullCache(tmp_path)
    hulls = cache.mesh_hulls(lm.vertices, lm.faces)
    text = (cache.obj_dir / f"{hulls_key(hulls)}.obj").read_text()
    assert text.count("\no ") + text.startswith("o ") == len(hulls)
    assert text.count("\nv ") == sum(len(v) for v, _ in hulls)


def test_default_root_follows_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("ASSEMBLY_SIM_CACHE", str(tmp_path / "c"))
    assert HullCache().root == tmp_path / "c"


def test_cache_pickles(tmp_path):
    import pickle

    cache = HullCache(tmp_path)
    box = trimesh.creation.box((0.5, 0.2, 0.1))
    cache.mesh_hulls(box.vertices, box.faces)
    clone = pickle.loads(pickle.dumps(cache))
    assert clone.root == cache.root and clone.lookup(cache.key(box.vertices, box.faces)) is not None


def _fill(root: str) -> int:
    from tests.physics_scenes import l_shape

    lm = l_shape()
    cache = HullCache(root)
    return len(cache.mesh_hulls(lm.vertices, lm.faces)) + len(cache.assembly_hulls(box_table()))


def test_processes_fill_one_cache_at_once(tmp_path):
    import multiprocessing as mp

    # spawn, as the package's own pools: a fork after earlier tests started torch's and
    # OpenMP's threads can leave the child waiting on a lock forever (it hung a CI run once).
    with mp.get_context("spawn").Pool(2) as pool:
        counts = pool.map(_fill, [str(tmp_path)] * 2)
    assert counts[0] == counts[1] >= 7
    cache = HullCache(tmp_path)
    lm = l_shape()
    assert cache.lookup(cache.key(lm.vertices, lm.faces)) is not None
    assert not list(tmp_path.rglob("*.tmp"))  # no temporary file left behind
