"""``assembly-sim refine``: its output contract, its one-line errors, going on past a broken
assembly, and resuming after an interruption.

Interruptions are simulated deterministically (a patched refinement raises ``KeyboardInterrupt``
on its k-th call, in this process); the worker pool itself is exercised by the CLI calls.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from assembly_sim.cli import main
from assembly_sim.datasets import folder
from assembly_sim.datasets.opener import load_dataset
from assembly_sim.errors import UserError
from assembly_sim.evaluation.predictions import open_source
from assembly_sim.predictions_file import read_predictions
from assembly_sim.refine import run as refine_run
from assembly_sim.refine.config import RefineConfig
from tests.common import box_stack, box_table


def _messages(err: str) -> list[str]:
    """stderr lines without progress bars and PyBullet's banner."""
    return [s for s in re.split(r"[\r\n]", err) if s.strip() and not re.search(r"\[\d+:\d\d", s)
            and not s.startswith("pybullet build time")]


def _run(capsys, *argv) -> tuple[int, list[str], str]:
    rc = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return rc, _messages(captured.err), captured.out


def _one_line_error(rc: int, lines: list[str], *needles: str) -> None:
    assert rc == 2, lines
    assert len(lines) == 1 and lines[0].startswith("assembly-sim refine: error: "), lines
    for n in needles:
        assert n in lines[0], (n, lines[0])


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    """A 3-assembly dataset: a box table and stacks of 2 and 3 boxes."""
    root = tmp_path_factory.mktemp("refine") / "data"
    asms = [box_table(), box_stack(2), box_stack(3)]
    for a in asms:
        folder.save_assembly(a, root / a.id)
    folder.write_index(root, [folder.index_entry(a, a.id) for a in asms])
    return root


@pytest.fixture
def data(template, tmp_path) -> Path:
    return Path(shutil.copytree(template, tmp_path / "data"))


def _sunk(data: Path, path: Path, dz: float = -0.025) -> Path:
    """A predictions file: the ground truth with each assembly's last part sunk ``dz``, the table's
    order reversed (an order is kept as predicted, whatever it is)."""
    preds = {}
    for a in load_dataset(data):
        poses = a.poses.copy()
        poses[-1, 2] += dz
        order = list(reversed(a.order)) if a.id == "box_table" else list(a.order)
        preds[a.id] = {"order": order, "poses": poses.tolist()}
    path.write_text(json.dumps(preds))
    return path


def test_refine_writes_a_predictions_file_that_evaluate_reads(data, tmp_path, capsys):
    preds = _sunk(data, tmp_path / "pred.json")
    out = tmp_path / "refined.json"
    rc, lines, stdout = _run(capsys, "refine", data, "--predictions", preds, "--out", out, "--no-progress")
    assert rc == 0, lines
    assert re.search(r"plausible \(judged alone\): 0 of 3 before, [123] of 3 after", stdout), stdout
    assert f"predictions: {out} (3 assemblies" in stdout
    assert f"settings and per-assembly summaries: {refine_run.run_file(out)}" in stdout
    refined = read_predictions(out).predictions
    given = read_predictions(preds).predictions
    assert list(refined) == list(given)  # dataset order
    for key, pred in refined.items():
        assert pred.order == given[key].order  # the order is kept
        assert pred.poses.shape == given[key].poses.shape
    assert not refine_run.partial_dir(out).exists()  # finished: no partial results left
    # The settings and each assembly's summary are kept beside the output.
    record = json.loads(refine_run.run_file(out).read_text())
    assert record["options"]["config"] == RefineConfig().to_json()
    assert record["predictions_spec"] == str(preds)
    assert list(record["assemblies"]) == list(refined)
    assert all(not s["plausible_before"] and s["seconds"] > 0 for s in record["assemblies"].values())
    rc, lines, stdout = _run(capsys, "evaluate", data, "--predictions", out, "--out", tmp_path / "ev",
                             "--physics-modes", "jointed", "--no-progress")
    assert rc == 0, lines
    rc, lines, _ = _run(capsys, "refine", data, "--predictions", preds, "--out", out, "--no-progress")
    _one_line_error(rc, lines, str(out), "already exists", "--overwrite")


def test_refine_bad_input_is_one_line_error(data, tmp_path, capsys):
    out = tmp_path / "r.json"
    base = ["refine", data, "--out", out, "--no-progress", "--predictions"]
    _one_line_error(*_run(capsys, "refine", tmp_path / "nope", "--predictions", "gt", "--out", out)[:2],
                    str(tmp_path / "nope"))
    _one_line_error(*_run(capsys, *base, tmp_path / "missing.json")[:2], "missing.json", "not found")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    _one_line_error(*_run(capsys, *base, bad)[:2], str(bad), "malformed JSON")
    bad.write_text(json.dumps({"ghost": {"poses": [[0, 0, 0, 1, 0, 0, 0]]}}))
    _one_line_error(*_run(capsys, *base, bad)[:2], str(bad), "'ghost' is not in the dataset")
    bad.write_text(json.dumps({"stack2": {"poses": [[0, 0, 0, 1, 0, 0, 0]]}}))
    _one_line_error(*_run(capsys, *base, bad)[:2], str(bad), "1 poses but the assembly has 2 parts")
    _one_line_error(*_run(capsys, *base, "noisy:abc")[:2], "noisy:SIGMA")
    _one_line_error(*_run(capsys, *base, "gt", "--workers", "0")[:2], "--workers")
    _one_line_error(*_run(capsys, *base, "gt", "--task-timeout", "-1")[:2], "--task-timeout")
    _one_line_error(*_run(capsys, "refine", data, "--predictions", "gt", "--out", tmp_path)[:2],
                    str(tmp_path), "not a folder")
    assert not out.exists()


def test_refine_goes_on_past_a_broken_assembly_and_retries_it(data, tmp_path, capsys):
    points = data / "stack2" / "points.npy"
    good = points.read_bytes()
    np.save(points, np.full((2, 1000, 3), np.nan, np.float32))
    out = tmp_path / "r.json"
    argv = ["refine", data, "--predictions", "gt", "--out", out, "--no-progress"]
    rc, lines, stdout = _run(capsys, *argv)
    assert rc == 2 and any(str(data / "stack2") in line and "finite" in line for line in lines), lines
    assert "1 failed" in stdout and set(read_predictions(out).predictions) == {"box_table", "stack3"}
    assert refine_run.partial_dir(out).exists()  # unfinished: a rerun retries the broken one
    points.write_bytes(good)
    rc, lines, stdout = _run(capsys, *argv)
    assert rc == 0 and any("2 assemblies already refined" in line for line in lines), lines
    assert set(read_predictions(out).predictions) == {"box_table", "stack2", "stack3"}


_REAL_TASK = refine_run.refine_task


def _interrupt_on(monkeypatch, k: int) -> list:
    """Make the refinement raise KeyboardInterrupt on its ``k``-th call (0: never); the call log."""
    real, calls = _REAL_TASK, []

    def flaky(payload):
        calls.append(payload[0].id)
        if len(calls) == k:
            raise KeyboardInterrupt
        return real(payload)

    monkeypatch.setattr(refine_run, "refine_task", flaky)
    return calls


def test_an_interrupted_refine_resumes_and_refuses_other_inputs(data, tmp_path, monkeypatch):
    ds = load_dataset(data)
    preds = _sunk(data, tmp_path / "pred.json")
    out = tmp_path / "r.json"
    calls = _interrupt_on(monkeypatch, 2)
    with pytest.raises(KeyboardInterrupt):
        refine_run.refine_dataset(ds, open_source(str(preds)), out, progress=False, isolate=False)
    assert not out.exists()  # nothing half-done is presented as the result
    kept = (refine_run.partial_dir(out) / refine_run.RECORDS).read_text()
    assert kept.count("\n") == 1
    # Other predictions into the same unfinished run are refused, not mixed in.
    other = _sunk(data, tmp_path / "other.json", dz=-0.03)
    with pytest.raises(UserError, match="other inputs"):
        refine_run.refine_dataset(ds, open_source(str(other)), out, progress=False, isolate=False)
    calls = _interrupt_on(monkeypatch, 0)  # no more interruptions
    logged = []
    run = refine_run.refine_dataset(ds, open_source(str(preds)), out, progress=False, isolate=False,
                                    log=logged.append)
    assert run.complete and run.resumed == 1 and len(calls) == 2  # only those left
    assert any("resuming: 1 assemblies already refined" in m for m in logged)
    assert set(read_predictions(out).predictions) == {a.id for a in ds}
    assert not refine_run.partial_dir(out).exists()


def test_a_resume_refines_again_an_assembly_that_changed(data, tmp_path, monkeypatch):
    preds = _sunk(data, tmp_path / "pred.json")
    out = tmp_path / "r.json"
    _interrupt_on(monkeypatch, 3)
    with pytest.raises(KeyboardInterrupt):
        refine_run.refine_dataset(load_dataset(data), open_source(str(preds)), out, progress=False,
                                  isolate=False)
    meta_path = data / "box_table" / "assembly.json"
    meta = json.loads(meta_path.read_text())
    meta["labels"][0] = "tabletop"  # the assembly is not what it was when it was refined
    meta_path.write_text(json.dumps(meta))
    calls = _interrupt_on(monkeypatch, 0)
    logged = []
    run = refine_run.refine_dataset(load_dataset(data), open_source(str(preds)), out, progress=False,
                                    isolate=False, log=logged.append)
    assert run.complete and any("box_table: the assembly changed" in m for m in logged)
    assert sorted(calls) == ["box_table", "stack3"]


def test_the_demo_refines_again_only_for_other_inputs(data, tmp_path):
    from assembly_sim import demo

    preds, out = _sunk(data, tmp_path / "pred.json"), tmp_path / "refined.json"
    first = demo._refine(data, preds, out, 1, False)
    assert first["assemblies"] == 3 and first["plausible_after"] > first["plausible_before"]
    assert demo._refine(data, preds, out, 1, False) == {"resumed": True}  # the same inputs: kept
    _sunk(data, preds, dz=-0.02)  # other predictions (another checkpoint's)
    assert demo._refine(data, preds, out, 1, False)["assemblies"] == 3
    refine_run.run_file(out).write_text("{not json")  # a record it cannot read: refined again
    assert demo._refine(data, preds, out, 1, False)["assemblies"] == 3
