"""The HTML/JSON plausibility report and its figures."""

from __future__ import annotations

import base64
import dataclasses
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from assembly_sim.cli import main
from assembly_sim.datasets.folder import index_entry, save_assembly, write_index
from assembly_sim.errors import UserError
from assembly_sim.evaluation import assess, pipeline
from assembly_sim.evaluation.predictions import NoisySource, open_source
from assembly_sim.physics.config import PhysicsConfig
from assembly_sim.physics.verdict import Verdict
from assembly_sim.report import plots
from assembly_sim.report.html import build_report, offending_parts, write_report
from tests.common import box_stack, box_table

EVIL = "<script>alert(1)</script>"


def judge_with_poses(assembly, poses, config, reference=None):
    """Fake judge: the top-most part of a prediction interpenetrates and falls 10 cm."""
    poses = assembly.poses if poses is None else poses
    poses = np.asarray(poses, dtype=np.float64)
    is_gt = np.allclose(poses, assembly.poses)
    top = int(np.argmax(poses[:, 2]))
    final = poses.copy()
    if not is_gt:
        final[top, 2] -= 0.1
    return Verdict(**{
        "max_penetration_depth": 0.0 if is_gt else 0.02,
        "max_overlap_fraction": 0.0,
        "interpenetrating_pairs": [] if is_gt else [[0, top]] if top else [[0, 1]],
        "new_interpenetrating_pairs": [] if is_gt else [[0, top]] if top else [[0, 1]],
        "plausible": is_gt,
        "connected": True,
        "rooted": True,
        "jointed_stable": is_gt,
        "joint_utilisation": 0.2 if is_gt else None,
        "unsupported_parts": [] if is_gt else [top],
        "contact_area": 0.05,
        "welded_stable": True,
        "free_stable": is_gt,
        "max_displacement": 0.0 if is_gt else 0.1,
        "mean_displacement": 0.0 if is_gt else 0.1 / assembly.n_parts,
        "max_rotation_deg": 0.0,
        "displaced_parts": [] if is_gt else [top],
        "start_poses": poses.tolist(),
        "final_poses_free": final.tolist(),
        "exploded": False,
    })


@pytest.fixture(scope="module")
def dataset_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ds")
    table = box_table()
    table = dataclasses.replace(table, id="table&1", category=EVIL)
    table.parts[0] = dataclasses.replace(table.parts[0], label="<top>")
    entries = []
    for asm in (table, box_stack(2), box_stack(3)):
        save_assembly(asm, root / asm.id)
        entries.append(index_entry(asm, asm.id))
    write_index(root, entries)
    return root


@pytest.fixture(scope="module")
def evaluated(dataset_root, tmp_path_factory) -> Path:
    from assembly_sim.datasets.opener import load_dataset

    out = tmp_path_factory.mktemp("eval")
    pipeline.run_evaluation(
        load_dataset(dataset_root),
        NoisySource(0.004, seed=1),
        out,
        assess.EvalOptions(physics_config=PhysicsConfig(settle_seconds=0.5)),
        judge=judge_with_poses,
        progress=False,
    )
    return out


def embedded_pngs(text: str) -> list[Image.Image]:
    return [
        Image.open(io.BytesIO(base64.b64decode(m)))
        for m in re.findall(r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text)
    ]


def test_report_files_and_summary_match_the_evaluation(evaluated):
    path = write_report(evaluated)
    assert path == evaluated / "report.html"
    text = path.read_text()
    data = json.loads((evaluated / "report.json").read_text())
    summary = json.loads((evaluated / "summary.json").read_text())
    assert data["summary"]["overall"] == summary["overall"]
    assert [r["scope"] for r in data["table"]] == [*sorted(["storage", EVIL]), "overall"]
    assert set(data["plots"]) == {"part_cd", "displacement", "penetration", "pa_vs_parts"}
    # 4 plots + 3 assembly pictures, all embedded (self-contained, no links to files).
    images = embedded_pngs(text)
    assert len(images) == 7
    assert "report_files" not in text and 'src="http' not in text
    pictures = data["pictures"]
    assert len(pictures) == 3 and all(p["new_interpenetrating"] and p["unsupported"] for p in pictures)
    assert len(data["assemblies"]) == 3
    # The summary table shows the overall PA.
    assert f"{summary['overall']['geometry']['pa']:.3f}" in text


def test_report_escapes_every_inserted_text(evaluated):
    text = build_report(evaluated)[0]
    assert EVIL not in text and "<top>" not in text
    assert html_escaped(EVIL) in text and "&lt;top&gt;" in text and "table&amp;1" in text


def html_escaped(s: str) -> str:
    import html

    return html.escape(s)


def test_pictures_are_capped_and_worst_first(evaluated):
    _, data = build_report(evaluated, max_assemblies=1)
    assert len(data["pictures"]) == 1
    # Worst first: most offending parts, then lower PA, then higher SCD.
    ids = [r["id"] for r in data["assemblies"]]
    assert data["pictures"][0]["id"] == ids[0]
    text, data = build_report(evaluated, pictures=False)
    assert data["pictures"] == [] and len(embedded_pngs(text)) == 4
    with pytest.raises(UserError, match="max-assemblies"):
        build_report(evaluated, max_assemblies=-1)


def test_report_without_physics_draws_prediction_from_the_source(dataset_root, tmp_path):
    from assembly_sim.datasets.opener import load_dataset

    ds = load_dataset(dataset_root)
    pipeline.run_evaluation(
        ds, NoisySource(0.05), tmp_path, assess.EvalOptions(physics=False), progress=False
    )
    text, data = build_report(tmp_path, max_assemblies=2)
    assert set(data["plots"]) == {"part_cd", "pa_vs_parts"}
    images = embedded_pngs(text)
    assert len(images) == 4
    # Two panels (ground truth, prediction) instead of three.
    assert images[-1].width < 2.2 * images[-1].height


def test_report_without_the_dataset_omits_pictures_with_a_note(dataset_root, evaluated, tmp_path):
    run = json.loads((evaluated / "run.json").read_text())
    moved = tmp_path / "eval"
    moved.mkdir()
    for name in ("results.jsonl", "details.jsonl", "summary.json"):
        (moved / name).write_bytes((evaluated / name).read_bytes())
    (moved / "run.json").write_text(json.dumps({**run, "dataset": str(tmp_path / "gone")}))
    text, data = build_report(moved)
    assert "Pictures omitted" in text and data["pictures"] == []
    text, data = build_report(moved, dataset=dataset_root, max_assemblies=1)
    assert len(data["pictures"]) == 1


def test_report_of_a_folder_without_results_is_a_user_error(tmp_path, capsys):
    with pytest.raises(UserError, match="no results.jsonl"):
        build_report(tmp_path)
    assert main(["report", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no results.jsonl" in err


def test_cli_report(evaluated, capsys):
    assert main(["report", str(evaluated), "--max-assemblies", "2"]) == 0
    shown = capsys.readouterr()
    assert "report.html" in shown.out and "report pictures" in shown.err
    assert len(json.loads((evaluated / "report.json").read_text())["pictures"]) == 2
    assert main(["report", str(evaluated), "--max-assemblies", "1", "--no-progress"]) == 0
    assert capsys.readouterr().err == ""


def test_offending_parts():
    pred = {"interpenetrating_pairs": [[3, 1], [1, 2], [4, 5]],
            "new_interpenetrating_pairs": [[3, 1], [1, 2]], "unsupported_parts": [4, 0]}
    rec = {"physics": {"prediction": pred}}
    assert offending_parts(rec) == {"new_interpenetrating": [1, 2, 3], "unsupported": [0, 4]}
    assert offending_parts({"physics": None}) == {"new_interpenetrating": [], "unsupported": []}


# ---------------------------------------------------------------- figures


def red_pixels(img: np.ndarray) -> int:
    img = img.astype(int)
    return int(
        np.sum((img[..., 0] > 150) & (img[..., 0] - img[..., 1] > 60) & (img[..., 0] - img[..., 2] > 60))
    )


@pytest.mark.parametrize("renderer", ["manual", "mpl"])
def test_assembly_picture_tints_offending_parts(renderer):
    asm = box_table()
    moved = asm.poses.copy()
    moved[0, 2] += 0.05
    plain = np.asarray(Image.open(io.BytesIO(plots.assembly_picture(asm, moved, moved, [], 120, renderer))))
    tinted = np.asarray(Image.open(io.BytesIO(plots.assembly_picture(asm, moved, moved, [0], 120, renderer))))
    assert plain.shape == tinted.shape == (120, 3 * 120 + 2 * 6, 3)
    assert red_pixels(plain) == 0
    # Red in the two prediction panels only, none in the ground-truth panel.
    assert red_pixels(tinted[:, 126:246]) > 200 and red_pixels(tinted[:, 252:]) > 200
    assert red_pixels(tinted[:, :120]) == 0


def test_assembly_picture_survives_an_exploded_simulation():
    asm = box_stack(2)
    after = asm.poses.copy()
    after[1, :3] = np.nan
    img = Image.open(io.BytesIO(plots.assembly_picture(asm, asm.poses, after, [1], 100)))
    assert img.size == (3 * 100 + 12, 100)


def test_dataset_plots_are_pngs(evaluated):
    recs = [json.loads(line) for line in (evaluated / "results.jsonl").read_text().splitlines()]
    for png in (
        plots.part_cd_histogram(recs),
        plots.displacement_histogram(recs),
        plots.penetration_histogram(recs),
        plots.pa_vs_parts(recs),
    ):
        img = Image.open(io.BytesIO(png))
        assert img.format == "PNG" and img.width >= 400


def test_report_uses_the_ground_truth_run_too(dataset_root, tmp_path):
    from assembly_sim.datasets.opener import load_dataset

    pipeline.run_evaluation(
        load_dataset(dataset_root),
        open_source("gt"),
        tmp_path,
        assess.EvalOptions(),
        judge=judge_with_poses,
        progress=False,
    )
    _, data = build_report(tmp_path)
    over = data["summary"]["overall"]["physics"]
    assert over["prediction"]["free_stable"] == 1.0 == over["ground_truth"]["free_stable"]
    assert all(not p["new_interpenetrating"] for p in data["pictures"])
