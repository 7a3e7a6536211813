"""The README's physics table on real furniture: the judge on ground truth and noisy poses.

    python scripts/real_physics_table.py ../shared/data/ikea-parts --work /tmp/real_physics --workers 2

Runs ``assembly-sim evaluate TREE --predictions P`` for P = ``gt``, ``noisy:0.01`` and
``noisy:0.02`` (each resumes), then prints per category: how many ground truths are plausible,
their interpenetrating (any pair past the thresholds: the products' own joints), jointed, welded
and free-stable rates, and the share of noisy predictions the judge flags (not plausible). Lists
the ground truths it does not call plausible, with why.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

SPECS = ("gt", "noisy:0.01", "noisy:0.02")


def _records(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines() if line.strip()]


def main() -> int:
    """Evaluate, then print the Markdown table."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("tree", help="a parts tree (<Category>/<name>/*.obj) or dataset folder")
    ap.add_argument("--work", required=True, help="folder for the evaluations (reruns resume)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cache", default=None, help="hull cache folder (evaluate --cache)")
    args = ap.parse_args()
    runs = {}
    for spec in SPECS:
        out = Path(args.work) / spec.replace(":", "_")
        cmd = [sys.executable, "-m", "assembly_sim.cli", "evaluate", args.tree, "--predictions", spec,
               "--out", str(out), "--workers", str(args.workers), "--no-progress"]
        if args.cache:
            cmd += ["--cache", args.cache]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        runs[spec] = {r["id"]: r for r in _records(out)}
    truth = runs["gt"]
    cats = sorted({r["category"] for r in truth.values()})
    print("| category | products | GT plausible | GT interpenetrating (own joints) | "
          "GT jointed / welded / free stable | noisy:0.01 flagged | noisy:0.02 flagged |")
    print("|---|---|---|---|---|---|---|")
    for cat in [*cats, "all"]:
        ids = [i for i, r in truth.items() if cat in ("all", r["category"])]
        gt = [truth[i]["physics"]["ground_truth"] for i in ids]

        def rate(key: str, recs: list[dict]) -> str:
            return f"{sum(bool(p[key]) for p in recs) / len(recs):.2f}"

        flagged = [sum(not runs[s][i]["physics"]["prediction"]["plausible"] for i in ids) for s in SPECS[1:]]
        stable = " / ".join(rate(k, gt) for k in ("jointed_stable", "welded_stable", "free_stable"))
        print(f"| {cat} | {len(ids)} | {sum(p['plausible'] for p in gt)}/{len(ids)} | "
              f"{rate('interpenetrating_pairs', gt)} | {stable} | {flagged[0]}/{len(ids)} | "
              f"{flagged[1]}/{len(ids)} |")
    for i, r in sorted(truth.items()):
        p = r["physics"]["ground_truth"]
        if not p["plausible"]:
            why = [k for k in ("connected", "rooted", "jointed_stable") if not p[k]]
            why += ["new interpenetration"] if p["new_interpenetrating_pairs"] else []
            print(f"ground truth not plausible: {i} (not {', '.join(why)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
