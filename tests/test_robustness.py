"""The whole CLI under bad input and interruptions (the cases other test files leave out).

The standard every command is held to: bad input is one error line naming the file and the
problem, exit status 2, no traceback; nothing already written is lost or silently overwritten;
long jobs interrupted by Ctrl-C exit with 130 and a rerun continues where they stopped. Ctrl-C is
simulated deterministically here by a patched function that raises ``KeyboardInterrupt`` on its
k-th call; real SIGINT and SIGTERM to CLI subprocesses are in ``tests/test_interrupts.py``.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from assembly_sim import demo
from assembly_sim.cli import main
from assembly_sim.commands import generate as generate_command
from assembly_sim.commands.render import render_dataset
from assembly_sim.datasets import folder, procedural
from assembly_sim.datasets.opener import load_dataset
from assembly_sim.evaluation import assess, pipeline
from assembly_sim.evaluation.executors import CRASH_MESSAGE
from assembly_sim.evaluation.predictions import open_source
from assembly_sim.evaluation.summary import record_row
from assembly_sim.manual import writing as manual_writing
from assembly_sim.physics.config import PhysicsConfig
from assembly_sim.physics.verdict import Verdict
from tests.common import box_stack, box_table

P_RECORD = Verdict(plausible=True, connected=True, rooted=True, jointed_stable=True, joint_utilisation=0.0,
                   welded_stable=True, free_stable=True, max_displacement=0.0, mean_displacement=0.0,
                   max_rotation_deg=0.0).record()


# ---------------------------------------------------------------------------------- helpers


def messages(err: str) -> list[str]:
    """The lines of ``err`` without progress bars (tqdm redraws them with carriage returns)."""
    segments = re.split(r"[\r\n]", err)
    return [s for s in segments if s.strip() and not re.search(r"\[\d+:\d\d", s)
            and not s.startswith("pybullet build time")]


def run(capsys, *argv) -> tuple[int, list[str]]:
    """``main(argv)`` and the messages it wrote to stderr."""
    rc, lines, _ = run_out(capsys, *argv)
    return rc, lines


def run_out(capsys, *argv) -> tuple[int, list[str], str]:
    """``main(argv)``, the messages it wrote to stderr and its stdout."""
    rc = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return rc, messages(captured.err), captured.out


def assert_one_line_error(rc: int, lines: list[str], *needles: str) -> None:
    """Exit status 2 and exactly one ``assembly-sim CMD: error:`` line holding every needle."""
    assert rc == 2, lines
    assert len(lines) == 1 and re.match(r"assembly-sim \w+: error: ", lines[0]), lines
    assert "Traceback" not in lines[0]
    for n in needles:
        assert n in lines[0], (n, lines[0])


def interrupt_after(monkeypatch, owner, name: str, k: int) -> list:
    """Make ``owner.name`` raise KeyboardInterrupt on its ``k``-th call; returns the call log."""
    real = getattr(owner, name)
    calls = []

    def flaky(*args, **kwargs):
        calls.append(1)
        if len(calls) == k:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(owner, name, flaky)
    return calls


def fake_judge(assembly, poses, config, reference=None):
    """A physics judge stand-in (a fixed stable record)."""
    poses = assembly.poses if poses is None else poses
    return Verdict(**P_RECORD)


def stamps(root: Path, pattern: str) -> dict[str, int]:
    """Modification times of the files under ``root`` matching ``pattern``."""
    return {str(p.relative_to(root)): p.stat().st_mtime_ns for p in sorted(root.glob(pattern))}


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    """A 3-assembly dataset (box table, stacks of 2 and 3) with single-view manuals at 64 px."""
    root = tmp_path_factory.mktemp("robust") / "data"
    asms = [box_table(), box_stack(2), box_stack(3)]
    for a in asms:
        folder.save_assembly(a, root / a.id)
    folder.write_index(root, [folder.index_entry(a, a.id) for a in asms])
    render_dataset(root, size=64, progress=False)
    return root


@pytest.fixture
def data(template, tmp_path) -> Path:
    """A fresh copy of the template dataset."""
    return Path(shutil.copytree(template, tmp_path / "data"))


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """An untrained ``tiny`` checkpoint (the file format is the point, not the weights)."""
    from model.checkpoint import build_models, save_checkpoint
    from model.config import load_config

    cfg = load_config("tiny")
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "model.safetensors", cfg, build_models(cfg))


def cut(path: Path, fraction: float = 0.5) -> None:
    """Truncate ``path`` to ``fraction`` of its bytes (a write interrupted by a crash)."""
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * fraction)])


def index_of(root: Path) -> dict:
    return json.loads((root / "index.json").read_text())


def write_index(root: Path, entries) -> None:
    (root / "index.json").write_text(json.dumps({"format": "assembly-sim-dataset", "version": 1,
                                                  "assemblies": entries}))


def replicate(root: Path, copies: int) -> int:
    """Replace the dataset by ``copies`` renamed copies of each of its assemblies; returns the count."""
    entries = []
    for e in index_of(root)["assemblies"]:
        for k in range(copies):
            name = f"{e['id']}_{k}"
            shutil.copytree(root / e["path"], root / name)
            meta = json.loads((root / name / "assembly.json").read_text())
            (root / name / "assembly.json").write_text(json.dumps({**meta, "id": name}))
            entries.append({**e, "id": name, "path": name})
    write_index(root, entries)
    return len(entries)


# ---------------------------------------------------------------------------------- datasets


@pytest.mark.parametrize(
    "damage, needle",
    [
        (lambda r: (r / "index.json").write_text("[]"), "not an assembly-sim-dataset index"),
        (lambda r: write_index(r, [{"id": 5, "path": "stack2"}]), "must be strings"),
        (lambda r: write_index(r, index_of(r)["assemblies"] * 2), "listed twice"),
        (lambda r: write_index(r, [{"id": "x", "path": "/etc"}]), "leaves the dataset folder"),
        (lambda r: write_index(r, [{"id": "x", "path": "../x"}]), "leaves the dataset folder"),
        (lambda r: write_index(r, [{"id": "stack2", "path": "stack2", "n_parts": "two"}]), "'n_parts'"),
    ],
    ids=["list", "int-id", "duplicate-ids", "absolute-path", "dotdot-path", "n_parts-string"],
)
@pytest.mark.parametrize("command", ["render", "evaluate", "convert", "decompose"])
def test_malformed_index_is_one_line_error(data, tmp_path, capsys, damage, needle, command):
    damage(data)
    argv = {
        "render": ["render", data],
        "evaluate": ["evaluate", data, "--predictions", "gt", "--no-physics", "--out", tmp_path / "ev"],
        "convert": ["convert", data, "--out", tmp_path / "cv"],
        "decompose": ["decompose", data, "--cache", tmp_path / "hulls", "--no-progress"],
    }[command]
    assert_one_line_error(*run(capsys, *argv), str(data / "index.json"), needle)


def test_index_id_that_is_not_the_assemblys_own_is_refused(data, tmp_path, capsys):
    entries = index_of(data)["assemblies"]
    entries[1]["id"] = "renamed"  # results would be keyed by another id than the index's
    write_index(data, entries)
    rc, lines = run(capsys, *_evaluate(data, tmp_path / "ev"))
    assert rc == 2 and any("assembly.json" in line and "'renamed'" in line for line in lines), lines
    ids = [json.loads(line)["id"] for line in (tmp_path / "ev" / "results.jsonl").read_text().splitlines()]
    assert ids == ["box_table", "stack3"]


def test_part_mesh_that_is_a_folder_is_one_line_error(data, capsys):
    obj = data / "stack2" / "parts" / "01.obj"
    obj.unlink()
    obj.mkdir()
    rc, lines = run(capsys, "render", data, "--overwrite")
    # render goes on past the broken assembly, names it in one warning line, and exits 2 at the end.
    assert rc == 2 and len(lines) == 1, lines
    assert lines[0].startswith(f"warning: {obj}: unreadable OBJ") and "Traceback" not in lines[0]
    assert (data / "stack3" / "manual" / "manual.json").exists()


@pytest.mark.parametrize("command", ["render", "evaluate", "decompose", "rollout", "predict"])
def test_empty_dataset_is_one_line_error(data, tmp_path, capsys, checkpoint, command):
    write_index(data, [])
    argv = {
        "render": ["render", data],
        "evaluate": ["evaluate", data, "--predictions", "gt", "--out", tmp_path / "ev"],
        "decompose": ["decompose", data, "--cache", tmp_path / "hulls"],
        "rollout": ["rollout", "--dataset", data, "--no-physics", "--no-progress"],
        "predict": ["predict", data, "--checkpoint", checkpoint, "--out", tmp_path / "p.json"],
    }[command]
    assert_one_line_error(*run(capsys, *argv), str(data), "no assemblies")
    assert not (tmp_path / "ev" / "results.jsonl").exists()


def test_argument_errors_are_one_line_too(capsys):
    with pytest.raises(SystemExit) as info:
        main(["evaluate", "somewhere"])
    lines = messages(capsys.readouterr().err)
    assert info.value.code == 2 and len(lines) == 1 and "--predictions" in lines[0]
    with pytest.raises(SystemExit) as info:
        main(["render", "x", "--size", "big"])
    lines = messages(capsys.readouterr().err)
    assert info.value.code == 2 and len(lines) == 1 and "invalid int value" in lines[0]


@pytest.mark.parametrize("command", ["generate", "evaluate", "render", "rollout"])
def test_output_path_under_a_file_is_one_line_error(data, tmp_path, capsys, command):
    afile = tmp_path / "file"
    afile.write_text("x")
    below = afile / "sub"
    argv = {
        "generate": ["generate", "--count", "1", "--out", below],
        "evaluate": ["evaluate", data, "--predictions", "gt", "--no-physics", "--out", below],
        "render": ["render", data, "--overwrite", "--size", "16"],
        "rollout": ["rollout", "--episodes", "1", "--no-physics", "--no-progress", "--json", below / "j"],
    }[command]
    if command == "render":  # a manual folder that is a file
        shutil.rmtree(data / "stack2" / "manual")
        (data / "stack2" / "manual").write_text("x")
    rc, lines = run(capsys, *argv)
    assert_one_line_error(rc, lines, "Not a directory")
    assert afile.read_text() == "x"


# ---------------------------------------------------------------------------------- generate


def test_generate_index_with_broken_entries_is_refused_and_kept(tmp_path, capsys):
    out = tmp_path / "ds"
    assert run(capsys, "generate", "--count", "2", "--out", out)[0] == 0
    write_index(out, [{"id": "chair_000000"}])  # no "path"
    before = (out / "index.json").read_bytes()
    assert_one_line_error(*run(capsys, "generate", "--count", "2", "--out", out), "index.json", "unreadable")
    assert (out / "index.json").read_bytes() == before


def test_generate_regenerates_an_assembly_json_damaged_beyond_json(tmp_path, capsys):
    out = tmp_path / "ds"
    assert run(capsys, "generate", "--count", "2", "--out", out)[0] == 0
    kept = (out / "chair_000001" / "assembly.json").stat().st_mtime_ns
    (out / "chair_000000" / "assembly.json").write_text('{"metadata": 5, "category": "chair"}')
    assert run(capsys, "generate", "--count", "2", "--out", out)[0] == 0
    assert load_dataset(out).get("chair_000000").n_parts == procedural.generate("chair", 0).n_parts
    assert (out / "chair_000001" / "assembly.json").stat().st_mtime_ns == kept


def test_generate_interrupted_before_the_preview_adds_it_on_rerun(tmp_path, monkeypatch, capsys):
    out = tmp_path / "ds"
    interrupt_after(monkeypatch, generate_command, "write_preview", 2)
    assert run(capsys, "generate", "--count", "3", "--out", out, "--preview")[0] == 130
    assert (out / "chair_000001" / "assembly.json").exists()  # saved, its preview not yet
    assert not (out / "chair_000001" / "preview.png").exists()
    first = (out / "chair_000000" / "preview.png").stat().st_mtime_ns
    monkeypatch.undo()
    assert run(capsys, "generate", "--count", "3", "--out", out, "--preview")[0] == 0
    assert all((out / f"chair_00000{k}" / "preview.png").exists() for k in range(3))
    assert (out / "chair_000000" / "preview.png").stat().st_mtime_ns == first
    assert run(capsys, "generate", "--count", "3", "--out", out, "--obj")[0] == 0  # a later --obj too
    assert all((out / f"chair_00000{k}" / "assembled.obj").exists() for k in range(3))


# ---------------------------------------------------------------------------------- convert


def test_convert_refuses_a_folder_holding_another_dataset(data, tmp_path, capsys):
    other = tmp_path / "generated"
    assert run(capsys, "generate", "--count", "1", "--out", other)[0] == 0
    before = (other / "index.json").read_bytes()
    assert_one_line_error(*run(capsys, "convert", data, "--out", other), str(other), "another dataset")
    assert (other / "index.json").read_bytes() == before
    afile = tmp_path / "file"
    afile.write_text("x")
    assert_one_line_error(*run(capsys, "convert", data, "--out", afile), "not a folder")


def test_convert_interrupted_resumes_and_redoes_a_damaged_assembly(data, tmp_path, monkeypatch, capsys):
    out = tmp_path / "cv"
    interrupt_after(monkeypatch, folder, "save_assembly", 3)
    assert run(capsys, "convert", data, "--out", out)[0] == 130
    first = (out / "box_table" / "assembly.json").stat().st_mtime_ns
    cut(out / "stack2" / "assembly.json")  # as if another tool had damaged it
    monkeypatch.undo()
    assert run(capsys, "convert", data, "--out", out)[0] == 0
    assert (out / "box_table" / "assembly.json").stat().st_mtime_ns == first
    assert load_dataset(out).ids == load_dataset(data).ids
    assert run(capsys, "convert", data, "--out", out)[0] == 0  # converting again is a no-op


# ---------------------------------------------------------------------------------- render


def test_render_interrupted_resumes_without_redoing_finished_manuals(data, monkeypatch, capsys):
    for sub in data.glob("*/manual"):
        shutil.rmtree(sub)
    interrupt_after(monkeypatch, manual_writing, "render_manual", 2)
    assert run(capsys, "render", data, "--size", "64")[0] == 130
    done = stamps(data, "box_table/manual/*")
    assert "box_table/manual/manual.json" in done
    assert not (data / "stack2" / "manual" / "manual.json").exists()
    monkeypatch.undo()
    rc, _, stdout = run_out(capsys, "render", data, "--size", "64")
    assert rc == 0 and "2 rendered, 1 already present" in stdout
    assert stamps(data, "box_table/manual/*") == done
    assert all((data / a / "manual" / "manual.json").exists() for a in ("stack2", "stack3"))


def test_render_redoes_manuals_drawn_at_another_size_or_seed(data, capsys):
    # The template's manuals are drawn at 64 px with seed 0.
    assert "0 rendered, 3 already present" in run_out(capsys, "render", data, "--size", "64")[2]
    assert "3 rendered, 0 already present" in run_out(capsys, "render", data, "--size", "32")[2]
    manual = json.loads((data / "stack2" / "manual" / "manual.json").read_text())
    assert (manual["height"], manual["width"]) == (32, 32)
    assert "0 rendered, 3 already present" in run_out(capsys, "render", data, "--size", "32")[2]
    seed1 = ["render", data, "--size", "32", "--seed", "1"]
    assert "3 rendered, 0 already present" in run_out(capsys, *seed1)[2]
    (data / "stack3" / "manual" / "manual.json").write_text("[]")  # unreadable: drawn again
    assert "1 rendered, 2 already present" in run_out(capsys, *seed1)[2]


@pytest.mark.parametrize(
    "damage, needle",
    [
        (lambda m: cut(m / "masks.npz"), "masks.npz"),
        (lambda m: cut(m / "masks.npz", 0.02), "masks.npz"),
        (lambda m: cut(m / "diff_01.png", 0.3), "diff_01.png"),
        (lambda m: (m / "manual.json").write_text("[]"), "manual.json"),
    ],
    ids=["masks-half", "masks-stub", "png-cut", "manual-json-list"],
)
def test_damaged_manual_is_one_line_error_for_predict(data, tmp_path, capsys, checkpoint, damage, needle):
    damage(data / "stack2" / "manual")
    rc, lines = run(capsys, "predict", data, "--checkpoint", checkpoint, "--out", tmp_path / "p.json",
                    "--no-progress", "--threads", "1")
    assert_one_line_error(rc, lines, needle)
    assert not (tmp_path / "p.json").exists()


# ---------------------------------------------------------------------------------- evaluate


def _evaluate(data, out, *extra):
    return ["evaluate", data, "--predictions", "gt", "--no-physics", "--out", out, "--no-progress", *extra]


def test_evaluate_interrupted_keeps_records_and_resumes(data, tmp_path, monkeypatch, capsys):
    out = tmp_path / "ev"
    interrupt_after(monkeypatch, assess, "evaluate_assembly", 3)
    assert run(capsys, *_evaluate(data, out))[0] == 130
    kept = (out / "results.jsonl").read_text().splitlines()
    assert len(kept) == 2 and json.loads((out / "summary.json").read_text())["n_evaluated"] == 2
    monkeypatch.undo()
    rc, lines = run(capsys, *_evaluate(data, out))
    assert rc == 0 and any("resuming: 2 assemblies" in line for line in lines)
    assert (out / "results.jsonl").read_text().splitlines()[:2] == kept


@pytest.mark.parametrize(
    "damage, needle",
    [
        (lambda o: (o / "run.json").write_text("[1, 2]"), "run.json"),
        (lambda o: (o / "results.jsonl").write_text('{"x": 1}\n' + (o / "results.jsonl").read_text()),
         "not an evaluation record"),
        (lambda o: (o / "results.jsonl").write_text("42\n" + (o / "results.jsonl").read_text()),
         "not an evaluation record"),
    ],
    ids=["run-json-list", "record-without-id", "record-not-object"],
)
def test_evaluate_folder_with_foreign_content_is_refused_and_kept(data, tmp_path, capsys, damage, needle):
    out = tmp_path / "ev"
    assert run(capsys, *_evaluate(data, out))[0] == 0
    damage(out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert_one_line_error(*run(capsys, *_evaluate(data, out)), needle)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_overwrite_never_deletes_the_predictions_file_being_evaluated(data, tmp_path, capsys):
    out = tmp_path / "ev"
    assert run(capsys, *_evaluate(data, out))[0] == 0
    preds = out / "predictions.json"  # the user's own file, kept beside the results
    ds = load_dataset(data)
    preds.write_text(json.dumps({a.id: {"poses": a.poses.tolist()} for a in ds}))
    content = preds.read_bytes()
    rc, _ = run(capsys, "evaluate", data, "--predictions", preds, "--no-physics", "--out", out,
                "--no-progress", "--overwrite")
    assert rc == 0 and preds.read_bytes() == content
    assert len((out / "results.jsonl").read_text().splitlines()) == 3


def test_broken_assembly_fails_alone_with_status_2_and_is_retried(data, tmp_path, capsys):
    out = tmp_path / "ev"
    points = data / "stack2" / "points.npy"
    good = points.read_bytes()
    np.save(points, np.full((2, 1000, 3), np.nan, np.float32))
    rc, lines = run(capsys, *_evaluate(data, out))
    assert rc == 2 and any(str(data / "stack2") in line and "finite" in line for line in lines)
    assert len((out / "results.jsonl").read_text().splitlines()) == 2  # the others are done
    points.write_bytes(good)
    rc, lines = run(capsys, *_evaluate(data, out))
    assert rc == 0 and any("2 assemblies already" in line for line in lines)


def test_prediction_too_far_to_measure_is_one_line_error(data, tmp_path, capsys):
    ds = load_dataset(data)
    preds = {a.id: {"poses": a.poses.tolist()} for a in ds}
    preds["stack3"]["poses"][1][0] = 1e200  # squared distances overflow to infinity
    path = tmp_path / "p.json"
    path.write_text(json.dumps(preds))
    rc, lines = run(capsys, "evaluate", data, "--predictions", path, "--no-physics", "--out", tmp_path / "ev")
    assert_one_line_error(rc, lines, str(path), "part 1", "beyond")


def test_record_with_an_overflowed_distance_still_gets_a_csv_row():
    rec = {"id": "a", "category": "c", "n_parts": 2, "physics": None,
           "geometry": {"scd": None, "pa": 0.5, "sr": 0.0, "kt": None, "part_cd": [0.1, None]}}
    assert record_row(rec)["max_part_cd"] is None


def crash_on_stack2(assembly, poses, config, reference=None):
    """A judge whose worker dies on ``stack2``, as an abort in native code kills it."""
    poses = assembly.poses if poses is None else poses
    if assembly.id == "stack2":
        os._exit(1)
    return Verdict(**P_RECORD)


def test_worker_crash_noticed_when_submitting_costs_one_assembly(data, tmp_path, monkeypatch):
    from assembly_sim import atomic_io

    real = atomic_io.append_jsonl

    def slow_append(path, obj):
        real(path, obj)
        if Path(path).name == "results.jsonl" and obj["id"] == "box_table":
            time.sleep(1.0)  # the worker takes stack2 and dies before the next job is submitted

    monkeypatch.setattr(atomic_io, "append_jsonl", slow_append)
    summary = pipeline.run_evaluation(
        load_dataset(data), open_source("gt"), tmp_path / "ev",
        assess.EvalOptions(physics=True, physics_config=PhysicsConfig(settle_seconds=0.5)),
        judge=crash_on_stack2, workers=1,
        isolate=True, progress=False, log=lambda m: None,
    )
    assert summary["failed"] == {"stack2": CRASH_MESSAGE}
    records = (tmp_path / "ev" / "results.jsonl").read_text().splitlines()
    assert sorted(json.loads(line)["id"] for line in records) == ["box_table", "stack3"]


# ---------------------------------------------------------------------------------- report


def test_report_of_a_damaged_folder_is_one_line_error(data, tmp_path, capsys):
    out = tmp_path / "ev"
    assert run(capsys, *_evaluate(data, out))[0] == 0
    (out / "details.jsonl").write_text('{"id": \n{"id": "stack2"}\n')
    assert_one_line_error(*run(capsys, "report", out), "details.jsonl", "corrupt")
    (out / "details.jsonl").unlink()
    (out / "run.json").write_text("[]")  # unreadable run.json: the report goes on without it
    assert run(capsys, "report", out, "--no-pictures")[0] == 0
    (out / "results.jsonl").write_text(json.dumps({"id": "a", "category": "c", "n_parts": 2, "geometry": {}}))
    assert_one_line_error(*run(capsys, "report", out), "results.jsonl", "not an evaluation record")


# ---------------------------------------------------------------------------------- train / predict


def _train(data, run_dir, tmp_path, *extra):
    return ["train", "--config", "tiny", "--data", data, "--out", run_dir, "--no-progress", "--threads", "1",
            "--cache", tmp_path / "cache", "--set", "order_train.epochs=2", "--set", "pose_train.epochs=1",
            *extra]


def test_train_interrupted_resumes_with_resume(data, tmp_path, monkeypatch, capsys):
    import model.steps as steps

    run_dir = tmp_path / "run"
    interrupt_after(monkeypatch, steps, "order_step", 2)  # one batch per epoch: epoch 2's batch
    rc, lines = run(capsys, *_train(data, run_dir, tmp_path))
    assert rc == 130 and lines[-1].endswith("rerun with --resume to resume")
    log = (run_dir / "order" / "log.csv").read_text()
    assert log.count("\n") == 2  # header + epoch 1
    monkeypatch.undo()
    assert_one_line_error(*run(capsys, *_train(data, run_dir, tmp_path)), "--resume")
    assert run(capsys, *_train(data, run_dir, tmp_path, "--resume"))[0] == 0
    assert (run_dir / "order" / "log.csv").read_text().startswith(log)
    assert (run_dir / "model.safetensors").exists() and (run_dir / "pose" / "state.pt").exists()
    # Derived files damaged after the fact: the predicted steps are recomputed, the cache rebuilt.
    cut(run_dir / "order" / "predicted_steps.json")
    for npz in (tmp_path / "cache").rglob("*.npz"):
        cut(npz)
    (run_dir / "pose" / "state.pt").unlink()
    assert run(capsys, *_train(data, run_dir, tmp_path, "--resume"))[0] == 0
    cut(run_dir / "order" / "state.pt")  # a training state cut in half: a one-line error
    rc, lines = run(capsys, *_train(data, run_dir, tmp_path, "--resume"))
    assert_one_line_error(rc, lines, "state.pt", "unreadable")


def test_foreign_training_files_are_one_line_errors(data, tmp_path, capsys):
    import torch

    run_dir = tmp_path / "run"
    assert run(capsys, *_train(data, run_dir, tmp_path, "--stage", "order"))[0] == 0
    state = run_dir / "order" / "state.pt"
    good = state.read_bytes()
    saved = torch.load(state, weights_only=True)
    torch.save({**saved, "model": {"w": torch.zeros(1)}}, state)
    assert_one_line_error(*run(capsys, *_train(data, run_dir, tmp_path, "--resume")), "state.pt",
                          "do not fit")
    torch.save({"weights": 1}, state)
    assert_one_line_error(*run(capsys, *_train(data, run_dir, tmp_path, "--resume")), "not a training state")
    state.write_bytes(good)
    split = run_dir / "split.json"
    split.write_text('{"train": ["gone"], "val": []}')
    assert_one_line_error(*run(capsys, *_train(data, run_dir, tmp_path, "--resume")), "split.json", "'gone'")
    cut(split)
    assert_one_line_error(*run(capsys, *_train(data, run_dir, tmp_path, "--resume")), "split.json")


@pytest.mark.parametrize("extra, needle", [(["--threads", "0"], "--threads"),
                                           (["--device", "abacus"], "--device")])
def test_bad_torch_options_are_one_line_errors(data, tmp_path, capsys, checkpoint, extra, needle):
    assert_one_line_error(*run(capsys, *_train(data, tmp_path / "run", tmp_path, *extra)), needle)
    rc, lines = run(capsys, "predict", data, "--checkpoint", checkpoint, "--out", tmp_path / "p.json", *extra)
    assert_one_line_error(rc, lines, needle)


def test_predict_checkpoint_cut_in_half_and_existing_output(data, tmp_path, capsys, checkpoint):
    half = tmp_path / "half.safetensors"
    half.write_bytes(checkpoint.read_bytes()[: checkpoint.stat().st_size // 2])
    out = tmp_path / "p.json"
    argv = ["predict", data, "--out", out, "--no-progress", "--threads", "1"]
    assert_one_line_error(*run(capsys, *argv, "--checkpoint", half), str(half), "not a safetensors")
    assert run(capsys, *argv, "--checkpoint", checkpoint)[0] == 0
    first = out.read_bytes()
    assert_one_line_error(*run(capsys, *argv, "--checkpoint", checkpoint), str(out), "--overwrite")
    assert out.read_bytes() == first
    assert run(capsys, *argv, "--checkpoint", checkpoint, "--overwrite")[0] == 0
    assert_one_line_error(*run(capsys, "predict", data, "--checkpoint", checkpoint, "--out", tmp_path),
                          "not a folder")


# ---------------------------------------------------------------------------------- decompose


def test_decompose_ctrl_c_drops_the_queued_assemblies(data, tmp_path, monkeypatch, capsys):
    from assembly_sim.physics import collision

    total = replicate(data, 7)
    started = []
    monkeypatch.setattr(collision.HullCache, "assembly_hulls",
                        lambda self, asm: started.append(asm.id) or time.sleep(0.05) or [[]] * asm.n_parts)

    real = collision.as_completed

    def first_then_interrupt(futures):
        yield next(iter(real(futures)))
        raise KeyboardInterrupt

    monkeypatch.setattr(collision, "as_completed", first_then_interrupt)
    assert run(capsys, "decompose", data, "--cache", tmp_path / "hulls", "--no-progress")[0] == 130
    assert len(started) <= 2 < total  # the queued assemblies were dropped, not run


def test_decompose_bad_input(data, tmp_path, capsys):
    afile = tmp_path / "file"
    afile.write_text("x")
    assert_one_line_error(*run(capsys, "decompose", data, "--cache", afile), "--cache", "not a folder")
    assert_one_line_error(*run(capsys, "decompose", data, "--timeout", "nan"), "--timeout")
    cut(data / "stack2" / "parts" / "00.obj", 0.3)
    rc, lines = run(capsys, "decompose", data, "--cache", tmp_path / "hulls", "--no-progress")
    assert rc == 2 and any("00.obj" in line and "malformed OBJ" in line for line in lines)


# ---------------------------------------------------------------------------------- rollout


def test_rollout_bad_input(data, tmp_path, capsys):
    ds = load_dataset(data)
    preds = {a.id: {"poses": a.poses.tolist(), "order": list(a.order)} for a in ds}
    preds["stack3"]["poses"] = preds["stack3"]["poses"][:2]
    path = tmp_path / "p.json"
    path.write_text(json.dumps(preds))
    base = ["rollout", "--agent", "manual-pa", "--predictions", path, "--dataset", data, "--episodes", "3",
            "--no-physics", "--no-progress"]
    assert_one_line_error(*run(capsys, *base), str(path), "stack3", "has 3 parts")
    path.write_text(json.dumps({"elsewhere": preds["stack2"]}))
    assert_one_line_error(*run(capsys, *base), str(path), "has a prediction")
    common = ["rollout", "--episodes", "1", "--no-physics", "--no-progress"]
    assert_one_line_error(*run(capsys, *common, "--settle-seconds", "nan"), "--settle-seconds")
    assert_one_line_error(*run(capsys, *common, "--json", tmp_path), "--json", "not a folder")


# ---------------------------------------------------------------------------------- demo


def test_demo_rerun_resumes_an_interrupted_evaluation(tmp_path, monkeypatch):
    from assembly_sim import demo
    from assembly_sim.evaluation.predictions import GroundTruthSource, write_predictions
    from assembly_sim.report import html

    def predict(data, out):
        write_predictions(out, {a.id: GroundTruthSource().predict(a) for a in load_dataset(data)})
        return {"latency_ms_mean": 0.0}

    calls = []
    interrupt = [True]
    real = pipeline.run_evaluation

    def judge(assembly, poses, config, reference=None):
        poses = assembly.poses if poses is None else poses
        calls.append(assembly.id)
        if interrupt[0] and len(calls) == 3:  # the second assembly's first judgement
            raise KeyboardInterrupt
        return Verdict(**P_RECORD)

    # The real pipeline with a stand-in judge (the physics is not the point here).
    monkeypatch.setattr(pipeline, "run_evaluation", lambda *a, **k: real(*a, judge=judge, **k))
    monkeypatch.setattr(html, "write_report", lambda *a, **k: Path(a[0]) / "report.html")
    out = tmp_path / "demo"
    with pytest.raises(KeyboardInterrupt):
        demo.run_demo(out, predict, count=1, seed=3, workers=1, progress=False)
    first = (out / "evaluation" / "results.jsonl").read_text()
    assert first.count("\n") == 1
    calls.clear()
    interrupt[0] = False
    result = demo.run_demo(out, predict, count=1, seed=3, workers=1, progress=False)
    n = len(procedural.CATEGORIES)  # one assembly per category
    # Only those left of the predictions' evaluation, then the refined predictions' (all of them).
    assert result["summary"]["n_evaluated"] == n and len(calls) == 2 * (n - 1) + 2 * n
    assert result["refined_summary"]["n_evaluated"] == n
    assert (out / "evaluation" / "results.jsonl").read_text().startswith(first)


def test_demo_goes_on_past_a_failed_assembly_and_says_so_in_its_status(tmp_path, monkeypatch, capsys):
    real = pipeline.run_evaluation

    def judge(assembly, poses, config, reference=None):
        poses = assembly.poses if poses is None else poses
        if assembly.category == "table":
            raise RuntimeError("simulated judge failure")
        return Verdict(**P_RECORD)

    def refine(data, predictions, refined, *args):
        # Not this test's subject (tests/test_interrupts.py runs the demo whole), and minutes
        # of work: the refined predictions are the predictions.
        shutil.copyfile(predictions, refined)
        return {}

    monkeypatch.setattr(pipeline, "run_evaluation", lambda *a, **k: real(*a, judge=judge, **k))
    monkeypatch.setattr(demo, "_refine", refine)
    rc, lines, stdout = run_out(capsys, "demo", "--count", "1", "--out", tmp_path / "demo", "--workers", "1",
                                "--no-progress")
    assert rc == 1 and any("simulated judge failure" in line for line in lines)
    assert "1 assemblies failed" in lines[-1] and "report:" in stdout
    for name in ("evaluation", "evaluation_refined"):
        results = (tmp_path / "demo" / name / "results.jsonl").read_text().splitlines()
        assert len(results) == len(procedural.CATEGORIES) - 1  # one assembly per category, the table failed


def test_rollout_refuses_to_overwrite_outputs(tmp_path, capsys):
    from assembly_sim.cli import main

    gif = tmp_path / "episode.gif"
    gif.write_bytes(b"keep me")
    args = ["rollout", "--agent", "oracle", "--episodes", "1", "--no-physics", "--no-progress"]
    args += ["--gif", str(gif)]
    assert main(args) == 2
    assert "already exists" in capsys.readouterr().err and gif.read_bytes() == b"keep me"
