"""Zero-shot on a tree of real products: convert, draw the manuals, predict, evaluate, one table.

    python scripts/zero_shot_real.py ../shared/data/ikea-parts --work /tmp/zero_shot [--gt-order]

Runs the README's zero-shot commands in ``--work`` (``assembly-sim convert``, ``render``,
``predict`` with the shipped checkpoint, ``evaluate --no-physics``; a rerun resumes and predicts
again only with ``--overwrite``), then prints PA, SR and KT per category as Markdown. For chairs
and tables it adds the paper's PartNet-trained Manual-PA zero-shot on IKEA-Manual (its table:
chair PA 42.51 / SR 3.51, table 49.72 / 15.79, in percent) and this project's targets for real
chairs and tables it has never seen (chair PA 0.50 / SR 0.10, table 0.65 / 0.30). ``--gt-order``
adds the same with the ground-truth order (the upper bound of the order model).

Products that ``convert`` cannot take (more than 20 parts, or one) are listed and left out, as
the paper's split leaves out shapes of more than 20 parts.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

CHECKPOINT = Path(__file__).resolve().parent.parent / "model" / "checkpoints" / "manual_pa_cpu.safetensors"
# (PA, SR): the paper's zero-shot table (percent, as fractions here) and this project's targets.
PAPER = {"chair": (0.4251, 0.0351), "table": (0.4972, 0.1579)}
TARGET = {"chair": (0.50, 0.10), "table": (0.65, 0.30)}


def cli(*args: str, allow: tuple[int, ...] = (0,)) -> None:
    """Run ``assembly-sim ARGS``; stop with its status unless it is one of ``allow``."""
    done = subprocess.run([sys.executable, "-m", "assembly_sim.cli", *args])
    if done.returncode not in allow:
        sys.exit(done.returncode)


def evaluated(work: Path, data: Path, checkpoint: str, order: str, overwrite: bool) -> dict:
    """Predict with ``order`` (unless done) and evaluate; returns the evaluation's summary."""
    predictions, out = work / f"predictions_{order}.json", work / f"evaluation_{order}"
    if overwrite or not predictions.exists():
        cli("predict", str(data), "--checkpoint", checkpoint, "--order", order, "--out", str(predictions))
    cli("evaluate", str(data), "--predictions", str(predictions), "--out", str(out), "--no-physics",
        *(["--overwrite"] if overwrite else []))
    return json.loads((out / "summary.json").read_text())


def rows(summary: dict, label: str) -> list[str]:
    """Markdown rows, one per category and one for all."""
    scopes = {**summary["per_category"], "all": summary["overall"]}
    out = []
    for category, scope in scopes.items():
        g = scope["geometry"]
        paper = "{:.3f} / {:.3f}".format(*PAPER[category]) if category in PAPER else "-"
        target = "{:.2f} / {:.2f}".format(*TARGET[category]) if category in TARGET else "-"
        kt = "-" if g["kt"] is None else f"{g['kt']:.3f}"
        out.append(f"| {label} | {category} | {g['n']} | {g['pa']:.3f} | {g['sr']:.3f} | {kt} "
                   f"| {paper} | {target} |")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("tree", help="a parts tree (<Category>/<name>/*.obj) or any dataset convert reads")
    ap.add_argument("--work", required=True, help="folder for the data, predictions and evaluations")
    ap.add_argument("--checkpoint", default=str(CHECKPOINT), help="default: the shipped checkpoint")
    ap.add_argument("--gt-order", action="store_true", help="also predict with the ground-truth order")
    ap.add_argument("--overwrite", action="store_true", help="predict and evaluate again")
    args = ap.parse_args()
    work = Path(args.work)
    data = work / "data"
    cli("convert", args.tree, "--out", str(data), allow=(0, 2))  # 2: some products left out (listed)
    cli("render", str(data))
    table = ["| order | category | n | PA | SR | KT | paper PA / SR | target PA / SR |",
             "|---|---|---|---|---|---|---|---|"]
    table += rows(evaluated(work, data, args.checkpoint, "predicted", args.overwrite), "predicted")
    if args.gt_order:
        table += rows(evaluated(work, data, args.checkpoint, "gt", args.overwrite), "ground truth")
    print("\n".join(table))


if __name__ == "__main__":
    main()
