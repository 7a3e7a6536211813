"""Soak test: thousands of physics scenes built and torn down, hundreds of assemblies evaluated.

Checks that memory stays flat (no leaked PyBullet clients, bodies, hull caches or records) and that
results do not drift: the same input gives the same answer at the start and at the end of a long
run. Slow (marked ``slow``, not in the default run); sizes come from the environment::

    ASSEMBLY_SIM_SOAK_SCENES       scene build + settle + teardown iterations (default 3000)
    ASSEMBLY_SIM_SOAK_ASSEMBLIES   assemblies evaluated with physics, split over the categories
                                   (default 300)

    ASSEMBLY_SIM_SOAK_SCENES=3000 ASSEMBLY_SIM_SOAK_ASSEMBLIES=300 pytest -m slow tests/test_soak.py -s

Memory is the resident set size (``VmRSS`` of ``/proc/self/status``), sampled about 1000 times
per run (after every judge call of the evaluation), after ``malloc_trim`` hands freed heap pages
back, so the allocator's high-water mark after a large transient array does not read as growth.
Growth is the peak RSS of the last quarter minus the peak of the first quarter: the start-up
allocations (imports, PyBullet's first client) are not counted as a leak but any steady growth
is; a leak of 10 KiB per scene puts about 22 MiB between the two peaks of a 3000-iteration run
and fails the scene bound.

The evaluation caches hulls and part shapes by geometry, by design: up to 4096 meshes
(:class:`~assembly_sim.physics.collision.HullCache`) and 4096 part shapes with their FCL geometry
(:mod:`assembly_sim.physics.shape`), and 4096 repaired part surfaces
(:mod:`assembly_sim.physics.surface`), tens of KiB per distinct procedural assembly until they are
full (a few hundred assemblies). The test shrinks all three to 64 entries so they are full within
the first quarter and what is left to grow is a leak.

One leak is known and is PyBullet's (3.2.7): ``createCollisionShapeArray`` never frees the UTF-8
copy of each of its ``fileNames`` (33 bytes plus the path's length per part of every compound,
i.e. welded, body built). It is what the scene figures show, about 1 KiB per scene; the bounds
leave room for it at the default sizes.
"""

from __future__ import annotations

import ctypes
import json
import os
import time
from collections import OrderedDict

import numpy as np
import pytest

from assembly_sim.datasets import procedural
from assembly_sim.physics.config import PhysicsConfig

pytestmark = pytest.mark.slow

SCENE_GROWTH_BOUND_MIB = 16.0
EVAL_GROWTH_BOUND_MIB = 16.0


def _size(name: str, default: int) -> int:
    value = int(os.environ.get(name, default))
    if value < 8:
        pytest.skip(f"{name}={value} is too small for a soak test (>= 8)")
    return value


try:
    _LIBC = ctypes.CDLL("libc.so.6")
except OSError:  # not glibc: RSS then includes the allocator's free pages
    _LIBC = None


def rss_mib() -> float:
    """Resident set size of this process in MiB (``VmRSS`` of ``/proc/self/status``), trimmed heap."""
    if _LIBC is not None:
        _LIBC.malloc_trim(0)
    with open("/proc/self/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


def quarter_growth(samples: list[float]) -> tuple[float, float, float]:
    """``(peak of the first quarter, peak of the last quarter, their difference)`` in MiB."""
    q = max(1, len(samples) // 4)
    first, last = max(samples[:q]), max(samples[-q:])
    return first, last, last - first


def _report(name: str, figures: dict) -> None:
    print(f"\nsoak {name}: " + json.dumps(figures))


def test_scenes_built_and_torn_down_thousands_of_times_keep_memory_flat(tmp_path):
    from assembly_sim.physics.collision import HullCache
    from assembly_sim.physics.scene import PhysicsScene
    from assembly_sim.physics.stability import settle

    n = _size("ASSEMBLY_SIM_SOAK_SCENES", 3000)
    cache = HullCache(tmp_path / "hulls")
    # Small procedural furniture of every category; each iteration builds one in a new client.
    asms = [procedural.generate(c, s, max_parts=8) for c in procedural.CATEGORIES for s in range(4)]
    hulls = [cache.assembly_hulls(a) for a in asms]
    modes = ("welded", "free")

    def one(k: int) -> np.ndarray:
        a = k % len(asms)
        scene = PhysicsScene(cache.obj_dir)
        try:
            r = settle(hulls[a], asms[a].poses, mode=modes[(k // len(asms)) % 2], seconds=0.1,
                       scene=scene, lower=True, early_stop=False)
        finally:
            scene.close()
        return r.final_poses

    first = [one(k) for k in range(2 * len(asms))]  # every assembly in both modes
    samples: list[float] = []
    every = max(1, n // 1000)  # malloc_trim walks the heap: about 1000 samples whatever n
    t0 = time.perf_counter()
    for k in range(n):
        one(k)
        if k % every == 0 or k == n - 1:
            samples.append(rss_mib())
    wall = time.perf_counter() - t0
    last = [one(k) for k in range(2 * len(asms))]
    identical = all(np.array_equal(a, b) for a, b in zip(first, last, strict=True))
    lo, hi, growth = quarter_growth(samples)
    _report("scenes", {
        "iterations": n, "wall_s": round(wall, 1), "rss_start_mib": round(samples[0], 1),
        "rss_end_mib": round(samples[-1], 1), "rss_max_mib": round(max(samples), 1),
        "first_quarter_peak_mib": round(lo, 1), "last_quarter_peak_mib": round(hi, 1),
        "growth_mib": round(growth, 2), "growth_bytes_per_iteration": round(growth * 2**20 / (0.75 * n)),
        "identical_results": identical,
    })
    assert identical, "the same scene settled differently at the end of the run"
    assert growth < SCENE_GROWTH_BOUND_MIB, f"RSS grew by {growth:.1f} MiB over {n} scenes"


def test_hundreds_of_evaluations_keep_memory_flat_and_results_identical(tmp_path, monkeypatch):
    from assembly_sim.datasets.generation import generate_dataset
    from assembly_sim.datasets.opener import load_dataset
    from assembly_sim.evaluation import assess, pipeline
    from assembly_sim.evaluation.fingerprint import assembly_digest
    from assembly_sim.evaluation.predictions import open_source
    from assembly_sim.physics import collision, shape, surface

    n = _size("ASSEMBLY_SIM_SOAK_ASSEMBLIES", 300)
    monkeypatch.setattr(collision, "_MEMORY_SIZE", 64)  # full early (see the module docstring)
    monkeypatch.setattr(shape, "_MEMO_SIZE", 64)
    monkeypatch.setattr(shape, "_MEMO", OrderedDict())
    monkeypatch.setattr(surface, "_MEMO_BYTES", 4 * 2**20)
    monkeypatch.setattr(surface, "_MEMO", OrderedDict())
    monkeypatch.setenv("ASSEMBLY_SIM_CACHE", str(tmp_path / "hulls"))
    monkeypatch.setattr(assess, "_HULL_CACHE", None)  # this test's cache, one scene for the run
    monkeypatch.setattr(assess, "_SCENE", None)
    per_cat = -(-n // len(procedural.CATEGORIES))
    generate_dataset(tmp_path / "data", procedural.CATEGORIES, per_cat, seed=500, progress=False)
    ds = load_dataset(tmp_path / "data")
    samples: list[float] = []

    def judge(assembly, poses, config, reference=None):
        poses = assembly.poses if poses is None else poses
        # The real judge, in this process (a judge argument keeps run_evaluation serial here).
        out = assess.physics_judge(assembly, poses, config, reference)
        samples.append(rss_mib())
        return out

    source = open_source("noisy:0.02", seed=0)
    options = assess.EvalOptions(physics=True, physics_config=PhysicsConfig(settle_seconds=2.0))
    t0 = time.perf_counter()
    summary = pipeline.run_evaluation(ds, source, tmp_path / "eval", options, judge=judge, progress=False)
    wall = time.perf_counter() - t0
    run_samples = list(samples)  # the checks below judge a few more times
    assert summary["n_evaluated"] == len(ds) and not summary["failed"]
    records = {r["id"]: r for r in (json.loads(line) for line in open(tmp_path / "eval" / "results.jsonl"))}
    # The first assemblies of the run, evaluated again at its end, give the very same record.
    again = {}
    for asm_id in ds.ids[:3]:
        asm = ds.get(asm_id)
        rec, _ = assess.evaluate_assembly(asm, source.predict(asm), options, judge)
        again[asm_id] = {**rec, "assembly_sha256": assembly_digest(asm)}  # the run adds the digest
    identical = all(again[k] == records[k] for k in again)
    gt_source = open_source("gt")
    gt_first, _ = assess.evaluate_assembly(ds.get(ds.ids[0]), gt_source.predict(ds.get(ds.ids[0])),
                                             options, judge)
    identical_gt = gt_first["physics"]["prediction"] == records[ds.ids[0]]["physics"]["ground_truth"]
    lo, hi, growth = quarter_growth(run_samples)
    _report("evaluation", {
        "assemblies": len(ds), "judge_calls": len(run_samples), "wall_s": round(wall, 1),
        "rss_start_mib": round(run_samples[0], 1), "rss_end_mib": round(run_samples[-1], 1),
        "rss_max_mib": round(max(run_samples), 1), "first_quarter_peak_mib": round(lo, 1),
        "last_quarter_peak_mib": round(hi, 1), "growth_mib": round(growth, 2),
        "identical_results": identical, "identical_ground_truth": identical_gt,
    })
    assert identical, "an assembly evaluated again at the end of the run gave another record"
    assert identical_gt, "the ground truth judged again gave another physics record"
    assert growth < EVAL_GROWTH_BOUND_MIB, f"RSS grew by {growth:.1f} MiB over {len(ds)} assemblies"
