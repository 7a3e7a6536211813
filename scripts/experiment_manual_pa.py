"""Manual-PA against its baselines on procedural furniture, end to end (a thin CLI driver).

    python scripts/experiment_manual_pa.py --work /tmp/manual_pa --jobs 2

1. ``assembly-sim generate`` a training set (seeds 0..) and a test set from disjoint seeds
   (1000000..), every category, plus a chairs-only training set (the same chair seeds), and
   ``render`` their single-view manuals;
2. ``assembly-sim train`` four models, ``--jobs`` at a time: Manual-PA (``cpu``), without order
   (``cpu_no_order``), final image only (``cpu_final_image``), and Manual-PA on chairs only (the
   paper's cross-category experiment; three times the epochs, so as many optimiser steps);
3. ``assembly-sim predict`` five variants on the test set: Manual-PA with predicted order, with the
   ground-truth order (upper bound), without order, final image only, chairs-only Manual-PA;
4. ``assembly-sim evaluate`` each with physics (``--workers`` = ``--jobs``), so every row carries
   the geometric metrics and the interpenetration / welded / free stability rates of the
   predictions beside those of the ground truth;
5. with ``--refine``, ``assembly-sim refine`` each variant's predictions (physics-aware
   refinement, no ground truth) and evaluate them alike: a ", refined" row beside each (but the
   ground-truth-order upper bound);
6. print the results as a Markdown table (the README's) and the wall time of every stage.

Every step resumes: rerunning after an interruption redoes only what is missing (finished
training runs are kept; predictions and evaluations are redone, they take minutes).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

TEST_SEED = 1_000_000
MODELS = {  # run name: (config, training set, its own overrides)
    "manual_pa": ("cpu", "train", []),
    "no_order": ("cpu_no_order", "train", []),
    "final_image": ("cpu_final_image", "train", []),
    # A third of the data for three times the epochs: as many optimiser steps as manual_pa, so the
    # cross-category rows measure the category shift, not a smaller training budget.
    "chairs_only": ("cpu", "train_chair", ["order_train.epochs=60", "pose_train.epochs=42"]),
}
VARIANTS = [  # (label, run, --order)
    ("Manual-PA", "manual_pa", "predicted"),
    ("Manual-PA, GT order (upper bound)", "manual_pa", "gt"),
    ("w/o order", "no_order", "none"),
    ("final image only (Image-PA-like)", "final_image", "none"),
    ("Manual-PA trained on chairs only", "chairs_only", "predicted"),
]


def _command(*args: object) -> list[str]:
    print("$ assembly-sim " + " ".join(str(a) for a in args), flush=True)
    return [sys.executable, "-m", "assembly_sim.cli", *[str(a) for a in args]]


def cli(*args: object) -> float:
    """Run ``assembly-sim ARGS`` and return its wall time; stop on failure."""
    t = time.perf_counter()
    done = subprocess.run(_command(*args))
    if done.returncode != 0:
        sys.exit(f"command failed with status {done.returncode}")
    return time.perf_counter() - t


def cli_parallel(jobs: dict[str, tuple], width: int, logs: Path) -> dict[str, float]:
    """Run several ``assembly-sim`` commands, ``width`` at a time, each logging to ``logs/NAME.log``.

    Returns the wall time of each; stops when one fails.
    """
    logs.mkdir(parents=True, exist_ok=True)
    pending, running, times = list(jobs.items()), {}, {}
    while pending or running:
        while pending and len(running) < max(1, width):
            name, args = pending.pop(0)
            log = (logs / f"{name}.log").open("w")
            running[name] = (subprocess.Popen(_command(*args), stdout=log, stderr=subprocess.STDOUT),
                             log, time.perf_counter())
        time.sleep(2)
        for name, (proc, log, start) in list(running.items()):
            if proc.poll() is None:
                continue
            log.close()
            del running[name]
            if proc.returncode != 0:
                for other, _, _ in running.values():
                    other.terminate()
                sys.exit(f"{name} failed with status {proc.returncode}: see {logs / name}.log")
            times[name] = time.perf_counter() - start
            print(f"{name}: done in {times[name]:.0f} s", flush=True)
    return times


def _rate(phys: dict, key: str) -> str:
    return f"{phys['prediction'][key]:.2f} / {phys['ground_truth'][key]:.2f}"


PHYSICS_COLUMNS = ("plausible", "new_interpenetrating", "jointed_stable", "welded_stable", "free_stable")


def markdown_table(rows: list[tuple[str, dict]]) -> str:
    """One Markdown row per (method, category) from ``evaluate`` summaries."""
    lines = [
        "| method | category | n | SCD x1e3 | PA | SR | KT | plausible (pred / GT) | new interpenetration "
        "(pred / GT) | jointed stable (pred / GT) | welded stable (pred / GT) | free stable (pred / GT) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, summary in rows:
        for cat, g in {**summary["per_category"], "all": summary["overall"]}.items():
            geo, phys = g["geometry"], g.get("physics")
            kt = "-" if geo["kt"] is None else f"{geo['kt']:.3f}"
            cells = [label, cat, str(g["n"]), f"{geo['scd']:.2f}", f"{geo['pa']:.3f}", f"{geo['sr']:.3f}", kt]
            cells += [_rate(phys, k) if phys else "" for k in PHYSICS_COLUMNS]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", required=True, help="working folder (datasets, runs, predictions, results)")
    ap.add_argument("--train-count", type=int, default=600, help="training assemblies per category")
    ap.add_argument("--test-count", type=int, default=100, help="test assemblies per category")
    ap.add_argument("--jobs", type=int, default=1, help="training runs (and evaluation workers) at once")
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads of each training run")
    ap.add_argument("--no-physics", action="store_true", help="geometric metrics only")
    ap.add_argument("--refine", action="store_true",
                    help="also refine each variant's predictions (assembly-sim refine) and evaluate them")
    ap.add_argument("--models", default=",".join(MODELS),
                    help=f"models to train and evaluate, comma-separated (default {','.join(MODELS)})")
    ap.add_argument("--use", action="append", default=[], metavar="MODEL=CHECKPOINT",
                    help="evaluate MODEL from this checkpoint instead of training it (e.g. the shipped one)")
    ap.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        help="config override for every training run, e.g. pose_train.epochs=5",
    )
    args = ap.parse_args()
    work = Path(args.work)
    models = [m for m in args.models.split(",") if m]
    unknown = sorted(set(models) - set(MODELS))
    if unknown:
        sys.exit(f"--models: unknown {unknown}; choose from {list(MODELS)}")
    given = dict(u.split("=", 1) for u in args.use)
    needed = {"test"} | {MODELS[m][1] for m in models if m not in given}
    data = {name: work / name for name in ("train", "train_chair", "test") if name in needed}
    timings: dict[str, float] = {}
    makes = {
        "train": ("--category", "all", "--count", args.train_count, "--seed", 0),
        "train_chair": ("--category", "chair", "--count", args.train_count, "--seed", 0),
        "test": ("--category", "all", "--count", args.test_count, "--seed", TEST_SEED),
    }
    timings["data"] = sum([
        *(cli("generate", *makes[name], "--out", folder, "--no-progress") for name, folder in data.items()),
        *(cli("render", folder, "--no-progress") for folder in data.values()),
    ])

    sets = [x for o in args.overrides for x in ("--set", o)]
    jobs = {}
    for name, (config, train_set, own) in MODELS.items():
        if name not in models or name in given:
            continue
        run = work / "runs" / name
        extra = ["--resume"] if (run / "config.json").exists() else []
        own_sets = [x for o in own for x in ("--set", o)]
        jobs[name] = ("train", "--config", config, "--data", data[train_set], "--out", run,
                      "--threads", args.threads, "--no-progress", *own_sets, *sets, *extra)
    timings.update({f"train {k}": v for k, v in cli_parallel(jobs, args.jobs, work / "logs").items()})

    rows = []
    for label, model, order in VARIANTS:
        if model not in models:
            continue
        tag = f"{model}_{order}"
        pred = work / "predictions" / f"{tag}.json"
        checkpoint = given.get(model, work / "runs" / model / "model.safetensors")
        timings[f"predict {tag}"] = cli("predict", data["test"], "--checkpoint", checkpoint, "--out", pred,
                                        "--order", order, "--threads", args.threads, "--overwrite",
                                        "--no-progress")
        out = work / "results" / tag
        physics = ["--no-physics"] if args.no_physics else ["--workers", args.jobs]
        timings[f"evaluate {tag}"] = cli("evaluate", data["test"], "--predictions", pred, "--out", out,
                                         *physics, "--overwrite", "--no-progress")
        rows.append((label, json.loads((out / "summary.json").read_text())))
        if args.refine and order != "gt":  # the upper bound is a geometric reference
            refined = work / "predictions" / f"{tag}_refined.json"
            timings[f"refine {tag}"] = cli("refine", data["test"], "--predictions", pred, "--out", refined,
                                           "--workers", args.jobs, "--overwrite", "--no-progress")
            out = work / "results" / f"{tag}_refined"
            timings[f"evaluate {tag} refined"] = cli("evaluate", data["test"], "--predictions", refined,
                                                     "--out", out, *physics, "--overwrite", "--no-progress")
            rows.append((f"{label}, refined", json.loads((out / "summary.json").read_text())))
    print()
    print(markdown_table(rows))
    print("\nwall times (s): " + ", ".join(f"{k} {v:.0f}" for k, v in timings.items()))


if __name__ == "__main__":
    main()
