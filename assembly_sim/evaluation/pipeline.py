"""The batch evaluation: geometry and physics for every predicted assembly of a dataset.

Output folder (DESIGN "File contracts")::

    OUT/
      run.json        what produced these results (predictions fingerprint, dataset, options)
      results.jsonl   one record per assembly, appended (and fsynced) as each finishes
      summary.json    means per category and overall (booleans' means are rates)
      summary.csv     the same table, one row per category and one "overall" row
      results.csv     one row per assembly (flat columns)
      details.jsonl   per assembly, what the physics judge returns beyond P (start and settled
                      poses, welded figures, contact edges, ...) for the report; appended just
                      before the record, so every record has its details
      predictions.json  a copy of the predictions file (file sources only; the report reads it)

Record: ``{"id", "category", "n_parts", "geometry": {"scd", "pa", "sr", "kt", "part_cd"},
"physics": {"prediction": P, "ground_truth": P}}`` with ``"physics": null`` under ``--no-physics``.

Resume: a rerun into the same folder skips ids already in ``results.jsonl`` (a truncated last line,
left by an interrupted run, is dropped and redone). ``run.json`` holds a fingerprint of the
predictions (file hash, or the ``gt``/``noisy`` spec and seed), of the dataset's ids and of every
option that changes results; a rerun with a different fingerprint is refused unless ``overwrite``,
so results of two runs are never mixed. Workers and Ray do not change results and are not part of it.

Parallelism: ``workers > 1`` runs assemblies in a spawn-context process pool (PyBullet holds the
GIL, threads would not help); ``ray_address`` sends the same task to a Ray cluster (``"local"``
starts a local instance unless Ray is already initialised). Assemblies are loaded in the main
process and shipped to the workers, so cluster nodes need no access to the dataset folder. At most
``2 * workers`` assemblies are in flight, which bounds memory on large datasets.

An exception while evaluating one assembly does not stop the run: it is reported, the assembly is
not written (a rerun retries it) and :func:`run_evaluation` lists it under ``"failed"``.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import hashlib
import io
import json
import math
import os
import shutil
import sys
import traceback
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from assembly_sim import atomic_io
from assembly_sim.assembly import Assembly
from assembly_sim.errors import UserError
from assembly_sim.evaluation.predictions import FileSource, Prediction, PredictionSource
from assembly_sim.metrics.assembly_metrics import PA_THRESHOLD, aggregate, assembly_metrics
from assembly_sim.physics.record import RECORD_KEYS

RUN_VERSION = 1
RESULTS = "results.jsonl"
DETAILS = "details.jsonl"
SUMMARY = "summary.json"
RUN = "run.json"
OUTPUTS = (
    RESULTS,
    DETAILS,
    SUMMARY,
    RUN,
    "summary.csv",
    "results.csv",
    "predictions.json",
    "report.html",
    "report.json",
)

# Physics figures of a P record that summary.json averages (booleans average to rates): all but
# the lists of part indices.
P_MEAN_KEYS = tuple(k for k in RECORD_KEYS if k not in ("interpenetrating_pairs", "displaced_parts"))

Judge = Callable[[Assembly, np.ndarray, float], dict]


@dataclass(frozen=True)
class EvalOptions:
    """Options that change results (and so enter the run fingerprint)."""

    physics: bool = True
    settle_seconds: float = 2.0
    mode: str = "manual_pa"
    threshold: float = PA_THRESHOLD
    fast_physics: bool = False  # settling stops at the first displaced part (figures: lower bounds)


# ---------------------------------------------------------------- one assembly

_HULL_CACHE: Any = None
_SCENE: Any = None


def physics_judge(assembly: Assembly, poses: np.ndarray, settle_seconds: float, fast: bool = False) -> dict:
    """The physics record of ``poses`` via :func:`assembly_sim.physics.judge.judge_assembly`
    (``fast``: its ``fast`` mode).

    One hull cache and one PyBullet scene per process, created on first use, so a worker
    decomposes each part once and connects to PyBullet once.
    """
    global _HULL_CACHE, _SCENE
    from assembly_sim.physics.collision import HullCache
    from assembly_sim.physics.judge import judge_assembly
    from assembly_sim.physics.scene import PhysicsScene

    if _HULL_CACHE is None:
        _HULL_CACHE = HullCache()
        _SCENE = PhysicsScene(_HULL_CACHE.obj_dir)
    return judge_assembly(
        assembly, poses, cache=_HULL_CACHE, settle_seconds=settle_seconds, scene=_SCENE, fast=fast
    )


def _jsonable(obj: Any) -> Any:
    """Plain JSON types; non-finite floats become None (JSON has no NaN)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        obj = dataclasses.asdict(obj)
    elif hasattr(obj, "to_dict") and callable(obj.to_dict):
        obj = obj.to_dict()
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    return obj


def evaluate_assembly(
    assembly: Assembly, prediction: Prediction, options: EvalOptions, judge: Judge | None = None
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Evaluate one assembly: geometry of the prediction, physics of it and of the ground truth.

    Returns:
        ``(record, details)``: the results record (P restricted to the DESIGN keys) and the
        judge's other outputs ``{"id", "prediction": {...}, "ground_truth": {...}}`` (None
        without physics).
    """
    geometry = assembly_metrics(
        assembly, prediction.poses, prediction.order, mode=options.mode, threshold=options.threshold
    )
    physics = details = None
    if options.physics:
        if judge is None:
            judge = functools.partial(physics_judge, fast=True) if options.fast_physics else physics_judge
        full = {
            "prediction": _jsonable(judge(assembly, prediction.poses, options.settle_seconds)),
            "ground_truth": _jsonable(judge(assembly, assembly.poses, options.settle_seconds)),
        }
        physics = {w: {k: p.get(k) for k in RECORD_KEYS} for w, p in full.items()}
        details = {
            "id": assembly.id,
            **{w: {k: v for k, v in p.items() if k not in RECORD_KEYS} for w, p in full.items()},
        }
    record = {
        "id": assembly.id,
        "category": assembly.category,
        "n_parts": assembly.n_parts,
        "geometry": geometry,
        "physics": physics,
    }
    return _jsonable(record), details


def _task(
    assembly: Assembly, prediction: Prediction, options: EvalOptions, judge: Judge | None
) -> tuple[str, tuple | None, str | None]:
    """Worker entry point: never raises, so one bad assembly cannot take the pool down."""
    try:
        return assembly.id, evaluate_assembly(assembly, prediction, options, judge), None
    except Exception as err:  # noqa: BLE001 - reported per assembly, the run goes on
        last = traceback.extract_tb(err.__traceback__)[-1]
        where = f"{Path(last.filename).name}:{last.lineno}"
        return assembly.id, None, f"{type(err).__name__}: {err} ({where})"


# ---------------------------------------------------------------- summaries


def _mean(values: list[Any]) -> float | None:
    vals = [float(v) for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def physics_stats(records: list[dict], which: str) -> dict[str, Any] | None:
    """Means of the P records ``which`` ("prediction" or "ground_truth") over ``records``.

    Adds ``interpenetrating`` (the fraction of assemblies with at least one interpenetrating pair)
    and ``displaced_fraction`` (the mean fraction of parts displaced in free settling).
    """
    ps = [r["physics"][which] for r in records if r.get("physics")]
    if not ps:
        return None
    out: dict[str, Any] = {"n": len(ps)}
    out["interpenetrating"] = _mean([bool(p.get("interpenetrating_pairs")) for p in ps])
    for k in P_MEAN_KEYS:
        out[k] = _mean([p.get(k) for p in ps])
    n_parts = [r["n_parts"] for r in records if r.get("physics")]
    out["displaced_fraction"] = _mean(
        [len(p.get("displaced_parts") or []) / n for p, n in zip(ps, n_parts, strict=True)]
    )
    return out


def _group_summary(records: list[dict]) -> dict[str, Any]:
    return {
        "n": len(records),
        "geometry": aggregate(r["geometry"] for r in records),
        "physics": {
            "prediction": physics_stats(records, "prediction"),
            "ground_truth": physics_stats(records, "ground_truth"),
        },
    }


def summarize(records: list[dict]) -> dict[str, Any]:
    """``{"overall": G, "per_category": {category: G}}`` with ``G`` the means of one group."""
    cats = sorted({r["category"] for r in records})
    return {
        "overall": _group_summary(records),
        "per_category": {c: _group_summary([r for r in records if r["category"] == c]) for c in cats},
    }


TABLE_PHYSICS = (
    "interpenetrating",
    "welded_stable",
    "free_stable",
    "connected",
    "rooted",
    "mean_displacement",
    "max_penetration_depth",
)


def summary_rows(summary: dict[str, Any]) -> list[dict[str, Any]]:
    """Flat table rows (one per category, then "overall") of a :func:`summarize` result."""
    rows = []
    groups = [*summary["per_category"].items(), ("overall", summary["overall"])]
    for name, g in groups:
        row: dict[str, Any] = {"scope": name, "n": g["n"]}
        for k in ("scd", "pa", "sr", "kt"):
            row[k] = g["geometry"][k]
        for which, tag in (("prediction", "pred"), ("ground_truth", "gt")):
            stats = g["physics"][which] or {}
            for k in TABLE_PHYSICS:
                row[f"{tag}_{k}"] = stats.get(k)
        rows.append(row)
    return rows


def record_row(rec: dict[str, Any]) -> dict[str, Any]:
    """One flat CSV row of a results record."""
    geo = rec["geometry"]
    row: dict[str, Any] = {"id": rec["id"], "category": rec["category"], "n_parts": rec["n_parts"]}
    for k in ("scd", "pa", "sr", "kt"):
        row[k] = geo[k]
    # A distance that overflowed is stored as null (JSON has no infinity): it is the largest.
    cds = geo["part_cd"] or []
    row["max_part_cd"] = None if not cds or None in cds else max(cds)
    for which, tag in (("prediction", "pred"), ("ground_truth", "gt")):
        p = (rec.get("physics") or {}).get(which) or {}
        row[f"{tag}_n_interpenetrating_pairs"] = len(p["interpenetrating_pairs"]) if p else None
        for k in P_MEAN_KEYS:
            row[f"{tag}_{k}"] = p.get(k)
        row[f"{tag}_n_displaced"] = len(p.get("displaced_parts") or []) if p else None
    return row


def _csv_text(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    if rows:
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if v is None else v) for k, v in row.items()})
    return buf.getvalue()


def format_summary(summary: dict[str, Any]) -> str:
    """A plain-text table of the summary for the terminal."""
    rows = summary_rows(summary)
    cols = [
        "scope",
        "n",
        "scd",
        "pa",
        "sr",
        "kt",
        "pred_interpenetrating",
        "gt_interpenetrating",
        "pred_welded_stable",
        "gt_welded_stable",
        "pred_free_stable",
        "gt_free_stable",
    ]
    head = ["", "n", "SCD", "PA", "SR", "KT", "pen", "pen(gt)", "weld", "weld(gt)", "free", "free(gt)"]

    def fmt(v: Any) -> str:
        if v is None:
            return "-"
        return f"{v:.3f}" if isinstance(v, float) else str(v)

    table = [head] + [[fmt(r[c]) for c in cols] for r in rows]
    widths = [max(len(line[k]) for line in table) for k in range(len(cols))]
    return "\n".join("  ".join(c.rjust(w) for c, w in zip(line, widths, strict=True)) for line in table)


# ---------------------------------------------------------------- run bookkeeping


def _fingerprint(source: PredictionSource, dataset: Any, options: EvalOptions) -> dict[str, Any]:
    ids_hash = hashlib.sha256("\n".join(dataset.ids).encode("utf-8")).hexdigest()
    body = {
        "predictions": source.fingerprint,
        "dataset_ids_sha256": ids_hash,
        "options": dataclasses.asdict(options),
    }
    digest = hashlib.sha256(json.dumps(body, sort_keys=True).encode("utf-8")).hexdigest()
    return {"fingerprint": digest, **body}


def run_fingerprint(source: PredictionSource, dataset: Any, options: EvalOptions) -> str:
    """The fingerprint ``run.json`` records for these inputs: a rerun with the same one resumes."""
    return _fingerprint(source, dataset, options)["fingerprint"]


def read_run(out: str | Path) -> dict[str, Any] | None:
    """The ``run.json`` of an evaluation folder; None when it is absent or unreadable."""
    try:
        run = json.loads((Path(out) / RUN).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    return run if isinstance(run, dict) else None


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
            what = [k for k in ("predictions", "dataset_ids_sha256", "options") if old.get(k) != run.get(k)]
            raise UserError(
                f"holds results of a different run ({', '.join(what) or 'fingerprint'} differ); "
                "choose another --out or pass --overwrite",
                out,
            )
    elif (out / RESULTS).exists():
        raise UserError("holds results.jsonl but no run.json; choose another --out or pass --overwrite", out)
    atomic_io.write_json(run_path, run)


RESULT_KEYS = ("id", "category", "n_parts", "geometry")
GEOMETRY_KEYS = ("scd", "pa", "sr", "kt", "part_cd")


def check_records(
    records: list[Any], path: Path, keys: tuple[str, ...] = RESULT_KEYS, hint: str = ""
) -> list[dict]:
    """``records`` when each is an object with ``keys`` and a string ``id``, else :class:`UserError`."""
    for k, r in enumerate(records):
        ok = isinstance(r, dict) and all(key in r for key in keys) and isinstance(r["id"], str)
        if ok and "geometry" in keys:
            ok = isinstance(r["geometry"], dict) and all(g in r["geometry"] for g in GEOMETRY_KEYS)
        if not ok:
            raise UserError(f"record {k + 1} is not an evaluation record{hint}", path)
    return records


def _load_existing(path: Path, keys: tuple[str, ...] = RESULT_KEYS) -> list[dict]:
    """Records already written; rewrites the file without a truncated last line if there is one."""
    if not path.exists():
        return []
    try:
        records = check_records(atomic_io.read_jsonl(path), path, keys, "; pass --overwrite to start afresh")
    except json.JSONDecodeError:
        raise UserError(
            "a record before the last line is corrupt; pass --overwrite to start afresh", path
        ) from None
    text = path.read_text(encoding="utf-8")
    complete = sum(1 for line in text.splitlines() if line.strip())
    if complete != len(records) or (text and not text.endswith("\n")):
        # Appending after a partial line would glue the next record onto it.
        atomic_io.write_text(path, "".join(json.dumps(r, allow_nan=False) + "\n" for r in records))
    return records


# ---------------------------------------------------------------- executors


def _run_serial(jobs: Iterator[tuple], judge: Judge | None) -> Iterator[tuple]:
    for asm, pred, options in jobs:
        yield _task(asm, pred, options, judge)


CRASH_MESSAGE = "the worker process died while evaluating it (a crash in native code)"


def _run_pool(jobs: Iterator[tuple], judge: Judge | None, workers: int) -> Iterator[tuple]:
    """Run jobs in a spawn process pool, surviving workers killed by native crashes.

    When a worker dies (an abort in PyBullet, FCL or CoACD), every task in flight is lost with it
    and the culprit is unknown. Those suspects are rerun one at a time in a fresh pool: a suspect
    that kills a worker on its own is reported as failed, the others complete normally.
    """
    ctx = get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
    inflight: dict[Future, tuple] = {}
    suspects: list[tuple] = []
    isolating = False
    pending = iter(jobs)
    exhausted = False
    try:
        while True:
            if isolating and not inflight:
                if suspects:
                    job = suspects.pop(0)
                    inflight[pool.submit(_task, *job, judge)] = job
                else:
                    isolating = False
            if not isolating:
                while not exhausted and len(inflight) < 2 * workers:
                    job = next(pending, None)
                    if job is None:
                        exhausted = True
                    else:
                        try:
                            inflight[pool.submit(_task, *job, judge)] = job
                        except BrokenProcessPool:
                            # A worker died since the last wait (its own future reports it below);
                            # this job never ran: it waits with the suspects for a fresh pool.
                            suspects.append(job)
                            break
            if not inflight:
                if not suspects:
                    break
                pool.shutdown(wait=False, cancel_futures=True)  # broken with nothing left to report it
                pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
                isolating = True
                continue
            done, _ = wait(inflight, return_when=FIRST_COMPLETED)
            broken = False
            for fut in done:
                job = inflight.pop(fut)
                try:
                    yield fut.result()
                except BrokenProcessPool:
                    broken = True
                    if isolating:
                        yield job[0].id, None, CRASH_MESSAGE
                    else:
                        suspects.append(job)
            if broken:
                suspects.extend(inflight.values())
                inflight.clear()
                pool.shutdown(wait=False, cancel_futures=True)
                pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
                isolating = True
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _run_ray(jobs: Iterator[tuple], judge: Judge | None, address: str, workers: int) -> Iterator[tuple]:
    try:
        import ray
    except ImportError:
        raise UserError("--ray needs the 'ray' package (pip install 'assembly-sim[ray]')") from None
    started = False
    if not ray.is_initialized():
        try:
            if address == "local":
                ray.init(num_cpus=max(1, workers), include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=address, log_to_driver=False)
        except (ConnectionError, ValueError, RuntimeError) as err:
            raise UserError(f"cannot connect to Ray at {address!r}: {err}") from None
        started = True
    remote = ray.remote(num_cpus=1)(_task)
    limit = 2 * max(1, workers if address == "local" else int(ray.cluster_resources().get("CPU", workers)))
    inflight: list = []
    ids: dict[Any, str] = {}

    def collect() -> tuple:
        nonlocal inflight
        done, inflight = ray.wait(inflight, num_returns=1)
        asm_id = ids.pop(done[0])
        try:
            return ray.get(done[0])
        except ray.exceptions.RayError as err:
            return asm_id, None, f"Ray task failed: {type(err).__name__}: {str(err).splitlines()[0]}"

    try:
        for job in jobs:
            while len(inflight) >= limit:
                yield collect()
            ref = remote.remote(*job, judge)
            ids[ref] = job[0].id
            inflight.append(ref)
        while inflight:
            yield collect()
    finally:
        for ref in inflight:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()


# ---------------------------------------------------------------- the run


def _stderr(message: str) -> None:
    tqdm.write(message, file=sys.stderr)


def run_evaluation(
    dataset: Any,
    source: PredictionSource,
    out_dir: str | Path,
    options: EvalOptions = EvalOptions(),
    workers: int = 1,
    ray_address: str | None = None,
    overwrite: bool = False,
    judge: Judge | None = None,
    progress: bool = True,
    log: Callable[[str], None] = _stderr,
    isolate: bool | None = None,
) -> dict[str, Any]:
    """Evaluate every assembly of ``dataset`` that ``source`` predicts; write the output folder.

    Args:
        dataset: a :class:`assembly_sim.datasets.folder.Dataset`.
        source: where the predictions come from (:func:`assembly_sim.evaluation.predictions.open_source`).
        out_dir: output folder (created; resumed when it holds a run with the same fingerprint).
        options: what to compute (physics on/off, settling time, metric mode and threshold).
        workers: processes (1 runs in this process); with Ray, the local instance's CPUs.
        ray_address: a Ray cluster address, or ``"local"``; None uses the local process pool.
        overwrite: discard results of a different run instead of refusing.
        judge: physics judge ``(assembly, poses, settle_seconds) -> P`` (default: the real one).
        progress: show a tqdm bar.
        log: where warnings and per-assembly failures go.
        isolate: evaluate in worker processes even with ``workers == 1``, so that a native crash
            (PyBullet, FCL and CoACD can abort the process) costs one assembly, not the run.
            Default: on when the real physics judge runs.
    Returns:
        The summary (also written to ``summary.json``) with ``"n_evaluated"``, ``"n_skipped"``
        (dataset ids without a prediction), ``"failed"`` ({id: message}) and ``"complete"``;
        plus ``"input_errors"`` (not in the file): the failed ids whose own files are bad (an
        unreadable assembly, a prediction that does not fit it), not the evaluation.
    """
    if workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    if not math.isfinite(options.settle_seconds) or options.settle_seconds < 0:
        raise UserError(f"--settle-seconds must be >= 0, got {options.settle_seconds}")
    if options.mode not in ("manual_pa", "image_pa"):
        raise UserError(f"unknown metrics mode {options.mode!r}")
    if not math.isfinite(options.threshold) or options.threshold <= 0:
        raise UserError(f"--threshold must be a positive number, got {options.threshold}")
    if len(dataset) == 0:
        raise UserError("dataset has no assemblies", dataset.root)
    out = Path(out_dir)
    skipped = source.check(dataset)
    run = {
        "version": RUN_VERSION,
        **_fingerprint(source, dataset, options),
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
    records = _load_existing(results_path)
    _load_existing(out / DETAILS, ("id",))  # drops a truncated last line before more is appended
    done = {r["id"] for r in records}
    wanted = source.ids()
    todo = [k for k in dataset.ids if (wanted is None or k in wanted) and k not in done]
    if done:
        log(f"resuming: {len(done)} assemblies already in {results_path}, {len(todo)} to go")
    failed: dict[str, str] = {}
    input_errors: list[str] = []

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
                yield asm, pred, options

    bar = tqdm(total=len(todo), desc="evaluate", unit="asm", disable=not progress, file=sys.stderr)
    if ray_address is not None:
        results = _run_ray(jobs(), judge, ray_address, workers)
    elif workers > 1 or (isolate if isolate is not None else options.physics and judge is None):
        results = _run_pool(jobs(), judge, workers)
    else:
        results = _run_serial(jobs(), judge)
    try:
        for asm_id, result, err in results:
            if err is not None:
                failed[asm_id] = err
                log(f"{asm_id}: failed: {err}")
            else:
                rec, details = result
                if details is not None:
                    atomic_io.append_jsonl(out / DETAILS, details)
                atomic_io.append_jsonl(results_path, rec)
                records.append(rec)
            bar.update(1)
    finally:
        bar.close()
        results.close()
        _write_summary(out, dataset, records, run, options, len(skipped), failed)
    return {**json.loads((out / SUMMARY).read_text(encoding="utf-8")), "input_errors": input_errors}


def _write_summary(
    out: Path,
    dataset: Any,
    records: list[dict],
    run: dict,
    options: EvalOptions,
    n_skipped: int,
    failed: dict[str, str],
) -> None:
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
    atomic_io.write_json(out / SUMMARY, _jsonable(summary))
    atomic_io.write_text(out / "summary.csv", _csv_text(summary_rows(summary)))
    atomic_io.write_text(out / "results.csv", _csv_text([record_row(r) for r in records]))


def default_workers() -> int:
    """A sensible ``--workers`` default: the CPUs this process may use."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


def read_details(out_dir: str | Path) -> dict[str, dict]:
    """The ``details.jsonl`` entries of an output folder by id (a rerun's later entry wins)."""
    path = Path(out_dir) / DETAILS
    try:
        return {d["id"]: d for d in check_records(atomic_io.read_jsonl(path), path, ("id",))}
    except json.JSONDecodeError:
        raise UserError("a record before the last line is corrupt", path) from None
