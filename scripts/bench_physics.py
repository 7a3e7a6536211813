"""Benchmark the physics judge.

Procedural furniture (default), on one CPU core with a warm hull cache: per assembly, ground
truth and noisy poses, the surface query (interpenetration and contact), the static checks
(jointed and welded), free settling and the whole judge (every mode), each the median of
``--repeats`` runs; the summary gives the 18-20-part assemblies apart (the target: at most 150 ms
for the whole judge).

    python scripts/bench_physics.py --per-category 4 --repeats 3

``--real DIR`` instead times the whole CLI on real products (a parts tree such as
``../shared/data/ikea-parts``), one product at a time: ``assembly-sim evaluate PRODUCT
--predictions noisy:0.01 --workers 2`` with an empty hull cache (cold), then again with the
cache it filled (warm); then every product in one warm run, per product. Ground truth and
prediction are judged. Targets: cold at most 15 s a product, warm at most 1.5 s a product.

    python scripts/bench_physics.py --real ../shared/data/ikea-parts

``--solver`` compares simulation settings of the free mode (exact friction cone, 30 solver
iterations) with the default against the simulation's own noise floor (the same poses shifted
by 1e-7): judge time, free-stable rate and verdicts flipped.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from assembly_sim.evaluation.predictions import noisy_poses  # noqa: E402
from assembly_sim.physics.collision import HullCache  # noqa: E402
from assembly_sim.physics.config import PhysicsConfig  # noqa: E402
from assembly_sim.physics.judge import Judge, assembly_surfaces  # noqa: E402
from assembly_sim.physics.scene import PhysicsScene  # noqa: E402
from assembly_sim.physics.surface_query import surface_query  # noqa: E402


def _assemblies(per_category: int, min_parts: int) -> list:
    from assembly_sim.datasets.procedural import CATEGORIES, generate

    out = []
    for category in CATEGORIES:
        found, seed = 0, 0
        while found < per_category and seed < 300:
            asm = generate(category, seed)
            seed += 1
            if asm.n_parts >= min_parts:
                out.append(asm)
                found += 1
    return out


def _median_ms(fn, repeats: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        result = fn()
        times.append(1e3 * (time.perf_counter() - t))
    return statistics.median(times), result


def _bench_procedural(args: argparse.Namespace, cache: HullCache) -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {0})
    scene = PhysicsScene(cache.obj_dir)
    full = Judge(PhysicsConfig(), cache, scene)
    static = Judge(PhysicsConfig(modes=("jointed", "welded")), cache, scene)
    free = Judge(PhysicsConfig(modes=("free",)), cache, scene)
    asms = _assemblies(args.per_category, args.min_parts)
    t = time.perf_counter()
    for a in asms:
        cache.assembly_hulls(a)
        full(a)  # warm-up: surfaces memoised, PyBullet has loaded the OBJs
    print(f"{len(asms)} assemblies; cold hull fill and first judge {time.perf_counter() - t:.1f} s "
          f"({cache.misses} distinct meshes, {dict(cache.methods)})")
    print(f"{'assembly':24s} {'poses':5s} {'N':>3s} {'surface':>8s} {'static':>7s} {'free':>7s} "
          f"{'judge':>7s}  verdict")
    rows = []
    rng = np.random.default_rng(0)
    for a in asms:
        truth = full(a)
        for kind, poses in (("gt", None), ("noisy", noisy_poses(a, args.sigma, rng))):
            ref = None if poses is None else truth
            low = np.array(full(a, poses, ref).start_poses)
            t_s, _ = _median_ms(lambda: surface_query(assembly_surfaces(a), low), args.repeats)  # noqa: B023
            t_st, _ = _median_ms(lambda: static(a, poses, ref), args.repeats)  # noqa: B023
            t_f, _ = _median_ms(lambda: free(a, poses, ref), args.repeats)  # noqa: B023
            t_j, v = _median_ms(lambda: full(a, poses, ref), args.repeats)  # noqa: B023
            letters = "".join(c if ok else "-" for c, ok in (
                ("P", v.plausible), ("I", bool(v.new_interpenetrating_pairs)), ("C", v.connected),
                ("R", v.rooted), ("J", v.jointed_stable), ("W", v.welded_stable), ("F", v.free_stable)))
            print(f"{a.id[:24]:24s} {kind:5s} {a.n_parts:3d} {t_s:8.1f} {t_st:7.1f} {t_f:7.1f} "
                  f"{t_j:7.1f}  {letters}")
            rows.append((kind, a.n_parts, t_s, t_st, t_f, t_j))
    print("\nverdict letters: P plausible, I new interpenetration, C connected, R rooted, "
          "J jointed-, W welded-, F free-stable")
    print(f"times in ms, median of {args.repeats} runs, one core ('static': jointed + welded)")
    for kind in ("gt", "noisy"):
        sel = np.array([r[2:] for r in rows if r[0] == kind])
        big = np.array([r[2:] for r in rows if r[0] == kind and r[1] >= 18])
        med = np.median(sel, axis=0)
        print(f"{kind:5s} median over {len(sel)}: surface {med[0]:.1f}  static {med[1]:.1f}  "
              f"free {med[2]:.1f}  judge {med[3]:.1f}")
        if len(big):
            print(f"      18-20 parts ({len(big)}): judge median {np.median(big[:, 3]):.1f}, "
                  f"max {big[:, 3].max():.1f}")
    scene.close()


def _bench_real(args: argparse.Namespace) -> None:
    from assembly_sim.datasets.opener import load_dataset

    root = Path(args.real)
    products = sorted(p for p in root.glob("*/*") if p.is_dir() and any(p.glob("*.obj")))
    ids = {str(p): load_dataset(p).ids[0] for p in products}
    exe = [sys.executable, "-m", "assembly_sim.cli"]
    print(f"{len(products)} products; assembly-sim evaluate PRODUCT --predictions noisy:0.01 --workers 2")
    print(f"{'product':20s} {'parts':>5s} {'cold s':>7s} {'warm s':>7s}")
    cold, warm = [], []
    with tempfile.TemporaryDirectory(prefix="bench-real-") as tmp:
        for k, product in enumerate(products):
            cache = Path(tmp) / f"cache{k}"
            times = []
            for run in ("cold", "warm"):
                cmd = [*exe, "evaluate", str(product), "--predictions", "noisy:0.01", "--workers", "2",
                       "--out", str(Path(tmp) / f"{run}{k}"), "--cache", str(cache), "--no-progress"]
                t = time.perf_counter()
                subprocess.run(cmd, check=True, capture_output=True)
                times.append(time.perf_counter() - t)
            cold.append(times[0])
            warm.append(times[1])
            n = sum(1 for _ in product.glob("*.obj"))
            print(f"{ids[str(product)][:20]:20s} {n:5d} {times[0]:7.2f} {times[1]:7.2f}", flush=True)
        # The whole tree in one run, warm: what a product costs once the CLI and its workers run.
        shared = Path(tmp) / "shared"
        for run in ("fill", "warm"):
            cmd = [*exe, "evaluate", str(root), "--predictions", "noisy:0.01", "--workers", "2",
                   "--out", str(Path(tmp) / f"tree_{run}"), "--cache", str(shared), "--no-progress"]
            t = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True)
            whole = time.perf_counter() - t
    print(f"one product a run: cold median {statistics.median(cold):.2f} s, max {max(cold):.2f} s; "
          f"warm median {statistics.median(warm):.2f} s, max {max(warm):.2f} s "
          "(whole CLI, 2 workers, start-up included)")
    print(f"all {len(products)} in one warm run: {whole:.1f} s, {whole / len(products):.2f} s a product")


def _solver_study(cache: HullCache, sigma: float) -> None:
    from assembly_sim.datasets.procedural import CATEGORIES, generate

    asms = [a for c in CATEGORIES for s in range(20) if (a := generate(c, s)).n_parts >= 6]
    rng = np.random.default_rng(0)
    posed = [(a, p) for a in asms for p in (a.poses, noisy_poses(a, sigma, rng))]
    base = PhysicsConfig(modes=("free",))

    def run(config: PhysicsConfig, shift: float) -> tuple[float, list[bool]]:
        judge = Judge(config, cache)
        t = time.perf_counter()
        verdicts = []
        for a, p in posed:
            p = p.copy()
            p[:, 0] += shift
            verdicts.append(bool(judge(a, p).free_stable))
        judge.close()
        return 1e3 * (time.perf_counter() - t) / len(posed), verdicts

    ref_ms, ref = run(base, 0.0)
    print(f"{len(posed)} posed assemblies (ground truth and noisy:{sigma}); free mode only")
    print(f"{'setting':28s} {'ms/judge':>8s} {'free':>6s} {'flips':>5s}")
    variants = (("default (reference)", base, 0.0), ("poses + 1e-7 (noise floor)", base, 1e-7),
                ("exact friction cone", dataclasses.replace(base, cone_friction=True), 0.0),
                ("30 solver iterations", dataclasses.replace(base, solver_iterations=30), 0.0))
    for label, config, shift in variants:
        ms, got = (ref_ms, ref) if shift == 0.0 and config == base else run(config, shift)
        flips = sum(g != r for g, r in zip(got, ref, strict=True))
        print(f"{label:28s} {ms:8.1f} {np.mean(got):6.3f} {flips:5d}")


def main() -> int:
    """Run the chosen benchmark and print its table."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--per-category", type=int, default=4, help="assemblies per category")
    ap.add_argument("--min-parts", type=int, default=10, help="smallest part count benchmarked")
    ap.add_argument("--repeats", type=int, default=3, help="runs per figure (median)")
    ap.add_argument("--sigma", type=float, default=0.01, help="noise of the noisy poses (noisy:SIGMA)")
    ap.add_argument("--cache", default=None, help="hull cache folder (default: a temporary one)")
    ap.add_argument("--real", default=None, metavar="DIR",
                    help="time the CLI on the products of a parts tree")
    ap.add_argument("--solver", action="store_true", help="compare free-mode solver settings")
    args = ap.parse_args()
    if args.real:
        _bench_real(args)
        return 0
    with tempfile.TemporaryDirectory(prefix="bench-physics-") as tmp:
        cache = HullCache(args.cache or tmp)
        if args.solver:
            _solver_study(cache, args.sigma)
        else:
            _bench_procedural(args, cache)
    return 0


if __name__ == "__main__":
    sys.exit(main())
