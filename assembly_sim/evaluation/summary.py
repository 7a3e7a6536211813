"""Summaries of evaluation records: means per category and overall, and their flat table rows.

Pure functions of the records (no files, no physics), shared by the evaluation, which writes
``summary.json`` and the CSV tables, and the report, which recomputes them from ``results.jsonl``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from assembly_sim.metrics.assembly_metrics import aggregate
from assembly_sim.physics.verdict import RECORD_FIELDS, RECORD_KEYS, SUMMARY_KINDS

# Lists of pairs or parts summarise as the fraction of assemblies having any ("interpenetrating",
# "new_interpenetrating", ...), every other figure as its mean (booleans average to rates).
LIST_RATES = {k: m["rate"] for k, m in RECORD_FIELDS.items() if m["lists"]}
P_MEAN_KEYS = tuple(k for k in RECORD_KEYS if SUMMARY_KINDS[k] != "count")
SUMMARY_NAMES = {k: LIST_RATES.get(k, k) for k in RECORD_KEYS}
"""The name of each record key's figure in summaries."""


def _mean(values: list[Any]) -> float | None:
    vals = [float(v) for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def physics_stats(records: list[dict], which: str) -> dict[str, Any] | None:
    """Means of the P records ``which`` ("prediction" or "ground_truth") over ``records``.

    Each list key gives the fraction of assemblies where it is not empty (:data:`LIST_RATES`),
    and ``displaced_fraction`` is the mean fraction of parts displaced in free settling.
    """
    ps = [r["physics"][which] for r in records if r.get("physics")]
    if not ps:
        return None
    out: dict[str, Any] = {"n": len(ps)}
    for key, name in LIST_RATES.items():
        out[name] = _mean([bool(p.get(key)) for p in ps])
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


TABLE_PHYSICS = tuple(SUMMARY_NAMES[k] for k, m in RECORD_FIELDS.items() if m["table"])
"""The physics figures of the summary table, prediction beside ground truth."""
TABLE_TITLES = {SUMMARY_NAMES[k]: m["title"] for k, m in RECORD_FIELDS.items()}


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
        for k in RECORD_KEYS:
            if SUMMARY_KINDS[k] == "count":
                row[f"{tag}_n_{k}"] = len(p.get(k) or []) if p else None
            else:
                row[f"{tag}_{k}"] = p.get(k)
    return row


def format_summary(summary: dict[str, Any]) -> str:
    """A plain-text table of the summary for the terminal."""
    rows = summary_rows(summary)
    terminal = ("plausible", "new_interpenetrating", "jointed_stable", "welded_stable", "free_stable")
    cols = ["scope", "n", "scd", "pa", "sr", "kt"]
    head = ["", "n", "SCD", "PA", "SR", "KT"]
    for k in terminal:
        cols += [f"pred_{k}", f"gt_{k}"]
        head += [TABLE_TITLES[k].split()[0], "(gt)"]

    def fmt(v: Any) -> str:
        if v is None:
            return "-"
        return f"{v:.3f}" if isinstance(v, float) else str(v)

    table = [head] + [[fmt(r[c]) for c in cols] for r in rows]
    widths = [max(len(line[k]) for line in table) for k in range(len(cols))]
    return "\n".join("  ".join(c.rjust(w) for c, w in zip(line, widths, strict=True)) for line in table)
