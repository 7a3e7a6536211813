"""The results folder of an evaluation: its files, and reading and writing them.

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
"physics": {"prediction": P, "ground_truth": P}, "assembly_sha256"}`` with ``"physics": null``
under ``--no-physics``; ``assembly_sha256`` identifies the assembly the record was computed from
(:mod:`~assembly_sim.evaluation.fingerprint`).

This module and :mod:`~assembly_sim.evaluation.summary` are all a reader of results needs (the
report imports nothing else of the evaluation); neither imports the physics.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from assembly_sim import atomic_io
from assembly_sim.errors import UserError
from assembly_sim.evaluation.summary import record_row, summary_rows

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

RESULT_KEYS = ("id", "category", "n_parts", "geometry")
GEOMETRY_KEYS = ("scd", "pa", "sr", "kt", "part_cd")


def jsonable(obj: Any) -> Any:
    """Plain JSON types; non-finite floats become None (JSON has no NaN)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        obj = dataclasses.asdict(obj)
    elif hasattr(obj, "to_dict") and callable(obj.to_dict):
        obj = obj.to_dict()
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    return obj


def read_run(out: str | Path) -> dict[str, Any] | None:
    """The ``run.json`` of an evaluation folder; None when it is absent or unreadable."""
    try:
        run = json.loads((Path(out) / RUN).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    return run if isinstance(run, dict) else None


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


def load_existing(path: Path, keys: tuple[str, ...] = RESULT_KEYS) -> list[dict]:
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


def read_records(out_dir: str | Path) -> list[dict]:
    """The records of ``results.jsonl`` of an output folder (a :class:`UserError` if unfit)."""
    path = Path(out_dir) / RESULTS
    try:
        return check_records(atomic_io.read_jsonl(path), path)
    except json.JSONDecodeError:
        raise UserError("results.jsonl has a corrupt record", path) from None


def read_details(out_dir: str | Path) -> dict[str, dict]:
    """The ``details.jsonl`` entries of an output folder by id (a rerun's later entry wins)."""
    path = Path(out_dir) / DETAILS
    try:
        return {d["id"]: d for d in check_records(atomic_io.read_jsonl(path), path, ("id",))}
    except json.JSONDecodeError:
        raise UserError("a record before the last line is corrupt", path) from None


def csv_text(rows: list[dict[str, Any]]) -> str:
    """``rows`` as CSV text, columns from the first row; None is an empty cell."""
    buf = io.StringIO()
    if rows:
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if v is None else v) for k, v in row.items()})
    return buf.getvalue()


def write_summary_files(out: Path, summary: dict[str, Any], records: list[dict]) -> dict[str, Any]:
    """Write ``summary.json``, ``summary.csv`` and ``results.csv`` (records in the order given);
    returns the summary as written (plain JSON types)."""
    summary = jsonable(summary)
    atomic_io.write_json(out / SUMMARY, summary)
    atomic_io.write_text(out / "summary.csv", csv_text(summary_rows(summary)))
    atomic_io.write_text(out / "results.csv", csv_text([record_row(r) for r in records]))
    return summary
