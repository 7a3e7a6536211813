"""The predictions file: one reader, one writer, one rule; FileSource checks part counts lazily."""

from __future__ import annotations

import json

import numpy as np
import pytest

from assembly_sim import predictions_file as PF
from assembly_sim.datasets.dataset import Dataset
from assembly_sim.errors import UserError
from assembly_sim.evaluation import pipeline
from assembly_sim.evaluation.assess import EvalOptions
from assembly_sim.evaluation.predictions import FileSource
from tests.common import box_stack, box_table

NO_PHYSICS = EvalOptions(physics=False)


def _entry(asm, order=True):
    e = {"poses": asm.poses.tolist()}
    if order:
        e["order"] = [int(i) for i in asm.order]
    return e


def test_writer_output_reads_back_identically_and_in_the_same_form(tmp_path):
    a, b = box_table(), box_stack(3)
    preds = {"a": PF.Prediction(a.poses, list(a.order)), "b": PF.Prediction(b.poses, None)}
    path = PF.write_predictions(tmp_path / "p.json", preds)
    raw = json.loads(path.read_text())
    assert list(raw["a"]) == ["order", "poses"] and "order" not in raw["b"]
    back = PF.read_predictions(path)
    assert back.renormalised == 0 and list(back.predictions) == ["a", "b"]
    for k, pred in preds.items():
        got = back.predictions[k]
        assert np.array_equal(got.poses, pred.poses) and got.order == pred.order


def test_writer_refuses_what_the_reader_would_refuse(tmp_path):
    poses = box_table().poses.copy()
    poses[1, 0] = np.nan
    with pytest.raises(UserError, match="NaN") as info:
        PF.write_predictions(tmp_path / "p.json", {"a": PF.Prediction(poses)})
    assert str(tmp_path / "p.json") in str(info.value)
    poses = box_table().poses.copy()
    poses[0, 3:] *= 2.0
    with pytest.raises(UserError, match="not unit"):
        PF.write_predictions(tmp_path / "p.json", {"a": PF.Prediction(poses)})
    assert not (tmp_path / "p.json").exists()


def test_one_rule_for_quaternions():
    asm = box_table()
    e = _entry(asm)
    e["poses"][0][3] *= 1.0005  # within 1e-3: renormalised and counted
    pred, fixed = PF.parse_entry("x", e)
    assert fixed == 1 and np.allclose(np.linalg.norm(pred.poses[:, 3:], axis=1), 1.0, atol=1e-15)
    e["poses"][0][3] *= 1.01  # beyond it: refused, whoever reads it
    with pytest.raises(UserError, match="not unit"):
        PF.parse_entry("x", e)


def test_check_fits():
    asm = box_table()
    pred, _ = PF.parse_entry("x", _entry(asm))
    PF.check_fits("x", pred, asm.n_parts)
    with pytest.raises(UserError, match=f"{asm.n_parts} poses but the assembly has 3 parts"):
        PF.check_fits("x", pred, 3)
    pred.order = [0] * asm.n_parts
    with pytest.raises(UserError, match="permutation"):
        PF.check_fits("x", pred, asm.n_parts)


class _Counting:
    """A read-only dataset whose index gives no part counts; ``bad`` cannot be read."""

    def __init__(self, tmp_path, assemblies, bad):
        self.loads: list[str] = []
        self.by_id = {a.id: a for a in assemblies}

        def load(entry):
            self.loads.append(entry["id"])
            if entry["id"] == bad:
                raise UserError("mesh cut short", tmp_path / bad / "00.obj")
            return self.by_id[entry["id"]]

        entries = [{"id": a.id, "category": a.category} for a in assemblies]
        self.ds = Dataset(tmp_path, entries, load, "manual-pa")


def test_part_counts_are_checked_lazily_and_a_broken_assembly_is_skipped(tmp_path):
    asms = [box_table(seed=0), box_stack(2), box_stack(3)]
    for a, name in zip(asms, ("t", "s2", "s3"), strict=True):
        a.id = name
    data = _Counting(tmp_path, asms, bad="s2")
    entries = {a.id: _entry(a) for a in asms}
    entries["s3"]["poses"] = entries["s3"]["poses"][:2]  # wrong count, found only once s3 is loaded
    path = tmp_path / "p.json"
    path.write_text(json.dumps(entries))
    src = FileSource(path, warn=lambda m: None)
    assert src.check(data.ds) == [] and data.loads == []  # nothing loaded up front
    log: list[str] = []
    summary = pipeline.run_evaluation(
        data.ds, src, tmp_path / "out", NO_PHYSICS, progress=False, log=log.append
    )
    assert summary["n_evaluated"] == 1 and not summary["complete"]
    assert set(summary["failed"]) == {"s2", "s3"} and sorted(summary["input_errors"]) == ["s2", "s3"]
    assert "mesh cut short" in summary["failed"]["s2"]
    assert "2 poses but the assembly has 3 parts" in summary["failed"]["s3"]
    assert sorted(data.loads) == ["s2", "s3", "t"]  # each assembly loaded once


def test_index_counts_still_catch_a_wrong_count_up_front(tmp_path):
    asm = box_stack(3)
    asm.id = "s3"
    ds = Dataset(tmp_path, [{"id": "s3", "category": "stack", "n_parts": 3}], lambda e: asm, "x")
    entry = _entry(asm)
    entry["poses"] = entry["poses"][:2]
    (tmp_path / "p.json").write_text(json.dumps({"s3": entry}))
    with pytest.raises(UserError, match="2 poses but the assembly has 3 parts"):
        FileSource(tmp_path / "p.json").check(ds)
