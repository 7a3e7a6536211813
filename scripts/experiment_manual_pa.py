"""Manual-PA against its baselines on procedural furniture, end to end (a thin CLI driver).

    python scripts/experiment_manual_pa.py --work /tmp/manual_pa --train-count 600 --test-count 100

1. ``assembly-sim generate`` a training set (seeds 0..) and a test set from disjoint seeds
   (1000000..), every category, and ``render`` their single-view manuals;
2. ``assembly-sim train`` three models: Manual-PA (``cpu``), without order (``cpu_no_order``)
   and final image only (``cpu_final_image``);
3. ``assembly-sim predict`` four variants on the test set: Manual-PA with predicted order, with
   the ground-truth order (upper bound), without order, final image only;
4. ``assembly-sim evaluate --no-physics`` each (the project's reference metrics) and print
   PA / SR / SCD / KT per category.

Every step resumes: rerunning after an interruption redoes only what is missing.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

TEST_SEED = 1_000_000
MODELS = {"manual_pa": "cpu", "no_order": "cpu_no_order", "final_image": "cpu_final_image"}
VARIANTS = [  # (name, model, --order)
    ("Manual-PA (predicted order)", "manual_pa", "predicted"),
    ("Manual-PA (GT order, upper bound)", "manual_pa", "gt"),
    ("Manual-PA w/o order", "no_order", "none"),
    ("Final image only (Image-PA-like)", "final_image", "none"),
]


def cli(*args: object) -> float:
    """Run ``assembly-sim ARGS`` and return its wall time; stop on failure."""
    cmd = [sys.executable, "-m", "assembly_sim.cli", *[str(a) for a in args]]
    print("$ assembly-sim " + " ".join(str(a) for a in args), flush=True)
    t = time.perf_counter()
    done = subprocess.run(cmd)
    if done.returncode != 0:
        sys.exit(f"command failed with status {done.returncode}")
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", required=True, help="working folder (datasets, runs, predictions, results)")
    ap.add_argument("--train-count", type=int, default=600, help="training assemblies per category")
    ap.add_argument("--test-count", type=int, default=100, help="test assemblies per category")
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads for training and prediction")
    ap.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        help="config override for every training run, e.g. pose_train.epochs=5",
    )
    args = ap.parse_args()
    work = Path(args.work)
    train, test = work / "train", work / "test"
    timings: dict[str, float] = {}
    timings["data"] = cli(
        "generate", "--category", "all", "--count", args.train_count, "--seed", 0, "--out", train
    )
    timings["data"] += cli(
        "generate", "--category", "all", "--count", args.test_count, "--seed", TEST_SEED, "--out", test
    )
    timings["data"] += cli("render", train) + cli("render", test)
    for name, config in MODELS.items():
        run = work / "runs" / name
        extra = ["--resume"] if (run / "config.json").exists() else []
        sets = [x for o in args.overrides for x in ("--set", o)]
        timings[f"train {name}"] = cli(
            "train",
            "--config",
            config,
            "--data",
            train,
            "--out",
            run,
            "--threads",
            args.threads,
            *sets,
            *extra,
        )
    table = []
    for label, model, order in VARIANTS:
        tag = f"{model}_{order}"
        pred = work / "predictions" / f"{tag}.json"
        cli(
            "predict",
            test,
            "--checkpoint",
            work / "runs" / model / "model.safetensors",
            "--out",
            pred,
            "--order",
            order,
            "--threads",
            args.threads,
            "--overwrite",
        )
        out = work / "results" / tag
        cli("evaluate", test, "--predictions", pred, "--out", out, "--no-physics", "--overwrite")
        summary = json.loads((out / "summary.json").read_text())
        table.append((label, summary))
    print("\nmethod                                  category   n     PA     SR    SCD     KT")
    for label, summary in table:
        groups = {**summary["per_category"], "overall": summary["overall"]}
        for cat, g in groups.items():
            geo = g["geometry"]
            kt = "-" if geo["kt"] is None else f"{geo['kt']:.3f}"
            row = f"{label:38s}  {cat:9s} {g['n']:3d}  {geo['pa']:.3f}  {geo['sr']:.3f}  {geo['scd']:5.2f}"
            print(f"{row}  {kt:>5s}")
    print("\nwall times (s): " + ", ".join(f"{k} {v:.0f}" for k, v in timings.items()))


if __name__ == "__main__":
    main()
