"""The main job end to end on built-in data (``assembly-sim demo``).

generate procedural furniture -> render manuals -> predict order and poses -> evaluate geometry and
physics (prediction beside ground truth) -> physical-plausibility report. Every stage resumes: a
rerun into the same folder redoes only what is missing.

The prediction stage is passed in as a callable, so this module does not import the network (the
CLI, the composition root, hands it ``model.predict.predict_dataset`` with the shipped checkpoint).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from assembly_sim.datasets.procedural import CATEGORIES

# Test seeds for the demo; the shipped checkpoint was trained on seeds below 100000.
DEMO_SEED = 900_000

Predictor = Callable[[Path, Path], dict[str, Any]]


def _stage(k: int, name: str) -> None:
    print(f"[{k}/5] {name}", file=sys.stderr, flush=True)


def run_demo(
    out: str | Path,
    predict: Predictor,
    count: int = 4,
    seed: int = DEMO_SEED,
    workers: int = 1,
    settle_seconds: float = 2.0,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the whole pipeline into ``out``; returns the evaluation summary plus timings and paths.

    Args:
        predict: ``(dataset_dir, predictions_path) -> info`` writing the predictions file.
        count: assemblies per category.
        workers: evaluation worker processes.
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

    out = Path(out)
    data, predictions, evaluation = out / "data", out / "predictions.json", out / "evaluation"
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
    _stage(4, "judging the predictions physically (surface interpenetration, jointed statics, free settling)")
    dataset, source = load_dataset(data), open_source(str(predictions))
    options = EvalOptions(physics=True, physics_config=PhysicsConfig(settle_seconds=settle_seconds))
    # The same predictions (prediction is deterministic) resume an interrupted evaluation; others
    # (another checkpoint) replace it.
    stale = (read_run(evaluation) or {}).get("fingerprint") != run_fingerprint(source, dataset, options)
    summary = timed(
        "evaluate",
        lambda: run_evaluation(
            dataset, source, evaluation, options, workers=workers, overwrite=stale, progress=progress
        ),
    )
    _stage(5, "writing the physical-plausibility report")
    report = timed("report", lambda: write_report(evaluation, data, progress=progress))
    return {"summary": summary, "predict": info, "timings": timings, "report": str(report), "out": str(out)}
