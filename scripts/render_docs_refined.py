"""Draw one assembly's prediction beside its refinement for the docs (``docs/refined_<id>.png``):
ground truth, prediction, refined, refined after free settling, offending parts red.

    python scripts/render_docs_refined.py DATASET EVAL_RAW EVAL_REFINED --id chair_1000003 [--out docs]

``EVAL_RAW`` and ``EVAL_REFINED`` are ``assembly-sim evaluate`` folders of the same dataset: the
predictions and their ``assembly-sim refine`` output, evaluated with free settling.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from assembly_sim import atomic_io
from assembly_sim.datasets.opener import load_dataset
from assembly_sim.evaluation.results import read_details, read_records
from assembly_sim.report.html import offending_parts
from assembly_sim.report.plots import refined_picture


def _poses(details: dict, key: str) -> np.ndarray | None:
    found = (details.get("prediction") or {}).get(key)
    return np.asarray(found) if found else None  # no free settling: an empty list


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("raw", help="evaluation folder of the predictions")
    ap.add_argument("refined", help="evaluation folder of the refined predictions")
    ap.add_argument("--id", required=True, help="the assembly to draw")
    ap.add_argument("--out", default="docs", help="folder to write the PNG into")
    args = ap.parse_args()
    asm = next(a for a in load_dataset(args.dataset) if a.id == args.id)
    raw = {r["id"]: r for r in read_records(args.raw)}[args.id]
    refined = {r["id"]: r for r in read_records(args.refined)}[args.id]
    raw_det, ref_det = read_details(args.raw)[args.id], read_details(args.refined)[args.id]
    bad = sorted(set().union(*offending_parts(raw).values()))
    ref_bad = sorted(set().union(*offending_parts(refined).values()))
    png = refined_picture(asm, _poses(raw_det, "start_poses"), bad, _poses(ref_det, "start_poses"),
                          _poses(ref_det, "final_poses_free"), ref_bad)
    path = atomic_io.write_bytes(Path(args.out) / f"refined_{args.id}.png", png)
    print(path)


if __name__ == "__main__":
    main()
