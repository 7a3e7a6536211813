"""The main job end to end on built-in data (``assembly-sim demo``).

generate procedural furniture -> render manuals -> predict order and poses -> refine the predicted
poses physically (``assembly-sim refine``) -> evaluate geometry and physics of the predictions and
of the refined predictions (each beside the ground truth) -> physical-plausibility report, raw and
refined side by side. Every stage resumes: a rerun into the same folder redoes only what is missing.

The prediction stage is passed in as a callable, so this module does not import the network (the
CLI, the composition root, hands it ``model.predict.predict_dataset`` with the shipped checkpoint).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from assembly_sim.datasets.procedural import CATEGORIES

# Test seeds for the demo; the shipped checkpoint was trained on seeds below 100000.
DEMO_SEED = 900_000

Predictor = Callable[[Path, Path], dict[str, Any]]


STAGES = 6


def _stage(k: int, name: str) -> None:
    print(f"[{k}/{STAGES}] {name}", file=sys.stderr, flush=True)


def _refine(data: Path, predictions: Path, refined: Path, workers: int, progress: bool) -> dict[str, Any]:
    """Refine the predictions into ``refined``, unless a finished run of the same inputs made it
    (the fingerprint in its ``refined.json.run.json``): a rerun after another checkpoint's
    predictions refines again, and an interrupted run resumes.
    """
    from assembly_sim.datasets.opener import load_dataset
    from assembly_sim.evaluation.predictions import open_source
    from assembly_sim.refine.config import RefineConfig
    from assembly_sim.refine.run import finished_run, partial_dir, refine_dataset, run_record

    dataset, source, config = load_dataset(data), open_source(str(predictions)), RefineConfig()
    finished = finished_run(refined)
    if finished and finished.get("fingerprint") == run_record(source, dataset, config)["fingerprint"]:
        return {"resumed": True}
    run = refine_dataset(dataset, source, refined, config, workers=workers, progress=progress,
                         overwrite=not partial_dir(refined).exists())
    n = len(run.records)
    return {"assemblies": n, "plausible_before": run.count("plausible_before"),
            "plausible_after": run.count("plausible_after"), "refined": run.count("refined"),
            "median_seconds": run.median_seconds, "failed": run.failed}


def run_demo(
    out: str | Path,
    predict: Predictor,
    count: int = 4,
    seed: int = DEMO_SEED,
    workers: int | None = None,
    settle_seconds: float = 2.0,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the whole pipeline into ``out``; returns the evaluation summary plus timings and paths.

    Args:
        predict: ``(dataset_dir, predictions_path) -> info`` writing the predictions file.
        count: assemblies per category.
        workers: refinement and evaluation worker processes (default: the cores, at most 4).
    """
    from assembly_sim.commands.render import render_dataset
    from assembly_sim.datasets.generation import generate_dataset
    from assembly_sim.datasets.opener import load_dataset
    from assembly_sim.evaluation.assess import EvalOptions
    from assembly_sim.evaluation.fingerprint import run_fingerprint
    from assembly_sim.evaluation.pipeline import run_evaluation
    from assembly_sim.evaluation.predictions import open_source
    from assembly_sim.evaluation.results import read_run
    from assembly_sim.physics.config import PhysicsConfig
    from assembly_sim.report.html import write_report

    if workers is None:
        workers = min(os.cpu_count() or 1, 4)
    out = Path(out)
    data, predictions, evaluation = out / "data", out / "predictions.json", out / "evaluation"
    refined, refined_evaluation = out / "refined.json", out / "evaluation_refined"
    timings: dict[str, float] = {}

    def timed(name: str, fn: Callable[[], Any]) -> Any:
        t = time.perf_counter()
        result = fn()
        timings[name] = round(time.perf_counter() - t, 2)
        return result

    _stage(1, f"generating {count} of each category ({', '.join(CATEGORIES)})")
    timed("generate", lambda: generate_dataset(data, CATEGORIES, count, seed, progress=progress))
    _stage(2, "rendering their instruction manuals")
    timed("render", lambda: render_dataset(data, progress=progress))
    _stage(3, "predicting assembly order and part poses with the Manual-PA network")
    info = timed("predict", lambda: predict(data, predictions))
    _stage(4, "refining the predicted poses physically (overlaps apart, contacts closed, parts supported)")
    refine_info = timed("refine", lambda: _refine(data, predictions, refined, workers, progress))
    _stage(5, "judging the predictions and the refined predictions physically "
              "(surface interpenetration, jointed statics, free settling)")
    dataset = load_dataset(data)
    options = EvalOptions(physics=True, physics_config=PhysicsConfig(settle_seconds=settle_seconds))

    def evaluate(source_path: Path, folder: Path) -> dict[str, Any]:
        source = open_source(str(source_path))
        # The same predictions (prediction is deterministic) resume an interrupted evaluation;
        # others (another checkpoint) replace it.
        stale = (read_run(folder) or {}).get("fingerprint") != run_fingerprint(source, dataset, options)
        return run_evaluation(dataset, source, folder, options, workers=workers, overwrite=stale,
                              progress=progress)

    summary = timed("evaluate", lambda: evaluate(predictions, evaluation))
    refined_summary = None
    if refined.exists():
        refined_summary = timed("evaluate refined", lambda: evaluate(refined, refined_evaluation))
    _stage(6, "writing the physical-plausibility report")
    report = timed("report", lambda: write_report(
        evaluation, data, progress=progress, refined=refined_evaluation if refined_summary else None))
    return {"summary": summary, "refined_summary": refined_summary, "refine": refine_info, "predict": info,
            "timings": timings, "report": str(report), "out": str(out)}


def summaries_text(result: dict[str, Any]) -> str:
    """The demo's summary tables, as predicted and as refined, and what refinement changed."""
    from assembly_sim.evaluation.summary import format_summary

    parts = ["predictions, as predicted:", format_summary(result["summary"])]
    if result.get("refined_summary"):
        parts += ["predictions, refined (assembly-sim refine):", format_summary(result["refined_summary"])]
    info = result.get("refine") or {}
    if "assemblies" in info:
        parts.append(f"refine: {info['plausible_before']} of {info['assemblies']} plausible (judged alone) "
                     f"before, {info['plausible_after']} after; {info['refined']} refined")
    return "\n".join(parts)
