"""An evaluation run: every predicted assembly of a dataset, into one results folder.

:func:`run_evaluation` composes the pieces: the evaluation of one assembly
(:mod:`~assembly_sim.evaluation.assess`), an executor (:mod:`~assembly_sim.evaluation.executors`)
and the results folder (:mod:`~assembly_sim.evaluation.results`, whose docstring describes it).

Resume: a rerun into the same folder skips ids already in ``results.jsonl`` (a truncated last line,
left by an interrupted run, is dropped and redone). It is refused, so results of two runs are never
mixed, when the run fingerprint of ``run.json`` differs (predictions, dataset ids, options) or
when an assembly already done has changed since (:mod:`~assembly_sim.evaluation.fingerprint`);
``overwrite`` starts afresh instead.

Parallelism: ``workers > 1`` (or the real physics judge, see ``isolate``) runs assemblies in
worker processes, ``ray_address`` on a Ray cluster; a task that outlives ``task_timeout`` is
stopped and reported as failed (see :mod:`~assembly_sim.evaluation.executors`).

An exception while evaluating one assembly does not stop the run: it is reported, the assembly is
not written (a rerun retries it) and :func:`run_evaluation` lists it under ``"failed"``. SIGINT or
SIGTERM (:mod:`assembly_sim.interrupt`) stop it: finished records are kept, the summary is
written for them, and no worker is left running.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from tqdm import tqdm

from assembly_sim import atomic_io, interrupt
from assembly_sim.errors import UserError
from assembly_sim.evaluation.assess import EvalOptions, PhysicsJudge
from assembly_sim.evaluation.executors import (
    DEFAULT_TASK_TIMEOUT,
    TaskSettings,
    run_pool,
    run_ray,
    run_serial,
)
from assembly_sim.evaluation.fingerprint import DIGEST_KEY, assembly_digest, run_identity
from assembly_sim.evaluation.predictions import FileSource, PredictionSource
from assembly_sim.evaluation.results import (
    DETAILS,
    OUTPUTS,
    RESULTS,
    RUN,
    load_existing,
    read_run,
    write_summary_files,
)
from assembly_sim.evaluation.summary import summarize


def _prepare_out_dir(out: Path, run: dict[str, Any], overwrite: bool, keep: Path | None = None) -> None:
    """Refuse to mix runs; with ``overwrite`` clear this pipeline's own outputs first.

    ``keep`` (the predictions file being evaluated) is never deleted, even when it is the
    folder's own ``predictions.json``.
    """
    if out.exists() and not out.is_dir():
        raise UserError("output path exists and is not a folder", out)
    out.mkdir(parents=True, exist_ok=True)
    run_path = out / RUN
    if overwrite:
        for name in OUTPUTS:
            path = out / name
            if keep is not None and path.exists() and keep.exists() and path.samefile(keep):
                continue
            path.unlink(missing_ok=True)
        shutil.rmtree(out / "report_files", ignore_errors=True)
    elif run_path.exists():
        old = read_run(out)
        if old is None:
            raise UserError("run.json is unreadable; rerun with --overwrite to start afresh", run_path)
        if old.get("fingerprint") != run["fingerprint"]:
            keys = ("version", "predictions", "dataset_ids_sha256", "options")
            what = [k for k in keys if old.get(k) != run.get(k)]
            raise UserError(
                f"holds results of a different run ({', '.join(what) or 'fingerprint'} differ); "
                "choose another --out or pass --overwrite",
                out,
            )
    elif (out / RESULTS).exists():
        raise UserError("holds results.jsonl but no run.json; choose another --out or pass --overwrite", out)
    atomic_io.write_json(run_path, run)


def _stderr(message: str) -> None:
    tqdm.write(message, file=sys.stderr)


def _check_options(options: EvalOptions, workers: int, task_timeout: float | None) -> None:
    if workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    settle = options.physics_config.settle_seconds
    if not math.isfinite(settle) or settle < 0:
        raise UserError(f"--settle-seconds must be >= 0, got {settle}")
    if options.mode not in ("manual_pa", "image_pa"):
        raise UserError(f"unknown metrics mode {options.mode!r}")
    if not math.isfinite(options.threshold) or options.threshold <= 0:
        raise UserError(f"--threshold must be a positive number, got {options.threshold}")
    if task_timeout is not None and not (math.isfinite(task_timeout) and task_timeout > 0):
        raise UserError(f"--task-timeout must be a positive number of seconds, got {task_timeout}")


def _check_done(
    dataset: Any, records: list[dict], out: Path, progress: bool
) -> dict[str, str]:
    """Refuse records computed from other data than the dataset's assemblies now hold.

    Returns the finished ids whose assembly cannot be read any more (``{id: error}``): their
    records are kept (nothing says they are of other data) and they are reported as bad input.
    """
    unreadable: dict[str, str] = {}
    changed: list[str] = []
    for rec in tqdm(records, desc="check finished", unit="asm", disable=not progress or len(records) < 50,
                    file=sys.stderr, leave=False):
        if rec["id"] not in dataset:
            changed.append(rec["id"])
            continue
        try:
            digest = assembly_digest(dataset.get(rec["id"]))
        except UserError as err:
            unreadable[rec["id"]] = str(err)
            continue
        if rec.get(DIGEST_KEY) != digest:
            changed.append(rec["id"])
    if changed:
        more = f" (and {len(changed) - 1} more)" if len(changed) > 1 else ""
        raise UserError(
            f"holds results of other data: assembly {changed[0]!r}{more} changed since it was evaluated; "
            "choose another --out or pass --overwrite",
            out,
        )
    return unreadable


def run_evaluation(
    dataset: Any,
    source: PredictionSource,
    out_dir: str | Path,
    options: EvalOptions | None = None,
    workers: int = 1,
    ray_address: str | None = None,
    overwrite: bool = False,
    judge: PhysicsJudge | None = None,
    progress: bool = True,
    log: Callable[[str], None] = _stderr,
    isolate: bool | None = None,
    hull_cache: str | Path | None = None,
    task_timeout: float | None = DEFAULT_TASK_TIMEOUT,
) -> dict[str, Any]:
    """Evaluate every assembly of ``dataset`` that ``source`` predicts; write the output folder.

    Args:
        dataset: a :class:`assembly_sim.datasets.dataset.Dataset`.
        source: where the predictions come from (:func:`assembly_sim.evaluation.predictions.open_source`).
        out_dir: output folder (created; resumed when it holds a run of the same inputs).
        options: what to compute (physics on/off, settling time, metric mode and threshold;
            default :class:`EvalOptions`).
        workers: processes (1 runs in this process); with Ray, the local instance's CPUs.
        ray_address: a Ray cluster address, or ``"local"``; None uses the local process pool.
        overwrite: discard results of a different run instead of refusing.
        judge: physics judge (:data:`~assembly_sim.evaluation.assess.PhysicsJudge`; default: the real one).
        progress: show a tqdm bar.
        log: where warnings and per-assembly failures go.
        isolate: evaluate in worker processes even with ``workers == 1``, so that a native crash
            (PyBullet, FCL and CoACD can abort the process) or a hang costs one assembly, not the
            run. Default: on when the real physics judge runs.
        hull_cache: the real judge's hull cache folder (default: its default root, see
            :func:`assembly_sim.physics.collision.default_cache_root`).
        task_timeout: seconds one assembly may take in a worker process before it is stopped and
            reported as failed (None: no limit; not enforced in this process).
    Returns:
        The summary (also written to ``summary.json``) with ``"n_evaluated"``, ``"n_skipped"``
        (dataset ids without a prediction), ``"failed"`` ({id: message}) and ``"complete"``;
        plus ``"input_errors"`` (not in the file): the failed ids whose own files are bad (an
        unreadable assembly, a prediction that does not fit it), not the evaluation.
    """
    options = options if options is not None else EvalOptions()
    _check_options(options, workers, task_timeout)
    if len(dataset) == 0:
        raise UserError("dataset has no assemblies", dataset.root)
    out = Path(out_dir)
    skipped = source.check(dataset)
    run = {
        **run_identity(source, dataset, options),
        "predictions_spec": source.spec,
        "seed": getattr(source, "seed", None),
        "dataset": str(Path(dataset.root).resolve()),
    }
    _prepare_out_dir(out, run, overwrite, source.path if isinstance(source, FileSource) else None)
    if isinstance(source, FileSource):
        copy = out / "predictions.json"
        if not copy.exists():
            atomic_io.write_bytes(copy, source.path.read_bytes())
    results_path = out / RESULTS
    records = load_existing(results_path)
    load_existing(out / DETAILS, ("id",))  # drops a truncated last line before more is appended
    failed: dict[str, str] = _check_done(dataset, records, out, progress)
    input_errors: list[str] = list(failed)
    for k, err in failed.items():
        log(f"{k}: {err}")
    done = {r["id"] for r in records}
    wanted = source.ids()
    todo = [k for k in dataset.ids if (wanted is None or k in wanted) and k not in done]
    if done:
        log(f"resuming: {len(done)} assemblies already in {results_path}, {len(todo)} to go")
    digests: dict[str, str] = {}

    def jobs() -> Iterator[tuple]:
        for k in todo:
            try:
                asm = dataset.get(k)
                pred = source.predict(asm)
            except UserError as err:
                failed[k] = str(err)
                input_errors.append(k)
                log(f"{k}: {err}")
                bar.update(1)
                continue
            if pred is not None:
                digests[k] = assembly_digest(asm)
                yield asm, pred, options

    settings = TaskSettings(judge, None if hull_cache is None else str(hull_cache), task_timeout)
    bar = tqdm(total=len(todo), desc="evaluate", unit="asm", disable=not progress, file=sys.stderr)
    if ray_address is not None:
        results = run_ray(jobs(), settings, ray_address, workers)
    elif workers > 1 or (isolate if isolate is not None else options.physics and judge is None):
        results = run_pool(jobs(), settings, workers)
    else:
        results = run_serial(jobs(), settings)
    try:
        for asm_id, result, err in results:
            if err is not None:
                failed[asm_id] = err
                log(f"{asm_id}: failed: {err}")
            else:
                rec, details = result
                rec = {**rec, DIGEST_KEY: digests.pop(asm_id)}
                with interrupt.deferred():  # the summary written on a stop counts what the file holds
                    if details is not None:
                        atomic_io.append_jsonl(out / DETAILS, details)
                    atomic_io.append_jsonl(results_path, rec)
                    records.append(rec)
            bar.update(1)
    finally:
        bar.close()
        results.close()
        summary = _write_summary(out, dataset, records, run, options, len(skipped), failed)
    return {**summary, "input_errors": input_errors}


def _write_summary(
    out: Path,
    dataset: Any,
    records: list[dict],
    run: dict,
    options: EvalOptions,
    n_skipped: int,
    failed: dict[str, str],
) -> dict[str, Any]:
    rank = {k: i for i, k in enumerate(dataset.ids)}
    # Dataset order, not completion order: the means are then bit-identical across worker counts.
    records = sorted(records, key=lambda r: rank.get(r["id"], len(rank)))
    summary = {
        "predictions": run["predictions_spec"],
        "fingerprint": run["fingerprint"],
        "options": dataclasses.asdict(options),
        "n_evaluated": len(records),
        "n_skipped": n_skipped,
        "failed": failed,
        "complete": not failed and n_skipped + len(records) == len(dataset),
        **summarize(records),
    }
    return write_summary_files(out, summary, records)

