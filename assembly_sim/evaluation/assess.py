"""The evaluation of one assembly: geometry of a prediction, physics of it and of the ground truth.

:func:`evaluate_assembly` is the unit of work every executor runs (through :func:`task`, which
never raises); :class:`EvalOptions` are the options that change its results.
"""

from __future__ import annotations

import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from assembly_sim.assembly import Assembly
from assembly_sim.evaluation.predictions import Prediction
from assembly_sim.jsonable import jsonable
from assembly_sim.metrics.assembly_metrics import PA_THRESHOLD, assembly_metrics
from assembly_sim.physics.config import PhysicsConfig
from assembly_sim.physics.verdict import Verdict

PhysicsJudge = Callable[[Assembly, "np.ndarray | None", PhysicsConfig, "Verdict | None"], Verdict]
"""``judge(assembly, poses, config, reference) -> Verdict``; ``poses`` None: the ground truth."""


@dataclass(frozen=True)
class EvalOptions:
    """Options that change results (and so enter the run fingerprint).

    Attributes:
        physics: judge the physics at all.
        mode: geometric metrics convention (``"manual_pa"`` or ``"image_pa"``).
        threshold: part-accuracy threshold.
        physics_config: every physics setting (recorded in ``run.json``).
    """

    physics: bool = True
    mode: str = "manual_pa"
    threshold: float = PA_THRESHOLD
    physics_config: PhysicsConfig = field(default_factory=PhysicsConfig)


_HULL_CACHE: Any = None
_SCENE: Any = None
_CACHE_ROOT: str | None = None


def use_hull_cache(root: str | Path | None) -> None:
    """Keep :func:`physics_judge`'s hull cache under ``root`` in this process (None: the default root).

    A different root than before drops this process's cache and scene (they are rebuilt on use).
    """
    global _CACHE_ROOT, _HULL_CACHE, _SCENE
    root = None if root is None else str(root)
    if root != _CACHE_ROOT:
        _CACHE_ROOT, _HULL_CACHE, _SCENE = root, None, None


def physics_judge(
    assembly: Assembly, poses: np.ndarray | None, config: PhysicsConfig, reference: Verdict | None = None
) -> Verdict:
    """The :class:`~assembly_sim.physics.judge.Judge`'s verdict on ``poses`` (None: the ground
    truth, its own reference), the ground truth's verdict ``reference`` beside it.

    One hull cache and one PyBullet scene per process, created on first use, so a worker
    decomposes each part once and connects to PyBullet once.
    """
    global _HULL_CACHE, _SCENE
    from assembly_sim.physics.collision import HullCache
    from assembly_sim.physics.judge import Judge
    from assembly_sim.physics.scene import PhysicsScene

    if _HULL_CACHE is None or not _HULL_CACHE.matches(config):
        _HULL_CACHE = HullCache.for_config(config, _CACHE_ROOT)
        _SCENE = PhysicsScene(_HULL_CACHE.obj_dir, config=config)
    _SCENE.config = config
    return Judge(config, _HULL_CACHE, _SCENE)(assembly, poses, reference)


def evaluate_assembly(
    assembly: Assembly, prediction: Prediction, options: EvalOptions, judge: PhysicsJudge | None = None
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Evaluate one assembly: geometry of the prediction, physics of it and of the ground truth.

    Returns:
        ``(record, details)``: the results record (physics: the verdicts' records) and the
        verdicts' details ``{"id", "prediction": {...}, "ground_truth": {...}}`` (None without
        physics).
    """
    geometry = assembly_metrics(
        assembly, prediction.poses, prediction.order, mode=options.mode, threshold=options.threshold
    )
    physics = details = None
    if options.physics:
        judge = judge or physics_judge
        truth = judge(assembly, None, options.physics_config, None)
        pred = judge(assembly, prediction.poses, options.physics_config, truth)
        physics = {"prediction": pred.record(), "ground_truth": truth.record()}
        details = {"id": assembly.id, "prediction": pred.details(), "ground_truth": truth.details()}
    record = {
        "id": assembly.id,
        "category": assembly.category,
        "n_parts": assembly.n_parts,
        "geometry": geometry,
        "physics": physics,
    }
    return jsonable(record), details


TaskResult = tuple[str, tuple | None, str | None]


def task(
    assembly: Assembly,
    prediction: Prediction,
    options: EvalOptions,
    judge: PhysicsJudge | None = None,
    hull_cache: str | None = None,
) -> TaskResult:
    """Worker entry point: ``(id, (record, details) or None, error or None)``; never raises, so
    one bad assembly cannot take the pool down. ``hull_cache``: see :func:`use_hull_cache`."""
    use_hull_cache(hull_cache)
    try:
        return assembly.id, evaluate_assembly(assembly, prediction, options, judge), None
    except Exception as err:  # noqa: BLE001 - reported per assembly, the run goes on
        last = traceback.extract_tb(err.__traceback__)[-1]
        where = f"{Path(last.filename).name}:{last.lineno}"
        return assembly.id, None, f"{type(err).__name__}: {err} ({where})"
