"""The ``assembly-sim`` command line: the composition root.

Each command is a ``_cmd_<name>(args)`` function with a ``_add_<name>(subparsers)`` that declares
its arguments. ``model`` and ``envs`` are imported lazily inside the commands that need them, so
the other commands start without torch. User errors (:class:`UserError`, bad arguments, a path
that cannot be created or written) print one line and exit with status 2; SIGINT (Ctrl-C) or
SIGTERM ends any command within seconds with status 130 or 143, its child processes with it
(:mod:`assembly_sim.interrupt`), and what was written so far is kept.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from assembly_sim import interrupt
from assembly_sim.commands.refine import add_refine
from assembly_sim.errors import UserError


def _output_file(path: str | None, flag: str, overwrite: bool = False) -> None:
    """Refuse, before any work is done, an output path that is a folder or an existing file."""
    if path is None:
        return
    if Path(path).is_dir():
        raise UserError(f"{flag} must be a file path, not a folder", path)
    if Path(path).exists() and not overwrite:
        raise UserError("already exists; pass --overwrite to replace it", path)


def _torch_options(device: str | None, threads: int | None) -> None:
    """Check ``--device`` and ``--threads`` before the network is built."""
    if threads is not None and threads < 1:
        raise UserError(f"--threads must be >= 1, got {threads}")
    if device is None:
        return
    import torch

    try:
        dev = torch.device(device)
    except RuntimeError:
        raise UserError(f"--device {device!r} is not a torch device (e.g. cpu, cuda, cuda:1)") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise UserError(f"--device {device}: CUDA is not available on this machine")


def _add_generate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("generate", help="generate procedural furniture into a dataset folder")
    p.add_argument("--category", default="chair", help="chair, table, storage, bench, desk or all")
    p.add_argument("--count", type=int, default=10, help="assemblies per category")
    p.add_argument("--seed", type=int, default=0, help="first seed; assembly k uses seed + k")
    p.add_argument("--out", default=None, help="dataset folder to write (omit to only print a summary)")
    p.add_argument("--max-parts", type=int, default=20, help="maximum part count")
    p.add_argument("--preview", action="store_true", help="also write a PNG preview per assembly")
    p.add_argument("--obj", action="store_true", help="also write the assembled shape as one OBJ")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=_cmd_generate)


def _cmd_generate(args: argparse.Namespace) -> int:
    from assembly_sim.commands.generate import generate
    from assembly_sim.datasets import generation, procedural

    cats = list(procedural.CATEGORIES) if args.category == "all" else [args.category]
    for c in cats:
        if c not in procedural.CATEGORIES:
            raise UserError(f"unknown category {c!r}; choose from {', '.join(procedural.CATEGORIES)} or all")
    if args.count < 0:
        raise UserError(f"--count must be >= 0, got {args.count}")
    if not 2 <= args.max_parts <= 20:
        raise UserError(f"--max-parts must be between 2 and 20, got {args.max_parts}")
    if args.out is None:
        if args.preview or args.obj:
            raise UserError("--preview and --obj need --out")
        asms = [
            procedural.generate(c, args.seed + k, max_parts=args.max_parts)
            for c in cats
            for k in range(args.count)
        ]
        entries = [{"category": a.category, "n_parts": a.n_parts} for a in asms]
        templates = {c: [a.metadata["template"] for a in asms if a.category == c] for c in cats}
    else:
        entries = generate(
            args.out, cats, args.count, args.seed, args.max_parts, preview=args.preview, obj=args.obj,
            progress=not args.no_progress,
        )
        templates = None
    if entries:
        print(generation.summarize(entries, templates))
    if args.out is not None:
        print(f"dataset: {args.out} ({len(entries)} assemblies)")
    return 0


def _add_convert(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "convert",
        help="copy a dataset (Manual-PA, IKEA-Manual or a parts tree of OBJs) into this project's layout",
    )
    p.add_argument("src", help="dataset folder in any readable layout, or a <Category>/<name>/*.obj tree")
    p.add_argument("--out", required=True, help="dataset folder to write (a rerun resumes)")
    p.add_argument("--up", choices=["y", "z"], default=None,
                   help="up axis of a parts tree's meshes (default y, as IKEA-Manual)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=_cmd_convert)


def _cmd_convert(args: argparse.Namespace) -> int:
    from assembly_sim.datasets import generation
    from assembly_sim.datasets.convert import convert_dataset

    result = convert_dataset(args.src, args.out, up=args.up, progress=not args.no_progress)
    if result.entries:
        print(generation.summarize(result.entries))
    skipped = f", {len(result.skipped)} skipped (see the warnings)" if result.skipped else ""
    print(f"dataset: {args.out} ({len(result.entries)} assemblies{skipped})")
    return 2 if result.skipped else 0  # unreadable source assemblies: the user has something to fix


def _add_render(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("render", help="draw the instruction manual of every assembly in a dataset folder")
    p.add_argument("dataset", help="dataset folder (this project's layout; convert others first)")
    p.add_argument("--views", choices=["single", "multi"], default="single",
                   help="single: every step from view 0; multi: random cube views, last step view 0")
    p.add_argument("--multi-part", action="store_true", help="one step per group of equivalent parts")
    p.add_argument("--size", type=int, default=224, help="image size in pixels (square)")
    p.add_argument("--seed", type=int, default=0, help="seeds the view choice of --views multi")
    p.add_argument("--overwrite", action="store_true", help="redo manuals that already exist")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=_cmd_render)


def _cmd_render(args: argparse.Namespace) -> int:
    from assembly_sim.commands.render import render_dataset
    from assembly_sim.manual.writing import manual_subfolder

    counts = render_dataset(args.dataset, args.views, args.multi_part, args.size, args.overwrite, args.seed,
                            progress=not args.no_progress)
    sub = manual_subfolder(args.views, args.multi_part)
    failed = f", {counts['failed']} unreadable (see the warnings)" if counts["failed"] else ""
    print(f"{sub}: {counts['rendered']} rendered, {counts['skipped']} already present"
          f" (--overwrite redoes them){failed}")
    return 2 if counts["failed"] else 0  # unreadable assemblies: the user has something to fix


def _add_evaluate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="geometric metrics and physics judgement of predicted assemblies")
    p.add_argument("dataset", help="dataset folder")
    p.add_argument("--predictions", required=True,
                   help="predictions JSON file, 'gt' (ground truth) or 'noisy:SIGMA' (noisy ground truth)")
    p.add_argument("--out", required=True, help="output folder (a rerun with the same inputs resumes)")
    p.add_argument("--physics", action=argparse.BooleanOptionalAction, default=True,
                   help="judge interpenetration and stability (default: on)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1: in this process)")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run on a Ray cluster at ADDRESS ('local' starts a local instance)")
    p.add_argument("--settle-seconds", type=float, default=2.0,
                   help="longest free-settling simulation (default 2.0)")
    p.add_argument("--settle-to-end", action="store_true",
                   help="let free settling run its whole time after a part is displaced (complete "
                        "displacement figures, 5-10x slower; by default it stops once the verdict is known)")
    p.add_argument("--physics-modes", default="jointed,welded,free", metavar="MODES",
                   help="stability modes, comma-separated (default jointed,welded,free; jointed decides "
                        "'plausible'; free is the only simulated one and the only one needing hulls)")
    p.add_argument("--seed", type=int, default=0, help="seeds the noise of --predictions noisy:SIGMA")
    p.add_argument("--mode", choices=["manual_pa", "image_pa"], default="manual_pa",
                   help="metric convention (image_pa: Image-PA's unsquared, averaged part distance)")
    p.add_argument("--threshold", type=float, default=0.01, help="part-accuracy distance threshold")
    p.add_argument("--overwrite", action="store_true", help="discard earlier results in --out")
    p.add_argument("--cache", default=None,
                   help="hull cache folder, as for 'decompose --cache' (default $ASSEMBLY_SIM_CACHE or "
                        "~/.cache/assembly-sim/coacd)")
    p.add_argument("--task-timeout", type=float, default=1800.0, metavar="SECONDS",
                   help="stop an assembly that takes longer in its worker and report it as failed "
                        "(default 1800; 0: no limit)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=_cmd_evaluate)


def _physics_config(args: argparse.Namespace):
    """The :class:`~assembly_sim.physics.config.PhysicsConfig` of the physics options."""
    from assembly_sim.physics.config import PhysicsConfig

    modes = tuple(m.strip() for m in args.physics_modes.split(",") if m.strip())
    try:
        return PhysicsConfig(modes=modes, settle_seconds=args.settle_seconds,
                             settle_to_end=args.settle_to_end)
    except ValueError as err:
        raise UserError(f"--physics-modes: {err}") from None


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from assembly_sim.datasets.opener import load_dataset
    from assembly_sim.evaluation import pipeline
    from assembly_sim.evaluation.assess import EvalOptions
    from assembly_sim.evaluation.predictions import open_source
    from assembly_sim.evaluation.summary import format_summary

    if args.cache is not None and Path(args.cache).exists() and not Path(args.cache).is_dir():
        raise UserError("--cache exists and is not a folder", args.cache)
    dataset = load_dataset(args.dataset)
    source = open_source(args.predictions, seed=args.seed)
    options = EvalOptions(args.physics, args.mode, args.threshold, _physics_config(args))
    summary = pipeline.run_evaluation(
        dataset, source, args.out, options, workers=args.workers, ray_address=args.ray,
        overwrite=args.overwrite, progress=not args.no_progress, hull_cache=args.cache,
        task_timeout=args.task_timeout or None,
    )
    print(format_summary(summary))
    print(f"results: {args.out} ({summary['n_evaluated']} evaluated, {summary['n_skipped']} without a "
          f"prediction, {len(summary['failed'])} failed)")
    if summary.get("input_errors"):
        return 2  # some assemblies or predictions are bad input: the user has something to fix
    return 1 if summary["failed"] else 0


def _add_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="HTML physical-plausibility report of an evaluation folder")
    p.add_argument("dir", help="output folder of 'assembly-sim evaluate'")
    p.add_argument("--dataset", default=None, help="dataset folder (default: the one recorded in run.json)")
    p.add_argument("--max-assemblies", type=int, default=12,
                   help="pictures for at most this many assemblies, worst first (default 12)")
    p.add_argument("--no-pictures", action="store_true", help="skip the per-assembly pictures")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=_cmd_report)


def _cmd_report(args: argparse.Namespace) -> int:
    from assembly_sim.report.html import write_report

    path = write_report(args.dir, dataset=args.dataset, max_assemblies=args.max_assemblies,
                        pictures=not args.no_pictures, progress=not args.no_progress)
    print(f"report: {path}")
    return 0


def _add_decompose(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("decompose", help="prebuild the CoACD convex-hull cache of a dataset's parts")
    p.add_argument("dataset", help="dataset folder")
    p.add_argument("--workers", type=int, default=1, help="CoACD decompositions run at once (default 1)")
    p.add_argument("--cache", default=None,
                   help="cache folder (default $ASSEMBLY_SIM_CACHE or ~/.cache/assembly-sim/coacd)")
    p.add_argument("--timeout", type=float, default=120.0,
                   help="seconds CoACD may spend on one part before its convex hull is used (default 120)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=_cmd_decompose)


def _cmd_decompose(args: argparse.Namespace) -> int:
    from assembly_sim.datasets.opener import load_dataset
    from assembly_sim.physics.collision import HullCache, decompose_dataset

    if args.workers < 1:
        raise UserError(f"--workers must be at least 1, got {args.workers}")
    if not math.isfinite(args.timeout) or args.timeout <= 0:
        raise UserError(f"--timeout must be a positive number of seconds, got {args.timeout}")
    if args.cache is not None and Path(args.cache).exists() and not Path(args.cache).is_dir():
        raise UserError("--cache exists and is not a folder", args.cache)
    dataset = load_dataset(args.dataset)
    if len(dataset) == 0:
        raise UserError("dataset has no assemblies", args.dataset)
    cache = HullCache(args.cache, timeout=args.timeout)
    s = decompose_dataset(dataset, cache, workers=args.workers, progress=not args.no_progress)
    methods = ", ".join(f"{k} {v}" for k, v in sorted(s["methods"].items())) or "none"
    print(f"cache: {cache.root} ({s['assemblies']} assemblies, {s['parts']} parts; distinct meshes: "
          f"{s['hits']} cached, {s['misses']} decomposed: {methods})")
    for assembly_id, err in s["failed"]:
        print(f"failed: {assembly_id}: {err}", file=sys.stderr)
    if s.get("input_errors"):
        return 2  # unreadable assemblies: bad input
    return 1 if s["failed"] else 0


def _add_train(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train the Manual-PA network (order stage, then pose stage)")
    p.add_argument("--config", default=None,
                   help="config JSON file or shipped config name (cpu, cpu_no_order, cpu_final_image, ...)")
    p.add_argument("--data", required=True, help="training dataset folder (with rendered manuals)")
    p.add_argument("--out", required=True, help="run folder (config, logs, states, model.safetensors)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last epoch")
    p.add_argument("--stage", default="both", help="what to train: one stage (order, pose) or both (default)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a config value, e.g. pose_train.epochs=5 (repeatable)")
    p.add_argument("--cache", default=None, help="folder for prepared inputs (default DATA/.cache/model)")
    p.add_argument("--device", default=None, help="torch device (default: cuda if available, else cpu)")
    p.add_argument("--threads", type=int, default=None, help="CPU threads for torch")
    p.add_argument("--stop-after-epochs", type=int, default=None, metavar="K",
                   help="train at most K epochs per stage in this call (the run stays resumable)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    p.set_defaults(func=_cmd_train)


def _cmd_train(args: argparse.Namespace) -> int:
    _torch_options(args.device, args.threads)
    from model.train import run_training

    summary = run_training(args.config, args.data, args.out, resume=args.resume, stage=args.stage,
                           cache=args.cache, device=args.device, overrides=args.overrides,
                           progress=not args.no_progress, threads=args.threads,
                           stop_after_epochs=args.stop_after_epochs)
    for name, row in summary.stages.items():
        if row:
            shown = ", ".join(f"{k}={v:.4g}" for k, v in row.items() if k.startswith(("val_", "train_loss")))
            print(f"{name}: epoch {row.get('epoch')}: {shown}")
    print(f"run: {summary.run} ({summary.train} train, {summary.val} validation assemblies); "
          f"checkpoint: {summary.checkpoint or 'none yet'}")
    return 0


def _add_predict(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("predict", help="predict orders and poses with a trained Manual-PA checkpoint")
    p.add_argument("dataset", help="dataset folder (with rendered manuals)")
    p.add_argument("--checkpoint", required=True, help="model.safetensors written by 'assembly-sim train'")
    p.add_argument("--out", required=True, help="predictions JSON file to write")
    p.add_argument("--order", choices=["predicted", "gt", "none"], default=None,
                   help="order guidance (default: what the checkpoint was trained for)")
    p.add_argument("--conditioning", choices=["manual", "final"], default=None,
                   help="manual (every step) or final (final image only); must match the checkpoint")
    p.add_argument("--device", default=None, help="torch device (default: cuda if available, else cpu)")
    p.add_argument("--threads", type=int, default=None, help="CPU threads for torch")
    p.add_argument("--no-image-fit", action="store_true", help="keep the poses unfitted to the drawings")
    p.add_argument("--no-order-fit", action="store_true", help="keep the steps unchecked by the drawings")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=_cmd_predict)


def _cmd_predict(args: argparse.Namespace) -> int:
    _output_file(args.out, "--out", args.overwrite)
    _torch_options(args.device, args.threads)
    from model.predict import DEFAULT_IMAGE_FIT, DEFAULT_STEP_MATCH, describe, predict_dataset

    s = predict_dataset(args.dataset, args.checkpoint, args.out, order=args.order,
                        conditioning=args.conditioning, device=args.device, progress=not args.no_progress,
                        threads=args.threads, image_fit=None if args.no_image_fit else DEFAULT_IMAGE_FIT,
                        order_fit=None if args.no_order_fit else DEFAULT_STEP_MATCH)
    print(f"predictions: {args.out} ({describe(s)})")
    return 0


def _add_rollout(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("rollout", help="run a reference agent in the Gymnasium assembly env")
    p.add_argument("--agent", choices=["oracle", "random", "manual-pa"], default="oracle",
                   help="which agent (default oracle)")
    p.add_argument("--predictions", default=None,
                   help="predictions JSON for --agent manual-pa (default: run --checkpoint on --dataset)")
    p.add_argument("--checkpoint", default=None, help="model checkpoint for manual-pa without --predictions")
    p.add_argument("--category", default="chair",
                   help="procedural furniture: chair, table, storage, bench, desk or all")
    p.add_argument("--dataset", default=None, help="dataset folder (instead of procedural furniture)")
    p.add_argument("--episodes", type=int, default=5, help="number of episodes (default 5)")
    p.add_argument("--seed", type=int, default=0, help="episode k uses seed + k (and procedural seed + k)")
    p.add_argument("--choose-order", action="store_true",
                   help="ManualAssemblyOrder-v1: the agent also picks which part each step places")
    p.add_argument("--physics", action=argparse.BooleanOptionalAction, default=True,
                   help="the physics judge on the placed parts after each placement (default: on)")
    p.add_argument("--physics-modes", default="jointed,welded", help="judge modes (default jointed,welded)")
    p.add_argument("--reward", choices=["dense", "sparse"], default="dense",
                   help="reward mode (default dense)")
    p.add_argument("--settle-seconds", type=float, default=0.25, help="free settling per step (default 0.25)")
    p.add_argument("--gif", default=None, help="write the first episode as an animated GIF")
    p.add_argument("--json", default=None, help="also write the summary as JSON")
    p.add_argument("--overwrite", action="store_true", help="replace existing --gif / --json files")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=_cmd_rollout, settle_to_end=False)


def _cmd_rollout(args: argparse.Namespace) -> int:
    from envs.rollout import check_source, format_summary, load_predictions, predict_with_model, rollout

    if args.episodes < 1:
        raise UserError(f"--episodes must be >= 1, got {args.episodes}")
    if not math.isfinite(args.settle_seconds) or args.settle_seconds < 0:
        raise UserError(f"--settle-seconds must be >= 0, got {args.settle_seconds}")
    modes = _physics_config(args).modes
    _output_file(args.gif, "--gif", args.overwrite)
    _output_file(args.json, "--json", args.overwrite)
    check_source(args.category, args.dataset)
    predictions = None
    if args.agent == "manual-pa":
        if args.predictions:
            predictions = load_predictions(args.predictions)
        elif args.dataset:
            predictions = predict_with_model(args.dataset, args.checkpoint, progress=not args.no_progress)
        else:
            raise UserError("--agent manual-pa needs --predictions FILE, or --dataset DIR to run a model on")
    summary = rollout(
        args.agent, predictions, category=args.category, dataset=args.dataset, episodes=args.episodes,
        seed=args.seed, choose_order=args.choose_order, physics=args.physics, reward_mode=args.reward,
        settle_seconds=args.settle_seconds, gif=args.gif, progress=not args.no_progress,
        predictions_path=args.predictions, physics_modes=modes,
    )
    print(format_summary(summary))
    if args.json:
        from assembly_sim import atomic_io

        atomic_io.write_json(args.json, summary)
    return 0


SHIPPED_CHECKPOINT = "manual_pa_cpu.safetensors"


def _add_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the main job end to end on built-in data, ending in a report")
    p.add_argument("--out", default="demo_out", help="output folder (default: demo_out)")
    p.add_argument("--count", type=int, default=4, help="assemblies per category (default 4)")
    p.add_argument("--seed", type=int, default=None, help="first seed (default: the held-out demo seeds)")
    p.add_argument("--checkpoint", default=None, help="Manual-PA checkpoint (default: the shipped one)")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: cores, at most 4)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    p.set_defaults(func=_cmd_demo)


def _cmd_demo(args: argparse.Namespace) -> int:
    from assembly_sim import demo

    if args.count < 1:
        raise UserError(f"--count must be >= 1, got {args.count}")
    import model
    from model.predict import predict_dataset

    shipped = Path(model.__file__).parent / "checkpoints" / SHIPPED_CHECKPOINT
    ckpt = Path(args.checkpoint) if args.checkpoint else shipped
    if not ckpt.is_file():
        raise UserError("checkpoint not found", ckpt)
    progress = not args.no_progress

    def predict(data: Path, out: Path) -> dict:
        return predict_dataset(data, ckpt, out, progress=progress, threads=1)

    seed = demo.DEMO_SEED if args.seed is None else args.seed
    result = demo.run_demo(args.out, predict, args.count, seed, args.workers, progress=progress)
    print(demo.summaries_text(result))
    t = result["timings"]
    print(f"stage times (s): {', '.join(f'{k} {v:.1f}' for k, v in t.items())}; total {sum(t.values()):.1f}")
    print(f"predict latency: {result['predict']['latency_ms_mean']:.0f} ms per assembly")
    print(f"report: {result['report']}")
    summary = result["summary"]
    if summary["failed"]:
        print(f"{len(summary['failed'])} assemblies failed (named above); the report leaves them out",
              file=sys.stderr)
    return 2 if summary.get("input_errors") else 1 if summary["failed"] else 0


COMMANDS = [
    _add_demo, _add_generate, _add_convert, _add_render, _add_evaluate, add_refine, _add_report,
    _add_train, _add_predict, _add_decompose, _add_rollout,
]


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (no usage block), like every other error."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} -h')\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every command registered."""
    parser = _Parser(prog="assembly-sim", description="Physics-validated manual-guided 3D part assembly.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``assembly-sim`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with interrupt.handle_signals():  # SIGTERM ends a command like Ctrl-C, children included
            return int(args.func(args) or 0)
    except UserError as err:
        print(f"assembly-sim {args.command}: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        if err.filename is None:
            raise  # not about a file the user named: a bug, keep its traceback
        # A path the user gave cannot be made or written (a file where a folder must go, no
        # permission, a full disk).
        problem = "exists and is not a folder" if isinstance(err, FileExistsError) else err.strerror
        print(f"assembly-sim {args.command}: error: {err.filename}: {problem}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        how = "rerun with --resume to resume" if args.command == "train" else "rerun to resume"
        print(f"assembly-sim {args.command}: interrupted; finished work is kept, {how}", file=sys.stderr)
        return interrupt.exit_status(err)


if __name__ == "__main__":
    sys.exit(main())
