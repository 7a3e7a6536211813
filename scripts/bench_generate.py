"""Benchmark procedural generation on one CPU core: assemblies per second and part counts.

Generates ``--count`` assemblies per category with points (the full ``generate`` path: templates,
normalisation, PCA frames, 10000 surface samples and FPS to 1000 per unique geometry), and how
many of their parts are concave (volume at most 85 % of the convex hull's).

    python scripts/bench_generate.py --count 1000
"""

from __future__ import annotations

import os

# One core means one thread everywhere, set before numpy loads its BLAS.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from assembly_sim.datasets import procedural  # noqa: E402
from assembly_sim.geometry.primitives import Mesh  # noqa: E402
from assembly_sim.geometry.solids import convexity  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=300, help="assemblies per category")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--category", default="all", help=f"one of {', '.join(procedural.CATEGORIES)} or all")
    ap.add_argument("--core", type=int, default=0, help="CPU core to pin to")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {args.core})
    if args.category != "all" and args.category not in procedural.CATEGORIES:
        ap.error(f"unknown category {args.category!r}; choose from {', '.join(procedural.CATEGORIES)} or all")
    cats = procedural.CATEGORIES if args.category == "all" else (args.category,)
    procedural.generate(cats[0], 0)  # warm caches and imports outside the timing
    print(f"one core (core {args.core}), {args.count} assemblies per category, seeds from {args.first_seed}")
    print(
        f"{'category':<9} {'asm/s':>7} {'ms/asm':>7} {'total s':>8} {'parts mean':>10} {'min':>4} {'max':>4}"
        f" {'concave':>8}"
    )
    for cat in cats:
        counts, asms = [], []
        t0 = time.perf_counter()
        for s in tqdm(range(args.first_seed, args.first_seed + args.count), desc=cat, leave=False):
            asms.append(procedural.generate(cat, s))
            counts.append(asms[-1].n_parts)
        dt = time.perf_counter() - t0
        # Outside the timing: the share of clearly concave parts.
        concave = sum(convexity(Mesh(p.vertices, p.faces)) <= 0.85 for a in asms for p in a.parts)
        n = np.array(counts)
        rate, ms = len(n) / dt, 1000 * dt / len(n)
        print(
            f"{cat:<9} {rate:7.1f} {ms:7.1f} {dt:8.2f} {n.mean():10.2f} {n.min():4d} {n.max():4d}"
            f" {concave / n.sum():8.1%}"
        )


if __name__ == "__main__":
    main()
