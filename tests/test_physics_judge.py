import json

import numpy as np
import pytest

from assembly_sim.physics import collision
from assembly_sim.physics.collision import HullCache
from assembly_sim.physics.judge import judge_assembly
from assembly_sim.physics.record import RECORD_KEYS
from assembly_sim.physics.scene import PhysicsScene
from tests.common import box_stack, box_table
from tests.physics_scenes import noisy_poses


@pytest.fixture
def cache(tmp_path):
    return HullCache(tmp_path / "hulls")


@pytest.fixture
def scene(cache):
    s = PhysicsScene(cache.obj_dir)
    yield s
    s.close()


def _procedural(category: str, seed: int):
    procedural = pytest.importorskip("assembly_sim.datasets.procedural")
    try:
        return procedural.generate(category, seed)
    except ValueError as err:  # a category whose templates are not written yet
        pytest.skip(f"procedural {category} not available: {err}")


def test_ground_truth_table_record(cache, scene):
    rec = judge_assembly(box_table(), cache=cache, scene=scene)
    assert set(RECORD_KEYS) <= set(rec)
    json.dumps(rec, allow_nan=False)  # plain JSON types only
    assert rec["interpenetrating_pairs"] == [] and rec["max_penetration_depth"] < 1e-9
    assert rec["max_overlap_fraction"] == 0.0
    assert rec["connected"] and rec["rooted"] and rec["welded_stable"] and rec["free_stable"]
    assert rec["displaced_parts"] == [] and rec["max_displacement"] < 0.005
    assert not rec["exploded"] and len(rec["final_poses_free"]) == 5 and len(rec["final_poses_free"][0]) == 7
    assert rec["welded_components"] == [[0, 1, 2, 3, 4]]


@pytest.mark.parametrize("category,seed", [("chair", 1), ("chair", 3), ("table", 0), ("storage", 0)])
def test_ground_truth_procedural_furniture(cache, scene, category, seed):
    asm = _procedural(category, seed)
    rec = judge_assembly(asm, cache=cache, scene=scene)
    assert rec["interpenetrating_pairs"] == [], rec["interpenetrating_pairs"]
    assert rec["connected"] and rec["rooted"] and rec["welded_stable"], rec


def test_noisy_poses_raise_flags(cache, scene):
    rng = np.random.default_rng(0)
    assemblies = [box_table(), box_table(leg="cylinder"), box_stack(3)]
    fired = 0
    for asm in assemblies:
        for _ in range(2):
            noisy = noisy_poses(asm.poses, rng, 0.05, 0.1)
            rec = judge_assembly(asm, noisy, cache=cache, scene=scene, fast=True)
            fired += bool(rec["interpenetrating_pairs"] or not rec["welded_stable"] or not rec["rooted"])
    assert fired >= 5  # of 6


@pytest.mark.parametrize("category", ["chair", "table", "storage"])
def test_noisy_procedural_furniture_raises_flags(cache, scene, category):
    rng = np.random.default_rng(1)
    fired = 0
    for seed in range(3):
        asm = _procedural(category, seed)
        rec = judge_assembly(asm, noisy_poses(asm.poses, rng, 0.05, 0.1), cache=cache, scene=scene, fast=True)
        fired += bool(rec["interpenetrating_pairs"] or not rec["welded_stable"] or not rec["rooted"])
    assert fired >= 2  # of 3


def test_lifted_assembly_is_lowered_first(cache, scene):
    asm = box_table()
    lifted = asm.poses.copy()
    lifted[:, 2] += 0.3
    rec = judge_assembly(asm, lifted, cache=cache, scene=scene)
    assert rec["lowered_by"] == pytest.approx(0.3, abs=1e-9)
    assert rec["rooted"] and rec["welded_stable"] and rec["free_stable"]
    assert np.allclose(np.array(rec["start_poses"])[:, 2], asm.poses[:, 2])


def test_deterministic_and_cache_hit(cache, scene, monkeypatch):
    asm = box_table()
    poses = noisy_poses(asm.poses, np.random.default_rng(3), 0.03, 0.05)
    first = judge_assembly(asm, poses, cache=cache, scene=scene)

    def fail(*args, **kwargs):
        raise AssertionError("decomposed on a warm cache")

    monkeypatch.setattr(collision, "decompose_meshes", fail)
    second = judge_assembly(asm, poses, cache=HullCache(cache.root), scene=PhysicsScene(cache.obj_dir))
    assert first == second


def test_fast_mode_keeps_the_verdict(cache, scene):
    asm = box_table()
    poses = asm.poses.copy()
    poses[0, 2] += 0.2  # the top hovers: it falls onto the legs
    full = judge_assembly(asm, poses, cache=cache, scene=scene)
    fast = judge_assembly(asm, poses, cache=cache, scene=scene, fast=True)
    for key in ("interpenetrating_pairs", "connected", "rooted", "welded_stable", "free_stable"):
        assert full[key] == fast[key], key
    assert not fast["free_stable"] and fast["free_truncated"] and not full["free_truncated"]
    assert fast["settle_steps_free"] < full["settle_steps_free"]
    assert fast["max_displacement"] <= full["max_displacement"] + 1e-9


def test_bad_poses_raise(cache, scene):
    asm = box_table()
    with pytest.raises(ValueError, match="expected 5 poses"):
        judge_assembly(asm, asm.poses[:3], cache=cache, scene=scene)
    bad = asm.poses.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        judge_assembly(asm, bad, cache=cache, scene=scene)
