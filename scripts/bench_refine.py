"""Benchmark of physics-aware refinement (``assembly-sim refine``): speed, and the physics and
geometry of predictions before and after refinement (a thin CLI driver).

    python scripts/bench_refine.py --work /tmp/bench_refine
    python scripts/bench_refine.py --work /tmp/bench_refine --count 10 --real ../shared/data/ikea-parts

(a) held-out procedural furniture (seeds from 1000000, every category, ``--count`` of each),
    predicted by the shipped Manual-PA checkpoint (``assembly-sim predict``);
(b) with ``--real``: the real products of a parts tree, ``noisy:0.01`` (ground truth with
    Gaussian pose noise of 0.01 on the shape's diagonal of 1), converted to this project's layout.

Each set is refined with one worker process (``--workers``; the per-assembly times are taken in
the worker, on one core, the judge's verdicts before and after included), then the predictions
and the refined predictions are evaluated alike (``assembly-sim evaluate --physics-modes
jointed``: the static judge, each prediction judged against its own ground truth, as for every
evaluation) and their figures printed side by side, per category and over all: plausible, an
interpenetrating pair (new beyond the ground truth's own), PA, SR and SCD, plus the median
seconds per assembly. Every step resumes (rerun into the same ``--work``). The ground truth is
used only by the evaluation.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

TEST_SEED = 1_000_000
ROOT = Path(__file__).resolve().parent.parent
CHECKPOINT = ROOT / "model" / "checkpoints" / "manual_pa_cpu.safetensors"


def cli(*args: object, check: bool = True) -> float:
    """Run ``assembly-sim ARGS``; return its wall time. Stops the benchmark on failure."""
    print("$ assembly-sim " + " ".join(str(a) for a in args), flush=True)
    t = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "assembly_sim.cli", *[str(a) for a in args]])
    if check and done.returncode != 0:
        sys.exit(f"command failed with status {done.returncode}")
    return time.perf_counter() - t


def refine(data: Path, predictions: str, out: Path, workers: int) -> list[float]:
    """Refine (the package's ``refine_dataset``, what ``assembly-sim refine`` runs); resumes, and
    skips a finished run. Returns the seconds of each refinement (kept in ``OUT.run.json``)."""
    from assembly_sim.datasets.opener import load_dataset
    from assembly_sim.evaluation.predictions import open_source
    from assembly_sim.refine.run import finished_run, partial_dir, refine_dataset

    finished = finished_run(out)
    if finished:
        return [s["seconds"] for s in finished["assemblies"].values()]
    print(f"refine {data} --predictions {predictions} --out {out} --workers {workers}", flush=True)
    run = refine_dataset(load_dataset(data), open_source(predictions), out, workers=workers,
                         overwrite=not partial_dir(out).exists(), progress=False)
    for key, err in run.failed.items():
        print(f"  {key}: failed: {err}")
    return [r["summary"]["seconds"] for r in run.records]


def _figures(group: dict) -> dict:
    p = group["physics"]["prediction"]
    return {"n": group["n"], "plausible": p["plausible"], "interpenetrating": p["new_interpenetrating"],
            "pa": group["geometry"]["pa"], "sr": group["geometry"]["sr"], "scd": group["geometry"]["scd"]}


def evaluate(data: Path, predictions: str | Path, out: Path, workers: int) -> dict[str, dict]:
    """``assembly-sim evaluate --physics-modes jointed`` (resumes); its figures per category and
    over all (``"all"``, last)."""
    cli("evaluate", data, "--predictions", predictions, "--out", out, "--physics-modes", "jointed",
        "--workers", workers, "--task-timeout", 300, "--no-progress", check=False)
    summary = json.loads((out / "summary.json").read_text())
    if summary["failed"]:
        print(f"  {len(summary['failed'])} failed: {sorted(summary['failed'])}")
    groups = {c: _figures(g) for c, g in sorted(summary["per_category"].items())}
    return groups | {"all": _figures(summary["overall"])}


def table(rows: list[tuple[str, dict, dict, list[float]]]) -> str:
    """Markdown: per set and category, before -> after."""
    lines = ["| set | category | n | plausible | new interpenetration | PA | SR | SCD x1e3 | "
             "s / assembly (median) |", "|---|---|---|---|---|---|---|---|---|"]
    for name, raw, ref, times in rows:
        median = f"{statistics.median(times):.2f}" if times else "-"
        for category, a in raw.items():
            b = ref[category]
            lines.append(
                f"| {name} | {category} | {a['n']} | {a['plausible']:.3f} -> {b['plausible']:.3f} | "
                f"{a['interpenetrating']:.3f} -> {b['interpenetrating']:.3f} | "
                f"{a['pa']:.5f} -> {b['pa']:.5f} | {a['sr']:.3f} -> {b['sr']:.3f} | "
                f"{a['scd']:.4f} -> {b['scd']:.4f} | {median if category == 'all' else ''} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", required=True, help="working folder (datasets, predictions, results)")
    ap.add_argument("--count", type=int, default=20, help="procedural assemblies per category (default 20)")
    ap.add_argument("--real", default=None,
                    help="a parts tree of real products (e.g. ../shared/data/ikea-parts)")
    ap.add_argument("--sigma", type=float, default=0.01, help="pose noise of the real set (default 0.01)")
    ap.add_argument("--workers", type=int, default=1, help="refine workers (default 1: one core)")
    ap.add_argument("--eval-workers", type=int, default=1, help="evaluation workers (default 1)")
    args = ap.parse_args()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    if args.count > 0:
        data = work / "procedural"
        if not (data / "index.json").exists():
            cli("generate", "--category", "all", "--count", args.count, "--seed", TEST_SEED, "--out", data,
                "--no-progress")
        cli("render", data, "--no-progress")
        pred = work / "procedural_pred.json"
        if not pred.exists():
            cli("predict", data, "--checkpoint", CHECKPOINT, "--out", pred, "--threads", 1, "--no-progress")
        refined = work / "procedural_refined.json"
        times = refine(data, str(pred), refined, args.workers)
        rows.append(("procedural, Manual-PA (shipped checkpoint)",
                     evaluate(data, pred, work / "eval_procedural", args.eval_workers),
                     evaluate(data, refined, work / "eval_procedural_refined", args.eval_workers), times))
    if args.real:
        data = work / "real"
        if not (data / "index.json").exists():
            cli("convert", args.real, "--out", data, "--no-progress")
        spec = f"noisy:{args.sigma}"
        refined = work / "real_refined.json"
        times = refine(data, spec, refined, args.workers)
        rows.append((f"real products, {spec}", evaluate(data, spec, work / "eval_real", args.eval_workers),
                     evaluate(data, refined, work / "eval_real_refined", args.eval_workers), times))
    print(table(rows))
    (work / "bench_refine.json").write_text(json.dumps(
        [{"set": n, "before": a, "after": b, "seconds": t} for n, a, b, t in rows], indent=1))


if __name__ == "__main__":
    main()
