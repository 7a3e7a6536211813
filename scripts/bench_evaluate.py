"""Benchmark of the evaluation: metrics per assembly, whole evaluation per assembly with and
without physics (and with ``--settle-to-end``), and the speed-up of ``--workers 2`` over ``--workers 1``.

    python scripts/bench_evaluate.py                      # generates a small procedural dataset
    python scripts/bench_evaluate.py --dataset DIR --sigma 0.01 --settle-seconds 2.0

Physics timings are taken with a warm hull cache (a first pass fills it and is reported as the
"cold" figure), in a temporary cache folder unless ``--cache`` is given. With physics the
evaluation always runs in worker processes (isolation from native crashes), so ``--workers 1``
pays a pool start-up too; the start-up is measured separately. Prints figures only.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path


def _dataset(args: argparse.Namespace, tmp: Path):
    from assembly_sim.datasets.opener import load_dataset

    if args.dataset:
        return load_dataset(args.dataset)
    from assembly_sim.datasets import generation

    root = tmp / "dataset"
    generation.generate_dataset(root, ["chair", "table", "storage"], args.count, 0, 20)
    return load_dataset(root)


def _timed_run(ds, source, out: Path, options, workers: int) -> float:
    from assembly_sim.evaluation import pipeline

    t0 = time.perf_counter()
    summary = pipeline.run_evaluation(
        ds, source, out, options, workers=workers, progress=False, log=lambda m: None
    )
    elapsed = time.perf_counter() - t0
    if summary["failed"]:
        print(f"  ({len(summary['failed'])} assemblies failed: {', '.join(summary['failed'])})")
    return elapsed


def _warm_worker(_: int = 0) -> float:
    """What a fresh worker pays before its first assembly: the evaluation and physics imports."""
    t0 = time.perf_counter()
    import assembly_sim.evaluation.assess  # noqa: F401
    import assembly_sim.physics.judge  # noqa: F401

    return time.perf_counter() - t0


def _pool_startup(workers: int) -> float:
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        list(pool.map(_warm_worker, range(workers)))
    return time.perf_counter() - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default=None, help="dataset folder (default: generate one)")
    parser.add_argument("--count", type=int, default=4, help="assemblies per category when generating")
    parser.add_argument("--sigma", type=float, default=0.01, help="noise of the noisy:SIGMA predictions")
    parser.add_argument("--settle-seconds", type=float, default=2.0)
    parser.add_argument("--cache", default=None, help="hull cache folder (default: a temporary one)")
    parser.add_argument("--repeats", type=int, default=3, help="repetitions of the metrics timing")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="bench_evaluate_") as tmp_name:
        tmp = Path(tmp_name)
        os.environ["ASSEMBLY_SIM_CACHE"] = args.cache or str(tmp / "hull-cache")
        from assembly_sim.evaluation.assess import EvalOptions
        from assembly_sim.evaluation.predictions import NoisySource
        from assembly_sim.metrics import assembly_metrics
        from assembly_sim.physics.config import PhysicsConfig

        ds = _dataset(args, tmp)
        n = len(ds)
        source = NoisySource(args.sigma, seed=0)
        asms = [ds.get(k) for k in ds.ids]
        parts = [a.n_parts for a in asms]
        print(f"dataset: {n} assemblies, {min(parts)}-{max(parts)} parts (mean {statistics.mean(parts):.1f})")
        print(f"predictions: noisy:{args.sigma}, settle {args.settle_seconds} s, cpus {os.cpu_count()}")

        per_asm = []
        for asm in asms:
            pred = source.predict(asm)
            runs = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                assembly_metrics(asm, pred.poses, pred.order)
                runs.append(time.perf_counter() - t0)
            per_asm.append(min(runs))
        print(
            f"metrics: {1e3 * statistics.mean(per_asm):.1f} ms/assembly mean, "
            f"{1e3 * max(per_asm):.1f} ms max (largest assembly {max(parts)} parts)"
        )

        t_geo = _timed_run(ds, source, tmp / "geo", EvalOptions(physics=False), 1)
        print(f"evaluate --no-physics --workers 1: {1e3 * t_geo / n:.1f} ms/assembly ({t_geo:.2f} s total)")

        phys = EvalOptions(physics=True, physics_config=PhysicsConfig(settle_seconds=args.settle_seconds))
        t_cold = _timed_run(ds, source, tmp / "cold", phys, 1)
        print(
            f"evaluate --physics --workers 1, cold hull cache: {t_cold / n:.2f} s/assembly "
            f"({t_cold:.1f} s total)"
        )
        t1 = _timed_run(ds, source, tmp / "w1", phys, 1)
        print(f"evaluate --physics --workers 1, warm hull cache: {t1 / n:.2f} s/assembly ({t1:.1f} s total)")
        t2 = _timed_run(ds, source, tmp / "w2", phys, 2)
        print(f"evaluate --physics --workers 2, warm hull cache: {t2 / n:.2f} s/assembly ({t2:.1f} s total)")
        full_config = PhysicsConfig(settle_seconds=args.settle_seconds, settle_to_end=True)
        full = EvalOptions(physics=True, physics_config=full_config)
        t_full = _timed_run(ds, source, tmp / "full", full, 1)
        print(f"evaluate --settle-to-end --workers 1, warm hull cache: {t_full / n:.2f} s/assembly "
              f"({t_full:.1f} s total)")
        s1, s2 = _pool_startup(1), _pool_startup(2)
        print(f"process pool start-up (spawn, imports included): {s1:.2f} s with 1 worker, {s2:.2f} s with 2")
        print(
            f"speed-up workers 2 vs 1: {t1 / t2:.2f}x end to end, "
            f"{(t1 - s1) / max(t2 - s2, 1e-9):.2f}x without the pool start-up"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
