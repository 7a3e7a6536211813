"""``assembly-sim refine``: its arguments and what it prints (the work is :mod:`assembly_sim.refine.run`)."""

from __future__ import annotations

import argparse
import math
import sys

from assembly_sim.errors import UserError


def add_refine(sub: argparse._SubParsersAction) -> None:
    """Register ``refine`` and its arguments."""
    p = sub.add_parser(
        "refine", help="move predicted parts a little until the assemblies are physically plausible")
    p.add_argument("dataset", help="dataset folder")
    p.add_argument("--predictions", required=True,
                   help="predictions JSON file, 'gt' (ground truth) or 'noisy:SIGMA' (noisy ground truth)")
    p.add_argument("--out", required=True,
                   help="refined predictions JSON file to write (an interrupted run resumes)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seeds the noise of --predictions noisy:SIGMA")
    p.add_argument("--task-timeout", type=float, default=600.0, metavar="SECONDS",
                   help="stop an assembly that takes longer and report it as failed "
                        "(default 600; 0: no limit)")
    p.add_argument("--overwrite", action="store_true", help="replace --out and discard an unfinished run")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=cmd_refine)


def cmd_refine(args: argparse.Namespace) -> int:
    """Run ``refine``; exit status 2 when some assemblies or predictions were bad input, 1 when a
    refinement failed."""
    from assembly_sim.datasets.opener import load_dataset
    from assembly_sim.evaluation.predictions import open_source
    from assembly_sim.refine.run import refine_dataset, run_file

    if not math.isfinite(args.task_timeout) or args.task_timeout < 0:
        raise UserError(f"--task-timeout must be a number of seconds >= 0, got {args.task_timeout}")
    dataset = load_dataset(args.dataset)
    source = open_source(args.predictions, seed=args.seed)
    run = refine_dataset(dataset, source, args.out, workers=args.workers, overwrite=args.overwrite,
                         progress=not args.no_progress, task_timeout=args.task_timeout or None)
    n = len(run.records)
    before, after, kept = run.count("plausible_before"), run.count("plausible_after"), run.count("refined")
    print(f"plausible (judged alone): {before} of {n} before, {after} of {n} after refinement "
          f"({after - before:+d}); {kept} refined, {n - kept} left as predicted")
    median = run.median_seconds
    timing = f"; median {median:.2f} s per assembly" if median is not None else ""
    resumed = f", {run.resumed} from an earlier run" if run.resumed else ""
    print(f"predictions: {run.out or 'none written'} ({n} assemblies{resumed}, {run.n_skipped} without "
          f"a prediction, {len(run.failed)} failed{timing})")
    if run.out:
        print(f"settings and per-assembly summaries: {run_file(run.out)}")
    if run.failed:
        print(f"{len(run.failed)} assemblies failed (named above); rerun to retry them", file=sys.stderr)
    if run.input_errors:
        return 2
    return 1 if run.failed else 0
