"""Benchmark the physics judge on one CPU core with a warm hull cache.

Per assembly (procedural furniture, ground truth and noisy poses): the FCL check (proximity
query + interpenetration + contact graph), welded settling, free settling, and the whole
``judge_assembly`` (default, and ``fast=True``, where free settling stops at the first displaced
part). Each figure is the median of ``--repeats`` runs.

    python scripts/bench_physics.py --per-category 4 --repeats 3

``--solver`` instead compares solver settings with the scene's (pyramid friction, 50 iterations)
against the noise floor of the simulation itself (the same poses shifted by 1e-7): the exact
friction cone, 30 iterations, a solver residual threshold of 1e-4. Per setting: judge time,
welded/free stability rates and how many verdicts it flips, over ground-truth and noisy poses of
every assembly with at least 6 parts among the first 20 seeds per category.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from assembly_sim import pose as P  # noqa: E402
from assembly_sim.physics import scene as scene_module  # noqa: E402
from assembly_sim.physics.collision import HullCache  # noqa: E402
from assembly_sim.physics.contact import graph_from_proximity  # noqa: E402
from assembly_sim.physics.interpenetration import penetration_from_proximity  # noqa: E402
from assembly_sim.physics.judge import judge_assembly  # noqa: E402
from assembly_sim.physics.proximity import proximity  # noqa: E402
from assembly_sim.physics.scene import PhysicsScene  # noqa: E402
from assembly_sim.physics.shape import part_shapes  # noqa: E402
from assembly_sim.physics.stability import lower_to_ground, settle  # noqa: E402


def _assemblies(per_category: int, min_parts: int) -> list:
    from assembly_sim.datasets.procedural import CATEGORIES, generate

    out = []
    for category in CATEGORIES:
        found, seed = 0, 0
        while found < per_category and seed < 200:
            try:
                asm = generate(category, seed)
            except ValueError:
                break  # category without templates yet
            seed += 1
            if asm.n_parts >= min_parts:
                out.append(asm)
                found += 1
    return out


def _noisy(poses: np.ndarray, rng: np.random.Generator, sigma_t: float, sigma_r: float) -> np.ndarray:
    out = poses.copy()
    out[:, :3] += rng.normal(0, sigma_t, (len(out), 3))
    turn = P.axis_angle_to_quat(rng.normal(0, sigma_r, (len(out), 3)))
    out[:, 3:] = P.normalize_quat(P.quat_multiply(turn, out[:, 3:]))
    return out


def _median_ms(fn, repeats: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        result = fn()
        times.append(1e3 * (time.perf_counter() - t))
    return statistics.median(times), result


def _bench_one(a, poses: np.ndarray, kind: str, cache: HullCache, scene: PhysicsScene, repeats: int) -> tuple:
    """Time the pieces of the judge on one posed assembly; print a row; return the times (ms)."""
    hulls = cache.assembly_hulls(a)
    shapes = part_shapes(hulls)
    low = lower_to_ground(shapes, poses)

    def fcl_check():
        prox = proximity(shapes, low)
        return penetration_from_proximity(shapes, prox), graph_from_proximity(prox)

    t_fcl, (_, graph) = _median_ms(fcl_check, repeats)
    edges = graph.edges
    t_w, welded = _median_ms(lambda: settle(hulls, low, "welded", weld_pairs=edges, scene=scene), repeats)
    t_f, free = _median_ms(lambda: settle(hulls, low, "free", scene=scene), repeats)
    t_j, rec = _median_ms(lambda: judge_assembly(a, poses, cache=cache, scene=scene), repeats)
    t_fast, _ = _median_ms(lambda: judge_assembly(a, poses, cache=cache, scene=scene, fast=True), repeats)
    verdict = "".join([
        "I" if rec["interpenetrating_pairs"] else "-",
        "C" if rec["connected"] else "-",
        "R" if rec["rooted"] else "-",
        "W" if rec["welded_stable"] else "-",
        "F" if rec["free_stable"] else "-",
    ])
    n_hulls = sum(len(h) for h in hulls)
    print(f"{a.id[:28]:28s} {kind:5s} {a.n_parts:3d} {n_hulls:5d} {t_fcl:6.1f} {t_w:7.1f} {t_f:7.1f} "
          f"{t_j:7.1f} {t_fast:7.1f}  {welded.steps:4d}/{free.steps:<4d} {verdict}")
    return t_fcl, t_w, t_f, t_j, t_fast


SOLVER_VARIANTS = (  # (label, PyBullet engine parameters over the scene's, pose shift)
    ("poses + 1e-7 (noise floor)", {}, 1e-7),
    ("exact friction cone", {"enableConeFriction": 1}, 0.0),
    ("30 solver iterations", {"numSolverIterations": 30}, 0.0),
    ("solver residual 1e-4", {"solverResidualThreshold": 1e-4}, 0.0),
)


def _solver_study(cache: HullCache, sigma: float) -> None:
    """Print how each solver variant, and a 1e-7 shift of the poses, changes the judge's verdicts
    against the scene's own settings."""
    import pybullet as pb

    from assembly_sim.datasets.procedural import CATEGORIES, generate

    asms = [a for c in CATEGORIES for s in range(20) if (a := generate(c, s)).n_parts >= 6]
    rng = np.random.default_rng(0)
    posed = [(a, p) for a in asms for p in (a.poses, _noisy(a.poses, rng, sigma, 0.0))]
    set_parameters = pb.setPhysicsEngineParameter

    def run(extra: dict, shift: float) -> tuple[float, list[dict]]:
        def patched(**kw):  # the scene sets its solver in one call; add the variant's parameters
            return set_parameters(**{**kw, **extra} if "numSolverIterations" in kw else kw)

        scene_module.pb.setPhysicsEngineParameter = patched
        try:
            scene = PhysicsScene(cache.obj_dir)
            t = time.perf_counter()
            recs = []
            for a, p in posed:
                p = p.copy()
                p[:, 0] += shift
                recs.append(judge_assembly(a, p, cache=cache, scene=scene))
            scene.close()
        finally:
            scene_module.pb.setPhysicsEngineParameter = set_parameters
        return 1e3 * (time.perf_counter() - t) / len(posed), recs

    base_ms, base = run({}, 0.0)
    print(f"{len(posed)} posed assemblies ({len(asms)} assemblies, ground truth and sigma {sigma} noise)")
    head = f"{'ms/judge':>8s} {'welded':>7s} {'flips':>5s} {'free':>7s} {'flips':>5s} {'|d max_disp|':>12s}"
    print(f"{'setting':28s} {head}")
    for label, extra, shift in (("scene default (reference)", {}, 0.0), *SOLVER_VARIANTS):
        ms, recs = (base_ms, base) if label.startswith("scene default") else run(extra, shift)
        cols = []
        for key in ("welded_stable", "free_stable"):
            rate = np.mean([r[key] for r in recs])
            flips = sum(r[key] != b[key] for r, b in zip(recs, base, strict=True))
            cols.append(f"{rate:7.3f} {flips:5d}")
        d = np.mean([abs(r["max_displacement"] - b["max_displacement"])
                     for r, b in zip(recs, base, strict=True)])
        print(f"{label:28s} {ms:8.1f} {cols[0]} {cols[1]} {d:12.4f}")


def main() -> int:
    """Run the benchmark and print one row per (assembly, poses) and a summary."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--per-category", type=int, default=4, help="assemblies per category")
    ap.add_argument("--min-parts", type=int, default=10, help="smallest part count benchmarked")
    ap.add_argument("--repeats", type=int, default=3, help="runs per figure (median)")
    ap.add_argument("--sigma", type=float, default=0.05, help="translation noise of the noisy poses")
    ap.add_argument("--sigma-rot", type=float, default=0.1, help="rotation noise (radians)")
    ap.add_argument("--cache", default=None, help="hull cache folder (default: a temporary one)")
    ap.add_argument("--solver", action="store_true", help="compare solver settings against the noise floor")
    args = ap.parse_args()

    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {0})
    tmp = tempfile.TemporaryDirectory(prefix="bench-physics-")
    cache = HullCache(args.cache or tmp.name)
    if args.solver:
        _solver_study(cache, args.sigma)
        tmp.cleanup()
        return 0
    scene = PhysicsScene(cache.obj_dir)
    asms = _assemblies(args.per_category, args.min_parts)
    t = time.perf_counter()
    for a in asms:
        cache.assembly_hulls(a)
    print(f"{len(asms)} assemblies; cold cache fill {time.perf_counter() - t:.2f} s "
          f"({cache.misses} distinct meshes, {dict(cache.methods)})")
    judge_assembly(asms[0], cache=cache, scene=scene)  # warm-up: PyBullet loads the OBJs once

    rng = np.random.default_rng(0)
    print(f"{'assembly':28s} {'poses':5s} {'N':>3s} {'hulls':>5s} {'fcl':>6s} {'welded':>7s} {'free':>7s} "
          f"{'judge':>7s} {'fast':>7s}  steps w/f  verdict")
    rows = []
    for a in asms:
        for kind, poses in (("gt", a.poses), ("noisy", _noisy(a.poses, rng, args.sigma, args.sigma_rot))):
            rows.append((kind, a.n_parts, *_bench_one(a, poses, kind, cache, scene, args.repeats)))
    print("\nverdict letters: I interpenetrating, C connected, R rooted, W welded-stable, F free-stable")
    print("times in ms, median of", args.repeats, "runs, one core")
    for kind in ("gt", "noisy"):
        sel = [r for r in rows if r[0] == kind]
        if not sel:
            continue
        cols = np.array([r[2:] for r in sel])
        big = np.array([r[2:] for r in sel if r[1] >= 18]) if any(r[1] >= 18 for r in sel) else None
        print(f"{kind:5s} mean over {len(sel)}: fcl {cols[:, 0].mean():.1f}  welded {cols[:, 1].mean():.1f}  "
              f"free {cols[:, 2].mean():.1f}  judge {cols[:, 3].mean():.1f}  fast {cols[:, 4].mean():.1f}")
        if big is not None:
            print(f"      18-20 parts ({len(big)}): judge {big[:, 3].mean():.1f}  "
                  f"fast {big[:, 4].mean():.1f}")
    scene.close()
    tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
