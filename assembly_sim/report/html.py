"""The physical-plausibility report of an evaluation folder: ``report.html`` and ``report.json``.

``report.html`` is one self-contained file (CSS inline, every image an embedded base64 PNG) so it
can be mailed. It holds the summary table (SCD, PA, SR, KT and, prediction beside ground truth, the
plausible rate first, then new and any interpenetration, jointed, welded and free stability,
connected and rooted rates, max penetration depth) per category and overall, the dataset
plots, the worst assemblies' pictures (ground truth, prediction before and after settling,
offending parts in red) and a table of every assembly, worst first. ``report.json`` holds the
same data (the plots by name and caption).
Every piece of text that comes from the data is HTML-escaped.

With ``refined`` (the evaluation folder of the same assemblies' refined predictions, ``assembly-sim
refine``; the demo writes both), the report shows both side by side: a summary table for each,
and per pictured assembly the prediction, the refined prediction and the refined prediction
after free settling, with a line of figures for each.

"Worst first" ranks assemblies by the number of offending parts (in a new interpenetrating pair,
or held by nothing in the jointed mode), then by lower PA, then by higher SCD.
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from assembly_sim import atomic_io
from assembly_sim.errors import UserError
from assembly_sim.evaluation import results, summary
from assembly_sim.jsonable import jsonable
from assembly_sim.physics.verdict import RECORD_FIELDS
from assembly_sim.report import plots

MAX_PICTURES = 200
MAX_TABLE_ROWS = 2000


OFFENDING = {k: m for k, m in RECORD_FIELDS.items() if m["offending"]}


def offending_parts(record: dict[str, Any]) -> dict[str, list[int]]:
    """Per offending figure of the prediction (a new interpenetrating pair, held by nothing in the
    jointed mode: :data:`OFFENDING`), named by its summary name, the parts it names."""
    p = (record.get("physics") or {}).get("prediction") or {}
    out = {}
    for key, meta in OFFENDING.items():
        items = p.get(key) or []
        parts = (i for pair in items for i in pair) if meta["lists"] == "pairs" else items
        out[meta["rate"]] = sorted({int(i) for i in parts})
    return out


def _badness(record: dict[str, Any]) -> tuple:
    off = offending_parts(record)
    n_off = len(set().union(*off.values()))
    geo = record["geometry"]
    pa = -math.inf if geo["pa"] is None else geo["pa"]
    scd = math.inf if geo["scd"] is None else geo["scd"]  # an overflowed distance is the largest
    return (-n_off, pa, -scd, record["id"])


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _cell(v: Any, digits: int = 3) -> str:
    """The text of a table cell: formatted, then escaped, whatever the value's type."""
    return html.escape(_fmt(v, digits))


def _img(png: bytes, alt: str) -> str:
    data = base64.b64encode(png).decode("ascii")
    return f'<img src="data:image/png;base64,{data}" alt="{html.escape(alt)}">'


SUMMARY_COLUMNS = [
    ("n", "n", None),
    ("SCD ×10³", "scd", None),
    ("PA", "pa", None),
    ("SR", "sr", None),
    ("KT", "kt", None),
    *[(summary.TABLE_TITLES[k], k, "pg") for k in summary.TABLE_PHYSICS],
]


def _summary_table(rows: list[dict[str, Any]]) -> str:
    head1 = ['<th rowspan="2">scope</th>']
    head2 = []
    for title, _, kind in SUMMARY_COLUMNS:
        if kind is None:
            head1.append(f'<th rowspan="2">{html.escape(title)}</th>')
        else:
            head1.append(f'<th colspan="2">{html.escape(title)}</th>')
            head2 += ['<th class="pred">pred</th>', '<th class="gt">GT</th>']
    body = []
    for row in rows:
        cls = ' class="overall"' if row["scope"] == "overall" else ""
        cells = [f"<td>{html.escape(str(row['scope']))}</td>"]
        for _, key, kind in SUMMARY_COLUMNS:
            if kind is None:
                cells.append(f"<td>{_cell(row[key])}</td>")
            else:
                cells.append(f'<td class="pred">{_cell(row["pred_" + key])}</td>')
                cells.append(f'<td class="gt">{_cell(row["gt_" + key])}</td>')
        body.append(f"<tr{cls}>{''.join(cells)}</tr>")
    return (
        f'<table class="summary"><thead><tr>{"".join(head1)}</tr><tr>{"".join(head2)}</tr></thead>'
        f"<tbody>{''.join(body)}</tbody></table>"
    )


def _row_key(key: str) -> str:
    """The column of a record key in :func:`~assembly_sim.evaluation.summary.record_row`, less
    its ``pred_``/``gt_`` prefix (lists are counted)."""
    return f"n_{key}" if RECORD_FIELDS[key]["lists"] else key


ASSEMBLY_COLUMNS = [
    ("id", "id"),
    ("category", "category"),
    ("parts", "n_parts"),
    ("SCD", "scd"),
    ("PA", "pa"),
    ("SR", "sr"),
    ("KT", "kt"),
    *[(f"{m['title']}{' pairs' if m['lists'] == 'pairs' else ''} (pred/GT)",
       (f"pred_{_row_key(k)}", f"gt_{_row_key(k)}")) for k, m in RECORD_FIELDS.items() if m["column"]],
]


def _assembly_table(rows: list[dict[str, Any]]) -> str:
    head = "".join(f"<th>{html.escape(t)}</th>" for t, _ in ASSEMBLY_COLUMNS)
    body = []
    for row in rows:
        cells = []
        for _, key in ASSEMBLY_COLUMNS:
            if isinstance(key, tuple):
                cells.append(f"<td>{_cell(row[key[0]])} / {_cell(row[key[1]])}</td>")
            else:
                cells.append(f"<td>{_cell(row[key])}</td>")
        body.append(f"<tr>{''.join(cells)}</tr>")
    return f'<table class="assemblies"><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>'


CSS = """
body { font-family: -apple-system, Segoe UI, Helvetica, Arial, sans-serif; margin: 24px; color: #222; }
h1 { margin-bottom: 4px; } .meta { color: #555; font-size: 13px; margin-bottom: 18px; }
table { border-collapse: collapse; font-size: 13px; margin: 8px 0 20px; }
th, td { border: 1px solid #ccc; padding: 3px 7px; text-align: right; }
th { background: #f0f0f0; } td:first-child { text-align: left; }
tr.overall td { font-weight: bold; background: #fafafa; }
th.pred { color: #c0392b; } th.gt { color: #2c7fb8; } td.gt { color: #2c7fb8; }
.plots img { width: 48%; min-width: 380px; margin: 0 1% 10px 0; border: 1px solid #ddd; }
.card { border: 1px solid #ddd; padding: 8px 10px; margin: 0 0 14px; }
.card img { max-width: 100%; } .card h3 { margin: 2px 0 6px; font-size: 15px; }
.card p { margin: 4px 0; font-size: 13px; } .bad { color: #c0392b; } .note { color: #777; font-size: 13px; }
"""


def _resolve_dataset(out: Path, run: dict, dataset: str | Path | None) -> Any:
    from assembly_sim.datasets.opener import load_dataset

    if dataset is not None:
        return load_dataset(dataset)
    recorded = run.get("dataset")
    if recorded and Path(recorded).is_dir():
        try:
            return load_dataset(recorded)
        except UserError:
            return None
    return None


def _prediction_poses(out: Path, run: dict, assembly: Any) -> np.ndarray | None:
    """Predicted poses of a run without physics details: from the copy or a regenerated source."""
    from assembly_sim.evaluation.predictions import FileSource, open_source

    spec = run.get("predictions_spec", "")
    try:
        if (out / "predictions.json").exists() and spec not in ("gt",) and not spec.startswith("noisy:"):
            src = FileSource(out / "predictions.json", warn=lambda m: None)
        else:
            src = open_source(spec, seed=run.get("seed") or 0)
        pred = src.predict(assembly)
    except UserError:
        return None
    return None if pred is None else pred.poses


def build_report(
    out_dir: str | Path,
    dataset: str | Path | None = None,
    max_assemblies: int = 12,
    pictures: bool = True,
    progress: bool = True,
    refined: str | Path | None = None,
) -> tuple[str, dict[str, Any]]:
    """Build the report of an evaluation folder (and of its refined predictions' evaluation
    folder ``refined``, see the module docstring). Returns ``(html_text, report_json)``."""
    out = Path(out_dir)
    if not (out / results.RESULTS).is_file():
        raise UserError("no results.jsonl: not an 'assembly-sim evaluate' output folder", out)
    if not 0 <= max_assemblies <= MAX_PICTURES:
        raise UserError(f"--max-assemblies must be between 0 and {MAX_PICTURES}, got {max_assemblies}")
    run = results.read_run(out) or {}
    records = results.read_records(out)
    if not records:
        raise UserError("results.jsonl holds no records yet", out / results.RESULTS)
    details = results.read_details(out)
    options = run.get("options") or {}
    mode = options.get("mode", "manual_pa")
    threshold = float(options.get("threshold", 0.01))
    means = summary.summarize(records)
    table = summary.summary_rows(means)
    has_physics = any(r.get("physics") for r in records)
    ranked = sorted(records, key=_badness)
    refined_records, refined_details, refined_table = {}, {}, None
    if refined is not None:
        refined_dir = Path(refined)
        if not (refined_dir / results.RESULTS).is_file():
            raise UserError("no results.jsonl: not an 'assembly-sim evaluate' output folder", refined_dir)
        refined_records = {r["id"]: r for r in results.read_records(refined_dir)}
        refined_details = results.read_details(refined_dir)
        refined_means = summary.summarize(list(refined_records.values()))
        refined_table = summary.summary_rows(refined_means)

    plot_specs = [
        ("part_cd", "Part chamfer distances", lambda: plots.part_cd_histogram(records, threshold, mode))
    ]
    if has_physics:
        plot_specs += [
            ("displacement", "Free-settling displacement", lambda: plots.displacement_histogram(records)),
            ("penetration", "Interpenetration depth", lambda: plots.penetration_histogram(records)),
        ]
    plot_specs.append(("pa_vs_parts", "PA vs number of parts", lambda: plots.pa_vs_parts(records)))
    plot_html = [_img(make(), caption) for _, caption, make in plot_specs]

    cards: list[str] = []
    pictured: list[dict[str, Any]] = []
    picture_note = ""
    if pictures and max_assemblies > 0:
        ds = _resolve_dataset(out, run, dataset)
        if ds is None:
            picture_note = (
                "Pictures omitted: the dataset recorded in run.json is not readable here (pass --dataset)."
            )
        else:
            chosen = [r for r in ranked if r["id"] in ds][:max_assemblies]
            for rec in tqdm(chosen, desc="report pictures", unit="asm", leave=False, disable=not progress):
                card, info = _card(out, run, ds, rec, details.get(rec["id"]),
                                   refined_records.get(rec["id"]), refined_details.get(rec["id"]))
                cards.append(card)
                pictured.append(info)

    rows = [summary.record_row(r) for r in ranked]
    meta = {
        "folder": str(out),
        "predictions": run.get("predictions_spec"),
        "fingerprint": run.get("fingerprint"),
        "dataset": run.get("dataset"),
        "options": options,
        "n_assemblies": len(records),
    }
    report = {
        "meta": meta,
        "summary": means,
        "table": table,
        "plots": {name: caption for name, caption, _ in plot_specs},
        "pictures": pictured,
        "assemblies": rows,
    }
    if refined_table is not None:
        report["refined"] = {"folder": str(refined), "summary": refined_means, "table": refined_table,
                             "assemblies": [summary.record_row(r) for r in refined_records.values()]}
    opts = ", ".join(f"{k}={v}" for k, v in options.items())
    shown = rows[:MAX_TABLE_ROWS]
    more = f" (first {MAX_TABLE_ROWS} of {len(rows)})" if len(rows) > MAX_TABLE_ROWS else ""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        "<title>assembly-sim plausibility report</title>",
        f"<style>{CSS}</style></head><body>",
        "<h1>Physical-plausibility report</h1>",
        f'<div class="meta">predictions: <b>{html.escape(str(meta["predictions"]))}</b> · '
        f"dataset: {html.escape(str(meta['dataset']))} · {len(records)} assemblies · "
        f"{html.escape(opts)}</div>",
        "<h2>Summary</h2>",
        '<p class="note">Geometry: SCD ×10³, PA and SR in [0, 1], KT in [-1, 1], means over assemblies. '
        "Physics: rates over assemblies, prediction (red) beside the ground truth of the same "
        "assemblies (blue). plausible: no new interpenetration, connected, rooted and jointed-stable; "
        "new interpenetration: a pair deeper than the ground truth's own; interpenetrating: any "
        "pair past the thresholds (the ground truth's are the product's own joints).</p>",
        _summary_table(table),
    ]
    if refined_table is not None:
        parts += [
            "<h2>Summary, refined predictions</h2>",
            '<p class="note">The same predictions after physics-aware refinement (assembly-sim refine: '
            "each part moved a little, overlaps pushed apart, near contacts closed, parts lowered onto "
            "their supports; kept only where the judge rates it better), judged the same way.</p>",
            _summary_table(refined_table),
        ]
    parts += [
        "<h2>Plots</h2>",
        f'<div class="plots">{"".join(plot_html)}</div>',
    ]
    if cards or picture_note:
        parts += [
            f"<h2>Worst assemblies ({len(cards)} of {len(records)})</h2>",
            '<p class="note">Ground truth, prediction as placed (lowered onto the ground), and after '
            "free settling (with refined predictions: the prediction, the refined prediction and the "
            "refined prediction after free settling); parts in a new interpenetration or held by "
            "nothing in red.</p>",
            f'<p class="note">{html.escape(picture_note)}</p>' if picture_note else "",
            *cards,
        ]
    parts += [
        f"<h2>All assemblies, worst first{html.escape(more)}</h2>",
        _assembly_table(shown),
        "</body></html>",
    ]
    return "\n".join(parts), jsonable(report)


def _figures(rec: dict, off: dict[str, list[int]], labels: list[str], prefix: str = "") -> list[str]:
    """A card's lines of figures for one evaluation record (HTML for the offending parts)."""
    geo = rec["geometry"]
    p = (rec.get("physics") or {}).get("prediction")
    lines = [f"{prefix}SCD {_fmt(geo['scd'])} · PA {_fmt(geo['pa'])} · SR {_fmt(geo['sr'])} · "
             f"KT {_fmt(geo['kt'])}"]
    if p:
        lines.append(prefix + " · ".join(
            f"{m['title']} {_fmt(len(p.get(k) or []) if m['lists'] else p.get(k), 4)}"
            for k, m in RECORD_FIELDS.items() if m["table"]
        ))
        for meta in OFFENDING.values():
            if off[meta["rate"]]:
                names = ", ".join(f"{i} ({labels[i]})" for i in off[meta["rate"]])
                lines.append(f'<span class="bad">{html.escape(prefix + meta["offending"])}: '
                             f'{html.escape(names)}</span>')
    return lines


def _card(out: Path, run: dict, ds: Any, rec: dict, det: dict | None, refined: dict | None = None,
          refined_det: dict | None = None) -> tuple[str, dict[str, Any]]:
    asm = ds.get(rec["id"])
    off = offending_parts(rec)
    bad = sorted(set().union(*off.values()))
    pred_det = (det or {}).get("prediction") or {}
    before = pred_det.get("start_poses") or None  # empty: the judge ran no geometry
    after = pred_det.get("final_poses_free") or None
    if before is None:
        before = _prediction_poses(out, run, asm)
        after = None
    p = (rec.get("physics") or {}).get("prediction")
    labels = [asm.parts[i].label or "part" for i in range(asm.n_parts)]
    lines = _figures(rec, off, labels)
    refined_poses = refined_after = None
    refined_bad: list[int] = []
    if refined is not None:
        refined_off = offending_parts(refined)
        refined_bad = sorted(set().union(*refined_off.values()))
        lines += _figures(refined, refined_off, labels, prefix="refined: ")
        r_det = (refined_det or {}).get("prediction") or {}
        refined_poses = r_det.get("start_poses") or None
        refined_after = r_det.get("final_poses_free") or None
    if pred_det.get("exploded"):
        lines.append('<span class="bad">the simulation blew up (reported as unstable)</span>')
    if before is None:
        picture = '<p class="note">no predicted poses available for a picture</p>'
    elif refined_poses is not None:
        png = plots.refined_picture(
            asm, np.asarray(before, dtype=np.float64), bad, np.asarray(refined_poses, dtype=np.float64),
            None if refined_after is None else np.asarray(refined_after, dtype=np.float64), refined_bad)
        picture = _img(png, f"assembly {rec['id']}: prediction and refined prediction")
    else:
        stopped = bool((p or {}).get("free_truncated"))
        png = plots.assembly_picture(
            asm, np.asarray(before, dtype=np.float64), None if after is None else np.asarray(after), bad,
            after_title="free settling, first displacement" if stopped else "after free settling",
        )
        picture = _img(png, f"assembly {rec['id']}")
    title = f"{rec['id']} — {rec['category']}, {rec['n_parts']} parts"
    body = "".join(
        f"<p>{line}</p>" if line.startswith("<span") else f"<p>{html.escape(line)}</p>" for line in lines
    )
    card = f'<div class="card"><h3>{html.escape(title)}</h3>{body}{picture}</div>'
    return card, {"id": rec["id"], **off}


def write_report(
    out_dir: str | Path,
    dataset: str | Path | None = None,
    max_assemblies: int = 12,
    pictures: bool = True,
    progress: bool = True,
    refined: str | Path | None = None,
) -> Path:
    """Write ``report.html`` and ``report.json`` into the evaluation folder; returns the HTML path.

    ``refined``: the evaluation folder of the refined predictions, shown beside (see
    :func:`build_report`)."""
    text, data = build_report(out_dir, dataset, max_assemblies, pictures, progress, refined)
    out = Path(out_dir)
    atomic_io.write_json(out / "report.json", data)
    return atomic_io.write_text(out / "report.html", text)
