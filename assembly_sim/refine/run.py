"""``assembly-sim refine``: every predicted assembly of a dataset refined, into one predictions file.

:func:`refine_dataset` refines each assembly that the source predicts (:func:`~assembly_sim.
refine.refinement.refine_poses`, in worker processes) and writes the refined poses as a
predictions file of the same contract (DESIGN "File contracts"; the predicted order is kept),
through the one predictions writer, so ``evaluate`` reads it like any other.

Resume: while a run is unfinished its results live beside the output, in ``OUT.partial/``:
``run.json`` (what identifies the inputs: the predictions, the dataset's ids, the settings) and
``refined.jsonl`` (one record per refined assembly, appended as each finishes). A rerun with the
same inputs continues from there (a truncated last line, left by an interruption, is redone); a
rerun with other inputs is refused (``overwrite`` starts afresh); a finished assembly whose data
changed since is refined again. The output file is written when the run ends (also with some
assemblies failed: the others are kept), and beside it ``OUT.run.json``: the run's inputs and
settings (``run.json``'s record) and each refined assembly's summary (its verdicts before and
after, how far it moved, its seconds); the partial folder is removed once every assembly is
refined. An existing output without a partial folder is refused unless ``overwrite``.

A broken assembly (unreadable, or a prediction that does not fit it) is named and skipped; a
refinement that fails or outlives ``task_timeout`` is named too; the run goes on.
"""

from __future__ import annotations

import json
import shutil
import statistics
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from assembly_sim import atomic_io, interrupt
from assembly_sim.errors import UserError
from assembly_sim.evaluation.fingerprint import DIGEST_KEY, assembly_digest, run_identity
from assembly_sim.evaluation.predictions import PredictionSource
from assembly_sim.predictions_file import Prediction, write_predictions
from assembly_sim.refine.config import RefineConfig
from assembly_sim.refine.pool import Task, run_pool, run_task
from assembly_sim.refine.refinement import refine_poses

PARTIAL_SUFFIX = ".partial"
RUN = "run.json"
RECORDS = "refined.jsonl"
RECORD_KEYS = ("id", "poses", "summary", DIGEST_KEY)
VERSION = 1  # of the partial folder's contents
DEFAULT_TASK_TIMEOUT = 600.0


@dataclass
class RefineRun:
    """The outcome of :func:`refine_dataset`.

    Attributes:
        out: the predictions file written (None when nothing was refined).
        records: per refined assembly (dataset order) its record: ``id``, ``order``, ``poses``
            and ``summary`` (:meth:`~assembly_sim.refine.refinement.Refinement.summary`).
        n_skipped: dataset assemblies without a prediction.
        resumed: assemblies found already refined by an earlier run.
        failed: per failed assembly, why.
        input_errors: the failed ids whose own data is bad (not the refinement).
    """

    out: Path | None
    records: list[dict[str, Any]]
    n_skipped: int = 0
    resumed: int = 0
    failed: dict[str, str] = field(default_factory=dict)
    input_errors: list[str] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        """Every predicted assembly is refined."""
        return not self.failed

    def count(self, key: str) -> int:
        """How many records have a true ``summary[key]`` (e.g. ``"plausible_after"``)."""
        return sum(1 for r in self.records if r["summary"].get(key))

    @property
    def median_seconds(self) -> float | None:
        """Median wall time of one refinement."""
        times = [r["summary"]["seconds"] for r in self.records]
        return statistics.median(times) if times else None


def run_record(source: PredictionSource, dataset: Any, config: RefineConfig) -> dict[str, Any]:
    """What identifies a refine run's inputs (its ``run.json``); ``["fingerprint"]`` sums it up."""
    return {**run_identity(source, dataset, {"refine_version": VERSION, "config": config.to_json()}),
            "predictions_spec": source.spec, "dataset": str(Path(dataset.root).resolve())}


def partial_dir(out: str | Path) -> Path:
    """Where an unfinished run into ``out`` keeps its results."""
    out = Path(out)
    return out.with_name(out.name + PARTIAL_SUFFIX)


def run_file(out: str | Path) -> Path:
    """Where the finished run into ``out`` records its settings and summaries."""
    out = Path(out)
    return out.with_name(out.name + "." + RUN)


def finished_run(out: str | Path) -> dict[str, Any] | None:
    """The record of a finished run into ``out`` (``run_file``): None when there is no output,
    the run is unfinished, or its record is missing or unreadable."""
    out = Path(out)
    if not out.exists() or partial_dir(out).exists():
        return None
    try:
        record = json.loads(run_file(out).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


def refine_task(payload: tuple) -> dict[str, Any]:
    """Worker entry point: refine one ``(assembly, prediction, config)``; the record's body."""
    assembly, prediction, config = payload
    r = refine_poses(assembly, prediction.poses, prediction.order, config)
    return {"poses": r.poses.tolist(), "summary": r.summary()}


def _stderr(message: str) -> None:
    tqdm.write(message, file=sys.stderr)


def _read_records(path: Path) -> list[dict]:
    """Records of ``refined.jsonl``; a truncated last line is dropped (and cut from the file)."""
    if not path.exists():
        return []
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    records = []
    for k, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            if k == len(lines) - 1:
                break  # interrupted mid-write: redone
            raise UserError(f"line {k + 1} is corrupt; pass --overwrite to start afresh", path) from None
        if not isinstance(rec, dict) or any(key not in rec for key in RECORD_KEYS):
            raise UserError(f"line {k + 1} is not a refine record; pass --overwrite to start afresh", path)
        records.append(rec)
    if len(records) != sum(1 for line in lines if line.strip()) or (text and not text.endswith("\n")):
        atomic_io.write_text(path, "".join(json.dumps(r) + "\n" for r in records))
    return records


def _prepare(out: Path, partial: Path, run: dict, overwrite: bool) -> None:
    """Refuse to mix runs or to replace a finished output; with ``overwrite`` start afresh."""
    if out.is_dir():
        raise UserError("--out must be a file path, not a folder", out)
    if overwrite:
        shutil.rmtree(partial, ignore_errors=True)
        out.unlink(missing_ok=True)
        run_file(out).unlink(missing_ok=True)
    elif (partial / RUN).exists():
        try:
            old = json.loads((partial / RUN).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            raise UserError("run.json is unreadable; pass --overwrite to start afresh", partial) from None
        if not isinstance(old, dict) or old.get("fingerprint") != run["fingerprint"]:
            keys = ("predictions", "dataset_ids_sha256", "options")
            what = [k for k in keys if not isinstance(old, dict) or old.get(k) != run.get(k)]
            raise UserError(
                f"holds an unfinished refine run of other inputs ({', '.join(what) or 'fingerprint'} "
                "differ); pass --overwrite to start afresh",
                partial,
            )
    elif out.exists():
        raise UserError("already exists; pass --overwrite to replace it", out)
    partial.mkdir(parents=True, exist_ok=True)
    atomic_io.write_json(partial / RUN, run)


def refine_dataset(
    dataset: Any,
    source: PredictionSource,
    out: str | Path,
    config: RefineConfig | None = None,
    workers: int = 1,
    overwrite: bool = False,
    progress: bool = True,
    log: Callable[[str], None] = _stderr,
    task_timeout: float | None = DEFAULT_TASK_TIMEOUT,
    isolate: bool = True,
) -> RefineRun:
    """Refine every assembly of ``dataset`` that ``source`` predicts; write the refined predictions.

    Args:
        dataset: a :class:`~assembly_sim.datasets.dataset.Dataset`.
        source: the predictions (:func:`assembly_sim.evaluation.predictions.open_source`).
        out: the predictions file to write (see the module docstring for resume).
        config: the refinement settings (default :class:`RefineConfig`).
        workers: worker processes.
        overwrite: discard an earlier run's results and output.
        progress: show a tqdm bar.
        log: where per-assembly failures and warnings go.
        task_timeout: seconds one refinement may take before its worker is stopped (None: none).
        isolate: refine in worker processes (False: in this process, no timeout; for tests).
    """
    config = config or RefineConfig()
    if workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    if task_timeout is not None and not task_timeout > 0:
        raise UserError(f"--task-timeout must be a positive number of seconds, got {task_timeout}")
    if len(dataset) == 0:
        raise UserError("dataset has no assemblies", dataset.root)
    out = Path(out)
    skipped = source.check(dataset)
    run = run_record(source, dataset, config)
    partial = partial_dir(out)
    _prepare(out, partial, run, overwrite)
    result = RefineRun(None, [], n_skipped=len(skipped))
    records = {r["id"]: r for r in _read_records(partial / RECORDS)}
    for key in list(records):
        try:
            changed = key not in dataset or assembly_digest(dataset.get(key)) != records[key][DIGEST_KEY]
        except UserError as err:
            result.failed[key] = str(err)
            result.input_errors.append(key)
            log(f"{key}: {err}")
            del records[key]
            continue
        if changed:
            log(f"{key}: the assembly changed since it was refined; refining it again")
            del records[key]
    result.resumed = len(records)
    wanted = source.ids()
    todo = [k for k in dataset.ids if (wanted is None or k in wanted) and k not in records
            and k not in result.failed]
    if records:
        log(f"resuming: {len(records)} assemblies already refined in {partial}, {len(todo)} to go")
    pending: dict[str, tuple[str, list[int] | None]] = {}
    bar = tqdm(total=len(todo), desc="refine", unit="asm", disable=not progress, file=sys.stderr)

    def tasks() -> Iterator[Task]:
        for key in todo:
            try:
                asm = dataset.get(key)
                pred = source.predict(asm)
            except UserError as err:
                result.failed[key] = str(err)
                result.input_errors.append(key)
                log(f"{key}: {err}")
                bar.update(1)
                continue
            if pred is None:
                bar.update(1)
                continue
            pending[key] = (assembly_digest(asm), pred.order)
            yield key, (asm, pred, config)

    results = (run_pool(refine_task, tasks(), workers, task_timeout) if isolate
               else (run_task(refine_task, t) for t in tasks()))
    try:
        for key, body, err in results:
            digest, order = pending.pop(key)
            if err is not None:
                result.failed[key] = err
                log(f"{key}: failed: {err}")
            else:
                rec = {"id": key, "order": order, **body, DIGEST_KEY: digest}
                with interrupt.deferred():
                    atomic_io.append_jsonl(partial / RECORDS, rec)
                    records[key] = rec
            bar.update(1)
    finally:
        bar.close()
        results.close()
    rank = {k: i for i, k in enumerate(dataset.ids)}
    result.records = sorted(records.values(), key=lambda r: rank.get(r["id"], len(rank)))
    if result.records:
        write_predictions(out, {r["id"]: Prediction(r["poses"], r["order"]) for r in result.records})
        summaries = {r["id"]: r["summary"] for r in result.records}
        atomic_io.write_json(run_file(out), {**run, "assemblies": summaries})
        result.out = out
    if result.complete:
        shutil.rmtree(partial, ignore_errors=True)
    return result
