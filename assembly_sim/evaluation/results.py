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
import io
import json
import math
from pathlib import Path
from typing import Any

from assembly_sim import atomic_io
from assembly_sim.errors import UserError
from assembly_sim.evaluation.summary import record_row, summary_rows
from assembly_sim.jsonable import jsonable
from assembly_sim.physics.verdict import RECORD_FIELDS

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


def read_run(out: str | Path) -> dict[str, Any] | None:
    """The ``run.json`` of an evaluation folder; None when it is absent or unreadable."""
    try:
        run = json.loads((Path(out) / RUN).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    return run if isinstance(run, dict) else None


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _index_list(v: Any, n: int, pairs: bool) -> bool:
    if not isinstance(v, list):
        return False
    items = [i for pair in v if isinstance(pair, list) and len(pair) == 2 for i in pair] if pairs else v
    if pairs and len(items) != 2 * len(v):
        return False
    return all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i < n for i in items)


# P keys the report reads as part indices: pairs of them, and plain lists of them.
_PAIR_KEYS = tuple(k for k, m in RECORD_FIELDS.items() if m["lists"] == "pairs")
_INDEX_KEYS = tuple(k for k, m in RECORD_FIELDS.items() if m["lists"] == "parts")


def _physics_problem(which: str, p: Any, n: int) -> str | None:
    if not isinstance(p, dict):
        return f"'physics.{which}' must be an object"
    for key, v in p.items():
        where = f"'physics.{which}.{key}'"
        if key in _PAIR_KEYS or key in _INDEX_KEYS:
            if not _index_list(v, n, key in _PAIR_KEYS):
                kind = "pairs of part indices" if key in _PAIR_KEYS else "part indices"
                return f"{where} must be a list of {kind} below n_parts ({n})"
        elif not (v is None or isinstance(v, bool) or _is_number(v) or _numbers_within(v)):
            return f"{where} must be a number, true/false, null or a list of numbers, got {v!r:.40}"
    return None


def _numbers_within(v: Any) -> bool:
    """A list (of lists ...) of finite numbers."""
    return isinstance(v, list) and all(_is_number(x) or _numbers_within(x) for x in v)


def record_problem(r: Any, keys: tuple[str, ...] = RESULT_KEYS) -> str | None:
    """What makes ``r`` not an evaluation record (with ``keys``, of the right types), or None."""
    if not isinstance(r, dict):
        return "not a JSON object"
    missing = [k for k in keys if k not in r]
    if missing:
        return f"no {missing[0]!r}"
    if not isinstance(r["id"], str):
        return "'id' must be a string"
    if "geometry" not in keys:
        return None
    if not isinstance(r["category"], str):
        return "'category' must be a string"
    n = r["n_parts"]
    if not (isinstance(n, int) and not isinstance(n, bool) and n >= 1):
        return f"'n_parts' must be a positive integer, got {n!r:.40}"
    geo = r["geometry"]
    if not isinstance(geo, dict) or any(g not in geo for g in GEOMETRY_KEYS):
        return f"'geometry' must be an object with {', '.join(GEOMETRY_KEYS)}"
    for g in GEOMETRY_KEYS[:-1]:
        if not (geo[g] is None or _is_number(geo[g])):
            return f"'geometry.{g}' must be a finite number or null, got {geo[g]!r:.40}"
    cds = geo["part_cd"]
    if cds is not None and not (isinstance(cds, list) and all(c is None or _is_number(c) for c in cds)):
        return "'geometry.part_cd' must be a list of numbers (or nulls)"
    physics = r.get("physics")
    if physics is not None:
        if not isinstance(physics, dict):
            return "'physics' must be an object (prediction, ground_truth) or null"
        for which in ("prediction", "ground_truth"):
            problem = _physics_problem(which, physics.get(which), n)
            if problem:
                return problem
    if not isinstance(r.get("assembly_sha256", ""), str):
        return "'assembly_sha256' must be a string"
    return None


def _read_checked(path: Path, keys: tuple[str, ...], hint: str = "") -> list[dict]:
    """The records of a JSON-lines file, each checked (:func:`record_problem`).

    A truncated last line (an interrupted write) is dropped; anything else wrong is a
    :class:`UserError` naming the file and the line.
    """
    if not path.exists():
        return []
    lines = path.read_text(encoding="utf-8").splitlines()
    records = []
    for k, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            if k == len(lines) - 1:
                break  # interrupted mid-write: the record will be redone
            raise UserError(f"line {k + 1} is corrupt (not JSON){hint}", path) from None
        problem = record_problem(record, keys)
        if problem:
            raise UserError(f"line {k + 1} is not an evaluation record: {problem}{hint}", path)
        records.append(record)
    return records


def load_existing(path: Path, keys: tuple[str, ...] = RESULT_KEYS) -> list[dict]:
    """Records already written; rewrites the file without a truncated last line if there is one."""
    records = _read_checked(path, keys, "; pass --overwrite to start afresh")
    if not path.exists():
        return records
    text = path.read_text(encoding="utf-8")
    complete = sum(1 for line in text.splitlines() if line.strip())
    if complete != len(records) or (text and not text.endswith("\n")):
        # Appending after a partial line would glue the next record onto it.
        atomic_io.write_text(path, "".join(json.dumps(r, allow_nan=False) + "\n" for r in records))
    return records


def read_records(out_dir: str | Path) -> list[dict]:
    """The records of ``results.jsonl`` of an output folder (a :class:`UserError` if unfit)."""
    return _read_checked(Path(out_dir) / RESULTS, RESULT_KEYS)


def read_details(out_dir: str | Path) -> dict[str, dict]:
    """The ``details.jsonl`` entries of an output folder by id (a rerun's later entry wins)."""
    return {d["id"]: d for d in _read_checked(Path(out_dir) / DETAILS, ("id",))}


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
