"""Predictions files, prediction sources and the batch evaluation pipeline."""

from __future__ import annotations

import json
import re
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from assembly_sim.cli import main
from assembly_sim.datasets.folder import index_entry, save_assembly, write_index
from assembly_sim.datasets.opener import load_dataset
from assembly_sim.errors import UserError
from assembly_sim.evaluation import assess, pipeline
from assembly_sim.evaluation.executors import CRASH_MESSAGE, DEFAULT_TASK_TIMEOUT, timeout_message
from assembly_sim.evaluation.fingerprint import assembly_digest
from assembly_sim.evaluation.predictions import (
    FileSource,
    NoisySource,
    Prediction,
    open_source,
    write_predictions,
)
from assembly_sim.evaluation.results import read_details
from assembly_sim.metrics import assembly_metrics
from assembly_sim.physics.config import PhysicsConfig
from assembly_sim.physics.verdict import RECORD_KEYS, Verdict
from tests.common import assert_close, box_stack, box_table

NO_PHYSICS = assess.EvalOptions(physics=False)
FAKE_PHYSICS = assess.EvalOptions(physics=True, physics_config=PhysicsConfig(settle_seconds=0.5))


def fake_judge(assembly, poses, config, reference=None):
    """A stand-in for the physics judge: a P record that depends on the poses (not physics)."""
    poses = assembly.poses if poses is None else poses
    lift = float(np.max(np.abs(np.asarray(poses)[:, :3] - assembly.poses[:, :3])))
    return Verdict(
        plausible=lift < 0.005,
        max_penetration_depth=lift,
        max_overlap_fraction=0.0,
        interpenetrating_pairs=[[0, 1]] if lift > 0.005 else [],
        new_interpenetrating_pairs=[[0, 1]] if lift > 0.005 else [],
        connected=True,
        rooted=lift < 0.005,
        jointed_stable=lift < 0.005,
        joint_utilisation=0.1,
        unsupported_parts=[0] if lift > 0.005 else [],
        contact_area=0.01,
        welded_stable=True,
        free_stable=lift < 0.005,
        max_displacement=lift * config.settle_seconds,
        mean_displacement=lift * config.settle_seconds / 2,
        max_rotation_deg=0.0,
        displaced_parts=[0] if lift > 0.005 else [],
    )


def failing_judge(assembly, poses, config, reference=None):
    poses = assembly.poses if poses is None else poses
    if assembly.id == "stack2":
        raise RuntimeError("simulated crash")
    return fake_judge(assembly, poses, config, reference)


@pytest.fixture(scope="module")
def dataset_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ds")
    entries = []
    for asm in (box_table(), box_stack(2), box_stack(3)):
        save_assembly(asm, root / asm.id)
        entries.append(index_entry(asm, asm.id))
    write_index(root, entries)
    return root


@pytest.fixture
def ds(dataset_root):
    return load_dataset(dataset_root)


def predictions_file(path: Path, obj) -> Path:
    path.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return path


def gt_entries(ds) -> dict:
    return {k: {"order": ds.get(k).order, "poses": ds.get(k).poses.tolist()} for k in ds.ids}


def read_records(out: Path) -> dict[str, dict]:
    return {
        r["id"]: r for r in (json.loads(line) for line in (out / "results.jsonl").read_text().splitlines())
    }


# ---------------------------------------------------------------- predictions


def test_gt_source_scores_perfectly_and_writes_every_output(ds, tmp_path):
    summary = pipeline.run_evaluation(ds, open_source("gt"), tmp_path / "out", NO_PHYSICS, progress=False)
    out = tmp_path / "out"
    for name in ("run.json", "results.jsonl", "summary.json", "summary.csv", "results.csv"):
        assert (out / name).exists(), name
    recs = read_records(out)
    assert set(recs) == set(ds.ids)
    for r in recs.values():
        assert set(r) == {"id", "category", "n_parts", "geometry", "physics", "assembly_sha256"}
        assert set(r["geometry"]) == {"scd", "pa", "sr", "kt", "part_cd"}
        assert r["geometry"]["pa"] == 1.0 and r["geometry"]["scd"] == 0.0 and r["physics"] is None
    assert summary["n_evaluated"] == 3 and summary["complete"] and summary["failed"] == {}
    assert summary["overall"]["geometry"]["pa"] == 1.0
    assert set(summary["per_category"]) == {"table", "storage"}
    assert summary["per_category"]["storage"]["n"] == 2
    assert summary["overall"]["physics"]["prediction"] is None
    csv_lines = (out / "summary.csv").read_text().splitlines()
    assert csv_lines[0].startswith("scope,n,scd,pa,sr,kt") and len(csv_lines) == 4


def test_noisy_source_is_seeded_per_assembly(ds):
    asm = ds.get("box_table")
    a = NoisySource(0.01, seed=3).predict(asm)
    b = NoisySource(0.01, seed=3).predict(asm)
    c = NoisySource(0.01, seed=4).predict(asm)
    assert_close(a.poses, b.poses, rtol=0, atol=0)
    assert not np.allclose(a.poses, c.poses)
    assert a.order == asm.order
    assert_close(np.linalg.norm(a.poses[:, 3:], axis=1), np.ones(asm.n_parts), atol=1e-12)
    # Translation noise has the requested scale; rotation noise moves points by a similar RMS amount.
    big = NoisySource(0.02, seed=0)
    dt, dp = [], []
    for k in range(40):
        pred = NoisySource(0.02, seed=k).predict(asm).poses
        dt.append(pred[:, :3] - asm.poses[:, :3])
        rot_only = np.concatenate([asm.poses[:, :3], pred[:, 3:]], axis=1)
        dp.append(asm.world_points(rot_only) - asm.world_points())
    rms_t = np.sqrt(np.mean(np.sum(np.concatenate(dt) ** 2, axis=-1)))
    rms_r = np.sqrt(np.mean(np.sum(np.concatenate(dp) ** 2, axis=-1)))
    assert 0.8 < rms_t / (0.02 * np.sqrt(3)) < 1.2
    assert 0.7 < rms_r / rms_t < 1.3
    assert big.fingerprint != NoisySource(0.02, seed=1).fingerprint
    assert_close(NoisySource(0.0).predict(asm).poses, asm.poses, atol=1e-9)


@pytest.mark.parametrize(
    "spec, match",
    [
        ("noisy:abc", "SIGMA"),
        ("noisy:-1", "in [0, 1.0]"),
        ("noisy:nan", "in [0, 1.0]"),
        ("noisy:5", "in [0, 1.0]"),
        ("/nonexistent/p.json", "not found"),
    ],
)
def test_bad_source_specs(spec, match):
    with pytest.raises(UserError, match=re.escape(match)):
        open_source(spec)


def test_file_source_round_trip_and_renormalisation(ds, tmp_path):
    entries = gt_entries(ds)
    entries["box_table"]["poses"][0][3] *= 1.0005  # off unit by 5e-4: renormalised with a warning
    del entries["stack3"]["order"]
    warnings = []
    src = FileSource(predictions_file(tmp_path / "p.json", entries), warn=warnings.append)
    assert any("renormalised 1 quaternion" in w for w in warnings)
    assert_close(np.linalg.norm(src.predictions["box_table"].poses[:, 3:], axis=1), np.ones(5), atol=1e-12)
    assert src.predictions["stack3"].order is None
    assert src.check(ds) == []
    # write_predictions produces a file FileSource reads back identically.
    write_predictions(tmp_path / "q.json", src.predictions)
    again = FileSource(tmp_path / "q.json", warn=warnings.append)
    for k, pred in src.predictions.items():
        assert_close(again.predictions[k].poses, pred.poses, rtol=0, atol=1e-15)
        assert again.predictions[k].order == pred.order


def _broken(ds, what):
    e = gt_entries(ds)
    if what == "unknown id":
        e["no_such_assembly"] = e["stack2"]
    elif what == "part count":
        e["stack3"]["poses"] = e["stack3"]["poses"][:2]
    elif what == "nan":
        e["stack2"]["poses"][1][0] = float("nan")
    elif what == "non-unit":
        e["stack2"]["poses"][1][3:] = [2.0, 0.0, 0.0, 0.0]
    elif what == "short pose":
        e["stack2"]["poses"][1] = [0.0, 0.0, 0.0, 1.0]
    elif what == "bad order":
        e["stack2"]["order"] = [0, 0]
    elif what == "no poses":
        e["stack2"] = {"order": [0, 1]}
    elif what == "not an object":
        return "[1, 2, 3]"
    elif what == "malformed":
        return '{"stack2": {"poses": [[0, 0, 0, 1, 0, 0, 0],'
    elif what == "empty":
        e = {}
    return e


@pytest.mark.parametrize(
    "what, match",
    [
        ("unknown id", "'no_such_assembly' is not in the dataset"),
        ("part count", "2 poses but the assembly has 3 parts"),
        ("nan", "NaN"),
        ("non-unit", "not unit"),
        ("short pose", "7 numbers"),
        ("bad order", "permutation"),
        ("no poses", "'poses'"),
        ("not an object", "JSON object"),
        ("malformed", "malformed JSON"),
        ("empty", "no predictions"),
    ],
)
def test_bad_predictions_files_raise_one_line_user_errors(ds, tmp_path, what, match):
    path = predictions_file(tmp_path / "p.json", _broken(ds, what))
    with pytest.raises(UserError, match=match) as info:
        src = FileSource(path)
        src.check(ds)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("what", ["unknown id", "nan", "non-unit", "part count", "malformed"])
def test_cli_reports_bad_predictions_in_one_line(dataset_root, tmp_path, capsys, what):
    path = predictions_file(tmp_path / "p.json", _broken(load_dataset(dataset_root), what))
    rc = main(
        [
            "evaluate",
            str(dataset_root),
            "--predictions",
            str(path),
            "--no-physics",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and err.startswith("assembly-sim evaluate: error:") and str(path) in err
    assert "Traceback" not in err


def test_cli_missing_dataset(tmp_path, capsys):
    rc = main(["evaluate", str(tmp_path / "nope"), "--predictions", "gt", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "dataset folder not found" in err


def test_cli_bad_options(dataset_root, tmp_path, capsys):
    for extra in (
        ["--workers", "0"],
        ["--settle-seconds", "-1"],
        ["--threshold", "nan"],
        ["--threshold", "0"],
    ):
        rc = main(
            ["evaluate", str(dataset_root), "--predictions", "gt", "--out", str(tmp_path / "o"), *extra]
        )
        assert rc == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_cli_settle_to_end_is_recorded_in_run_json(dataset_root, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("ASSEMBLY_SIM_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(assess, "_HULL_CACHE", None)
    out = tmp_path / "o"
    args = ["evaluate", str(dataset_root), "--predictions", "gt", "--out", str(out), "--no-progress"]
    assert main([*args, "--settle-to-end"]) == 0
    assert json.loads((out / "run.json").read_text())["options"]["physics_config"]["settle_to_end"] is True
    assert main(args) == 2  # another run into the same folder: refused
    assert "--overwrite" in capsys.readouterr().err


def test_missing_predictions_are_skipped_and_counted(ds, tmp_path):
    entries = gt_entries(ds)
    del entries["stack3"]
    warnings = []
    src = FileSource(predictions_file(tmp_path / "p.json", entries), warn=warnings.append)
    summary = pipeline.run_evaluation(
        ds, src, tmp_path / "out", NO_PHYSICS, progress=False, log=warnings.append
    )
    assert summary["n_skipped"] == 1 and summary["n_evaluated"] == 2 and summary["complete"]
    assert any("no prediction for 1 of 3" in w for w in warnings)
    assert set(read_records(tmp_path / "out")) == {"box_table", "stack2"}
    # The predictions file is copied next to the results for the report.
    assert json.loads((tmp_path / "out" / "predictions.json").read_text()) == entries


def test_geometry_of_a_file_prediction_matches_the_metrics(ds, tmp_path):
    asm = ds.get("box_table")
    poses = NoisySource(0.03, seed=1).predict(asm).poses
    order = asm.order[::-1]
    path = predictions_file(tmp_path / "p.json", {"box_table": {"order": order, "poses": poses.tolist()}})
    pipeline.run_evaluation(
        ds,
        FileSource(path, warn=lambda m: None),
        tmp_path / "out",
        NO_PHYSICS,
        progress=False,
        log=lambda m: None,
    )
    rec = read_records(tmp_path / "out")["box_table"]
    want = assembly_metrics(asm, poses, order)
    assert_close(rec["geometry"]["part_cd"], want["part_cd"], rtol=1e-12)
    assert_close(rec["geometry"]["kt"], -1.0)


# ---------------------------------------------------------------- physics records and summary


def test_physics_records_for_prediction_and_ground_truth(ds, tmp_path):
    summary = pipeline.run_evaluation(
        ds, NoisySource(0.02, seed=0), tmp_path / "out", FAKE_PHYSICS, judge=fake_judge, progress=False
    )
    recs = read_records(tmp_path / "out")
    for k, r in recs.items():
        asm = ds.get(k)
        pred = NoisySource(0.02, seed=0).predict(asm).poses
        assert r["physics"]["prediction"] == fake_judge(asm, pred, FAKE_PHYSICS.physics_config).record()
        assert r["physics"]["ground_truth"] == fake_judge(asm, None, FAKE_PHYSICS.physics_config).record()
    over = summary["overall"]["physics"]
    assert over["prediction"]["interpenetrating"] == 1.0 and over["ground_truth"]["interpenetrating"] == 0.0
    assert over["ground_truth"]["free_stable"] == 1.0 and over["prediction"]["free_stable"] == 0.0
    want = np.mean([r["physics"]["prediction"]["mean_displacement"] for r in recs.values()])
    assert_close(over["prediction"]["mean_displacement"], want, rtol=1e-12)
    assert summary["per_category"]["table"]["physics"]["prediction"]["n"] == 1
    row = [
        line
        for line in (tmp_path / "out" / "summary.csv").read_text().splitlines()
        if line.startswith("overall")
    ]
    assert row and ",1.0," in row[0]


def test_one_failing_assembly_does_not_stop_the_run_and_is_retried(ds, tmp_path):
    logs = []
    out = tmp_path / "out"
    summary = pipeline.run_evaluation(
        ds, open_source("gt"), out, FAKE_PHYSICS, judge=failing_judge, progress=False, log=logs.append
    )
    assert list(summary["failed"]) == ["stack2"] and "simulated crash" in summary["failed"]["stack2"]
    assert set(read_records(out)) == {"box_table", "stack3"}
    assert any("stack2: failed" in m for m in logs)
    summary = pipeline.run_evaluation(
        ds, open_source("gt"), out, FAKE_PHYSICS, judge=fake_judge, progress=False, log=logs.append
    )
    assert summary["failed"] == {} and summary["complete"] and set(read_records(out)) == set(ds.ids)


# ---------------------------------------------------------------- resume and run fingerprint


def test_resume_skips_finished_ids_and_redoes_a_truncated_last_line(ds, tmp_path):
    out = tmp_path / "out"
    pipeline.run_evaluation(ds, NoisySource(0.01), out, NO_PHYSICS, progress=False)
    lines = (out / "results.jsonl").read_text().splitlines()
    first = json.loads(lines[0])
    first["geometry"]["scd"] = 123.0  # a marker: if the record were redone it would disappear
    # Keep the marked first record, cut the second one mid-line, drop the third.
    (out / "results.jsonl").write_text(json.dumps(first) + "\n" + lines[1][: len(lines[1]) // 2])
    logs = []
    summary = pipeline.run_evaluation(ds, NoisySource(0.01), out, NO_PHYSICS, progress=False, log=logs.append)
    recs = read_records(out)  # every line parses: nothing was glued onto the partial line
    assert set(recs) == set(ds.ids) and len((out / "results.jsonl").read_text().splitlines()) == 3
    assert recs[first["id"]]["geometry"]["scd"] == 123.0
    assert summary["n_evaluated"] == 3
    assert any("1 assemblies already" in m for m in logs)


def test_different_run_in_same_folder_is_refused_unless_overwrite(ds, tmp_path):
    out = tmp_path / "out"
    pipeline.run_evaluation(ds, open_source("gt"), out, NO_PHYSICS, progress=False)
    for source, options in (
        (NoisySource(0.01), NO_PHYSICS),
        (open_source("gt"), assess.EvalOptions(physics=False, threshold=0.02)),
        (open_source("gt"), assess.EvalOptions(physics=False, mode="image_pa")),
    ):
        with pytest.raises(UserError, match="different run"):
            pipeline.run_evaluation(ds, source, out, options, progress=False)
    pipeline.run_evaluation(ds, NoisySource(0.05), out, NO_PHYSICS, overwrite=True, progress=False)
    assert all(r["geometry"]["scd"] > 0 for r in read_records(out).values())
    run = json.loads((out / "run.json").read_text())
    assert run["predictions"] == "noisy:0.05:seed=0" and run["options"]["physics"] is False


def test_resume_on_a_regenerated_dataset_is_refused_not_mixed(tmp_path, capsys):
    # The same ids with other content (generate --max-parts 20, then 4): the old records are not kept.
    data, out = tmp_path / "data", tmp_path / "ev"
    argv = ["evaluate", str(data), "--predictions", "gt", "--no-physics", "--out", str(out), "--no-progress"]
    assert main(["generate", "--count", "3", "--out", str(data), "--no-progress"]) == 0
    assert main(argv) == 0
    before = (out / "results.jsonl").read_bytes()
    shutil.rmtree(data)
    assert main(["generate", "--count", "3", "--max-parts", "4", "--out", str(data), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "other data" in err[0] and "'chair_000000'" in err[0] and "--overwrite" in err[0]
    assert (out / "results.jsonl").read_bytes() == before
    assert main([*argv, "--overwrite"]) == 0
    assert all(r["n_parts"] <= 4 for r in read_records(out).values())


def test_resume_checks_each_finished_assembly_and_keeps_an_unreadable_ones_record(tmp_path):
    root = tmp_path / "data"
    asms = [box_stack(2), box_stack(3)]
    for a in asms:
        save_assembly(a, root / a.id)
    write_index(root, [index_entry(a, a.id) for a in asms])
    out = tmp_path / "ev"
    pipeline.run_evaluation(load_dataset(root), open_source("gt"), out, NO_PHYSICS, progress=False)
    rec = read_records(out)["stack2"]
    assert rec["assembly_sha256"] == assembly_digest(load_dataset(root).get("stack2"))
    # A pose changed by 1e-9: another assembly as far as its record goes.
    meta = json.loads((root / "stack3" / "assembly.json").read_text())
    meta["poses"][0][0] += 1e-9
    (root / "stack3" / "assembly.json").write_text(json.dumps(meta))
    with pytest.raises(UserError, match="'stack3' changed since"):
        pipeline.run_evaluation(load_dataset(root), open_source("gt"), out, NO_PHYSICS, progress=False)
    meta["poses"][0][0] -= 1e-9
    (root / "stack3" / "assembly.json").write_text(json.dumps(meta))
    (root / "stack2" / "points.npy").write_bytes(b"cut")  # finished, then broken: named, record kept
    logs = []
    summary = pipeline.run_evaluation(load_dataset(root), open_source("gt"), out, NO_PHYSICS, progress=False,
                                      log=logs.append)
    assert summary["input_errors"] == ["stack2"] and "points.npy" in summary["failed"]["stack2"]
    assert summary["n_evaluated"] == 2 and any("points.npy" in m for m in logs)


def test_results_without_run_json_are_refused(ds, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.jsonl").write_text("{}\n")
    with pytest.raises(UserError, match="no run.json"):
        pipeline.run_evaluation(ds, open_source("gt"), out, NO_PHYSICS, progress=False)


def test_same_predictions_file_content_resumes_even_if_renamed(ds, tmp_path):
    entries = gt_entries(ds)
    a = predictions_file(tmp_path / "a.json", entries)
    b = predictions_file(tmp_path / "b.json", entries)
    pipeline.run_evaluation(ds, FileSource(a), tmp_path / "out", NO_PHYSICS, progress=False)
    summary = pipeline.run_evaluation(ds, FileSource(b), tmp_path / "out", NO_PHYSICS, progress=False)
    assert summary["n_evaluated"] == 3


# ---------------------------------------------------------------- parallel execution


def _strip(recs: dict) -> dict:
    return {k: json.dumps(v, sort_keys=True) for k, v in recs.items()}


def test_process_pool_gives_the_serial_results(ds, tmp_path):
    serial = pipeline.run_evaluation(
        ds, NoisySource(0.02), tmp_path / "s", FAKE_PHYSICS, judge=fake_judge, progress=False
    )
    pooled = pipeline.run_evaluation(
        ds, NoisySource(0.02), tmp_path / "p", FAKE_PHYSICS, judge=fake_judge, workers=2, progress=False
    )
    assert _strip(read_records(tmp_path / "s")) == _strip(read_records(tmp_path / "p"))
    assert serial["overall"] == pooled["overall"]


# Long enough that a busy machine finishes the other assemblies in time (2 and 3 s did not,
# with five jobs sharing two cores), short against the hang.
HUNG_TIMEOUT = 8.0
# A Ray task's clock starts when it is submitted, and the task after the stopped one waits for a
# new worker process (the stop kills the old one): 1.6 s with both cores busy, but this test
# failed once at 8 s under heavier load.
RAY_HUNG_TIMEOUT = 20.0


def hanging_judge(assembly, poses, config, reference=None):
    """A judge stuck in a call on ``stack2`` (as a native call can hang), fine on the others."""
    poses = assembly.poses if poses is None else poses
    if assembly.id == "stack2":
        time.sleep(60)
    return fake_judge(assembly, poses, config, reference)


def test_a_hung_task_times_out_alone_and_the_run_goes_on(ds, tmp_path):
    summary = pipeline.run_evaluation(
        ds, open_source("gt"), tmp_path / "out", FAKE_PHYSICS, judge=hanging_judge, isolate=True,
        task_timeout=HUNG_TIMEOUT, progress=False, log=lambda m: None,
    )
    assert summary["failed"] == {"stack2": timeout_message(HUNG_TIMEOUT)}
    assert set(read_records(tmp_path / "out")) == {"box_table", "stack3"}  # done by the replacement worker
    assert summary["input_errors"] == []


def test_task_timeout_option_and_its_documented_default():
    from assembly_sim.cli import build_parser

    args = build_parser().parse_args(["evaluate", "d", "--predictions", "gt", "--out", "o"])
    assert args.task_timeout == DEFAULT_TASK_TIMEOUT
    with pytest.raises(UserError, match="--task-timeout"):
        pipeline.run_evaluation(None, open_source("gt"), "o", NO_PHYSICS, task_timeout=float("nan"))


def test_ray_local_gives_the_serial_results(ds, tmp_path):
    import ray
    t0 = time.perf_counter()
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        # A judge defined here is shipped by value (cloudpickle), so Ray workers need not import tests.
        def local_judge(assembly, poses, config, reference=None):
            poses = assembly.poses if poses is None else poses
            return Verdict(max_penetration_depth=float(np.asarray(poses)[:, 2].sum()))

        options = assess.EvalOptions(physics=True, physics_config=PhysicsConfig(settle_seconds=0.1))
        pipeline.run_evaluation(
            ds,
            NoisySource(0.02),
            tmp_path / "r",
            options,
            judge=local_judge,
            ray_address="local",
            progress=False,
        )
        assert ray.is_initialized()  # an instance the caller started is left running

        def hanging_local_judge(assembly, poses, config, reference=None):
            poses = assembly.poses if poses is None else poses
            if assembly.id == "stack2":
                time.sleep(60)
            return local_judge(assembly, poses, config, reference)

        summary = pipeline.run_evaluation(
            ds, NoisySource(0.02), tmp_path / "hung", options, judge=hanging_local_judge, ray_address="local",
            task_timeout=RAY_HUNG_TIMEOUT, progress=False, log=lambda m: None,
        )
        assert summary["failed"] == {"stack2": timeout_message(RAY_HUNG_TIMEOUT)}
        assert set(read_records(tmp_path / "hung")) == {"box_table", "stack3"}
    finally:
        ray.shutdown()
    pipeline.run_evaluation(ds, NoisySource(0.02), tmp_path / "s", options, judge=local_judge, progress=False)
    assert _strip(read_records(tmp_path / "r")) == _strip(read_records(tmp_path / "s"))
    print(f"ray round trip {time.perf_counter() - t0:.1f} s")


def test_cli_ray_local_starts_and_stops_its_own_instance(dataset_root, tmp_path, capsys):
    import ray

    argv = ["evaluate", str(dataset_root), "--predictions", "noisy:0.02", "--no-physics", "--no-progress"]
    assert main([*argv, "--ray", "local", "--workers", "1", "--out", str(tmp_path / "r")]) == 0
    assert not ray.is_initialized()
    assert main([*argv, "--out", str(tmp_path / "s")]) == 0  # the same, in this process
    assert _strip(read_records(tmp_path / "r")) == _strip(read_records(tmp_path / "s"))


def test_evaluate_assembly_rejects_nothing_silently(ds):
    asm = ds.get("stack2")
    bad = Prediction(np.concatenate([asm.poses, asm.poses[:1]]), None)
    with pytest.raises(ValueError, match="expected 2 poses"):
        assess.evaluate_assembly(asm, bad, NO_PHYSICS)
    rec, details = assess.evaluate_assembly(asm, Prediction(asm.poses, None), NO_PHYSICS)
    assert rec["geometry"]["kt"] is None and details is None


def judge_with_extras(assembly, poses, config, reference=None):
    poses = assembly.poses if poses is None else poses
    out = fake_judge(assembly, poses, config, reference)
    out.final_poses_free = np.asarray(poses)  # numpy in, JSON lists out
    out.exploded = np.bool_(False)
    out.max_rotation_deg = float("nan")  # JSON has no NaN: stored as null
    return out


def test_judge_extras_go_to_details_and_p_keeps_the_design_keys(ds, tmp_path):
    out = tmp_path / "out"
    pipeline.run_evaluation(ds, NoisySource(0.01), out, FAKE_PHYSICS, judge=judge_with_extras, progress=False)
    recs = read_records(out)
    details = read_details(out)
    assert set(details) == set(recs)
    for k, r in recs.items():
        for which in ("prediction", "ground_truth"):
            assert tuple(r["physics"][which]) == RECORD_KEYS
            assert r["physics"][which]["max_rotation_deg"] is None
            assert set(details[k][which]) == set(Verdict().details())
            assert details[k][which]["exploded"] is False
        assert_close(details[k]["ground_truth"]["final_poses_free"], ds.get(k).poses, rtol=0, atol=0)


def test_real_physics_judge_on_a_stack(ds, tmp_path, monkeypatch):
    monkeypatch.setenv("ASSEMBLY_SIM_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(assess, "_HULL_CACHE", None)
    asm = ds.get("stack2")
    lifted = asm.poses.copy()
    lifted[1, 2] -= 0.05  # push the top cube 5 cm into the bottom one
    rec, details = assess.evaluate_assembly(
        asm, Prediction(lifted, None), assess.EvalOptions(physics_config=PhysicsConfig(settle_seconds=0.5))
    )
    pred, gt = rec["physics"]["prediction"], rec["physics"]["ground_truth"]
    assert gt["interpenetrating_pairs"] == [] and gt["welded_stable"] and gt["free_stable"]
    assert pred["interpenetrating_pairs"] == [[0, 1]] and pred["max_penetration_depth"] > 0.03
    assert len(details["prediction"]["final_poses_free"]) == 2


def test_stopping_free_settling_early_keeps_the_verdicts_and_marks_lower_bounds(ds, tmp_path, monkeypatch):
    monkeypatch.setenv("ASSEMBLY_SIM_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(assess, "_HULL_CACHE", None)
    asm = ds.get("stack2")
    overhang = asm.poses.copy()
    overhang[1, 0] += 0.75 * np.ptp(asm.parts[1].vertices[:, 0])  # the top cube's centre off the edge
    runs = {}
    for fast in (False, True):
        config = PhysicsConfig(settle_to_end=not fast)
        options = assess.EvalOptions(physics_config=config)
        rec, details = assess.evaluate_assembly(asm, Prediction(overhang, None), options)
        runs[fast] = (rec["physics"]["prediction"], details["prediction"])
    (full, full_extra), (fast, fast_extra) = runs[False], runs[True]
    for key in ("interpenetrating_pairs", "connected", "rooted", "welded_stable", "free_stable"):
        assert fast[key] == full[key], key
    assert not full["free_stable"] and not full["free_truncated"]
    assert fast["free_truncated"] and fast_extra["settle_steps_free"] < full_extra["settle_steps_free"]
    assert 0.02 < fast["max_displacement"] <= full["max_displacement"]


def crashing_judge(assembly, poses, config, reference=None):
    """Kills its process for one assembly, as an abort in native physics code would."""
    poses = assembly.poses if poses is None else poses
    if assembly.id == "stack2":
        import os

        os._exit(134)
    return fake_judge(assembly, poses, config, reference)


@pytest.mark.parametrize("workers", [1, 2])
def test_a_native_crash_costs_one_assembly_not_the_run(ds, tmp_path, workers):
    logs = []
    summary = pipeline.run_evaluation(
        ds,
        open_source("gt"),
        tmp_path / "out",
        FAKE_PHYSICS,
        judge=crashing_judge,
        workers=workers,
        isolate=True,
        progress=False,
        log=logs.append,
    )
    assert summary["failed"] == {"stack2": CRASH_MESSAGE}
    assert set(read_records(tmp_path / "out")) == {"box_table", "stack3"}


def test_a_broken_assembly_of_a_read_only_layout_fails_alone(tmp_path, capsys):
    from tests.test_datasets_layouts import write_manualpa_fixture

    root = tmp_path / "manualpa"
    for shape_id in ("1", "2", "3"):
        write_manualpa_fixture(root, box_table(), shape_id)
    ds = load_dataset(root)
    preds = predictions_file(tmp_path / "p.json", {k: {"poses": ds.get(k).poses.tolist()} for k in ds.ids})
    broken = root / "data" / "2" / "objs_normalized" / "0.obj"
    broken.write_text("v 0 0 0\nf 1 2 3\n")  # faces point at vertices that are not there
    out = tmp_path / "ev"
    capsys.readouterr()
    rc = main(["evaluate", str(root), "--predictions", str(preds), "--no-physics", "--out", str(out),
               "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and str(broken) in err, err
    assert set(read_records(out)) == {"1", "3"}
    rc = main(["decompose", str(root), "--cache", str(tmp_path / "hulls"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and str(broken) in err, err
