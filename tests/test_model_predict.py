"""``assembly-sim train`` + ``predict`` end to end on a tiny dataset, and predict's user errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from assembly_sim import pose as P
from assembly_sim.cli import main
from assembly_sim.datasets.opener import load_dataset
from assembly_sim.metrics.assembly_metrics import assembly_metrics
from model.checkpoint import build_models, save_checkpoint
from model.predict import predict_dataset
from tests.model_helpers import tiny_config, write_box_dataset


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("predict")
    data = write_box_dataset(root / "data")
    run = root / "run"
    rc = main(
        [
            "train",
            "--config",
            "tiny",
            "--data",
            str(data),
            "--out",
            str(run),
            "--no-progress",
            "--cache",
            str(root / "cache"),
        ]
    )
    assert rc == 0
    return data, run / "model.safetensors", root


def test_predictions_file_follows_the_contract(trained, capsys):
    data, ckpt, root = trained
    out = root / "pred.json"
    assert main(["predict", str(data), "--checkpoint", str(ckpt), "--out", str(out), "--no-progress"]) == 0
    assert "latency per assembly" in capsys.readouterr().out
    preds = json.loads(out.read_text())
    ds = load_dataset(data)
    assert sorted(preds) == sorted(ds.ids)
    for asm in ds:
        entry = preds[asm.id]
        assert sorted(entry["order"]) == list(range(asm.n_parts))
        poses = np.asarray(entry["poses"])
        assert P.validate_poses(poses, asm.n_parts) is None
        metrics = assembly_metrics(asm, poses, entry["order"])  # the evaluator accepts it
        assert 0.0 <= metrics["pa"] <= 1.0


def test_gt_order_mode_outputs_the_manual_order(trained):
    data, ckpt, root = trained
    summary = predict_dataset(data, ckpt, root / "gt.json", order="gt", progress=False, image_fit=None)
    assert summary["order"] == "gt" and summary["latency_ms_mean"] > 0
    preds = json.loads((root / "gt.json").read_text())
    for asm in load_dataset(data):
        assert preds[asm.id]["order"] == list(asm.order)


def test_image_fit_moves_parts_and_keeps_the_order(trained, capsys):
    data, ckpt, root = trained
    fitted = predict_dataset(data, ckpt, root / "fit.json", order="gt", progress=False)
    raw = predict_dataset(data, ckpt, root / "raw.json", order="gt", progress=False, image_fit=None)
    assert fitted["image_fit"] and not raw["image_fit"] and raw["image_fit_moved"] == 0
    a, b = json.loads((root / "fit.json").read_text()), json.loads((root / "raw.json").read_text())
    moved = 0
    for key in a:
        pa, pb = np.asarray(a[key]["poses"]), np.asarray(b[key]["poses"])
        assert a[key]["order"] == b[key]["order"]
        moved += int(np.any(pa != pb, axis=1).sum())
    assert moved == fitted["image_fit_moved"] > 0
    assert main(["predict", str(data), "--checkpoint", str(ckpt), "--out", str(root / "off.json"),
                 "--no-image-fit", "--no-progress"]) == 0
    assert "image fit: off" in capsys.readouterr().out


def _steps(order: list[int]) -> np.ndarray:
    steps = np.empty(len(order), dtype=np.int64)
    steps[np.asarray(order)] = np.arange(len(order))
    return steps


def test_the_order_fit_checks_the_predicted_steps_against_the_drawings(trained, capsys):
    data, ckpt, root = trained
    # Without the image fit, which moves parts after the steps are fixed (its own test).
    checked = predict_dataset(data, ckpt, root / "checked.json", order="predicted", progress=False,
                              image_fit=None)
    plain = predict_dataset(data, ckpt, root / "plain.json", order="predicted", progress=False,
                            order_fit=None, image_fit=None)
    assert checked["order_fit"] and not plain["order_fit"] and plain["order_fit_reordered"] == 0
    a, b = json.loads((root / "checked.json").read_text()), json.loads((root / "plain.json").read_text())
    ds = load_dataset(data)
    changed, right = 0, {"checked": 0, "plain": 0}
    for asm in ds:
        steps_a, steps_b = _steps(a[asm.id]["order"]), _steps(b[asm.id]["order"])
        changed += int((steps_a != steps_b).sum())
        truth = _steps(list(asm.order))
        right["checked"] += int((steps_a == truth).sum())
        right["plain"] += int((steps_b == truth).sum())
    assert changed == checked["order_fit_reordered"] > 0
    assert right["checked"] > right["plain"], right  # the drawings put more parts in their own step
    assert not predict_dataset(data, ckpt, root / "gt.json", order="gt", progress=False,
                               image_fit=None)["order_fit"]
    assert main(["predict", str(data), "--checkpoint", str(ckpt), "--out", str(root / "unchecked.json"),
                 "--order", "predicted", "--no-order-fit", "--no-image-fit", "--no-progress"]) == 0
    assert "order fit: off" in capsys.readouterr().out


def test_predict_user_errors(trained, tmp_path, capsys):
    data, ckpt, root = trained
    args = [
        "predict",
        str(data),
        "--checkpoint",
        str(ckpt),
        "--out",
        str(tmp_path / "p.json"),
        "--no-progress",
    ]
    assert main([*args, "--order", "none"]) == 2
    assert main([*args, "--conditioning", "final"]) == 2
    raw = write_box_dataset(tmp_path / "raw", render=False)
    assert (
        main(
            [
                "predict",
                str(raw),
                "--checkpoint",
                str(ckpt),
                "--out",
                str(tmp_path / "q.json"),
                "--no-progress",
            ]
        )
        == 2
    )
    assert main(["predict", str(data), "--checkpoint", str(data / "index.json"), "--out", "x.json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and all(line.startswith("assembly-sim predict: error:") for line in err)
    assert "order guidance" in err[0] and "conditioning" in err[1] and "assembly-sim render" in err[2]
    small = tiny_config(max_parts=3)
    save_checkpoint(tmp_path / "small.safetensors", small, build_models(small))
    with pytest.raises(Exception, match="maximum"):
        predict_dataset(data, tmp_path / "small.safetensors", tmp_path / "r.json", progress=False)
    baseline = tiny_config(use_pe=False, rope=False, order_model=False, instance_encoding=True)
    save_checkpoint(tmp_path / "noorder.safetensors", baseline, build_models(baseline))
    s = predict_dataset(data, tmp_path / "noorder.safetensors", tmp_path / "n.json", progress=False)
    assert s["order"] == "none"
    assert all("order" not in v for v in json.loads((tmp_path / "n.json").read_text()).values())
