"""Training: a step lowers the loss, learning-rate schedule, exact resume, run-folder rules."""

from __future__ import annotations

import csv
import signal
import subprocess
import sys
import time

import pytest
import torch

from assembly_sim.errors import UserError
from model.checkpoint import build_models, load_state, read_checkpoint
from model.config import TrainConfig
from model.loop import learning_rate
from model.stages import STAGES, Stage
from model.steps import step_function
from model.train import run_training
from tests.model_helpers import state_equal, synthetic_batch, tiny_config, write_box_dataset


@pytest.fixture(scope="module")
def box_data(tmp_path_factory):
    return write_box_dataset(tmp_path_factory.mktemp("boxes"))


@pytest.mark.parametrize("stage", STAGES)
def test_training_steps_lower_the_loss(stage):
    torch.manual_seed(0)
    cfg = tiny_config()
    model = build_models(cfg)[stage]
    batch = synthetic_batch([3, 5, 8, 4], cfg)
    step = step_function(stage)
    opt = torch.optim.AdamW(model.parameters(), lr=2e-3)
    losses = []
    for k in range(25):
        out = step(model, batch, cfg, torch.Generator().manual_seed(k))
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
        losses.append(float(out["loss"].detach()))
    assert sum(losses[-5:]) / 5 < 0.7 * sum(losses[:5]) / 5, losses


def test_learning_rate_schedules():
    t = TrainConfig(epochs=10, lr=1.0, warmup_epochs=1, schedule="cosine")
    assert learning_rate(t, 0, 10) == pytest.approx(0.1)
    assert learning_rate(t, 9, 10) == pytest.approx(1.0)
    assert learning_rate(t, 99, 10) == pytest.approx(0.01, abs=1e-3)
    s = TrainConfig(epochs=20, lr=1.0, warmup_epochs=0, schedule="step", step_size=5, gamma=0.5)
    assert [learning_rate(s, e * 4, 4) for e in (0, 4, 5, 10)] == pytest.approx([1.0, 1.0, 0.5, 0.25])


def _rows(path):
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k != "seconds"} for r in csv.DictReader(f)]


def test_resume_continues_exactly(box_data, tmp_path):
    kw = dict(cache=tmp_path / "cache", progress=False)
    full = run_training("tiny", box_data, tmp_path / "full", **kw)
    assert full.stages[Stage.ORDER]["epoch"] == 2 and full.stages[Stage.POSE]["epoch"] == 2
    part = tmp_path / "part"
    first = run_training("tiny", box_data, part, stop_after_epochs=1, **kw)
    assert first.stages[Stage.ORDER]["epoch"] == 1 and Stage.POSE not in first.stages  # waits for order
    run_training(None, box_data, part, resume=True, stop_after_epochs=1, **kw)
    run_training(None, box_data, part, resume=True, **kw)
    for stage in STAGES:
        a, b = load_state(tmp_path / "full" / stage / "state.pt"), load_state(part / stage / "state.pt")
        assert a["epoch"] == b["epoch"] == 2
        assert state_equal(a["model"], b["model"]), stage
        assert _rows(tmp_path / "full" / stage / "log.csv") == _rows(part / stage / "log.csv")
    cfg_a, states_a = read_checkpoint(tmp_path / "full" / "model.safetensors")
    cfg_b, states_b = read_checkpoint(part / "model.safetensors")
    assert cfg_a == cfg_b and states_a.keys() == states_b.keys() == set(STAGES)
    assert all(state_equal(states_a[k], states_b[k]) for k in states_a)


def test_run_folder_rules(box_data, tmp_path):
    kw = dict(cache=tmp_path / "cache", progress=False)
    run = tmp_path / "run"
    run_training("tiny", box_data, run, stage="order", **kw)
    with pytest.raises(UserError, match="--resume"):
        run_training("tiny", box_data, run, stage="order", **kw)
    with pytest.raises(UserError, match="config differs"):
        run_training("tiny", box_data, run, resume=True, overrides=["model.dim=64"], **kw)
    summary = run_training("tiny", box_data, run, stage="pose", **kw)  # the second stage needs no --resume
    assert summary.stages[Stage.POSE]["epoch"] == 2
    with pytest.raises(UserError, match="--config is required"):
        run_training(None, box_data, tmp_path / "fresh", **kw)
    with pytest.raises(UserError, match="unknown key"):
        run_training("tiny", box_data, tmp_path / "x", overrides=["model.dimension=3"], **kw)
    with pytest.raises(UserError, match="one of"):
        run_training("tiny", box_data, tmp_path / "y", overrides=["model.conditioning=video"], **kw)


def test_dataset_without_manuals_is_a_user_error(tmp_path):
    data = write_box_dataset(tmp_path / "raw", render=False)
    with pytest.raises(UserError, match="assembly-sim render"):
        run_training("tiny", data, tmp_path / "run", cache=tmp_path / "cache", progress=False)


@pytest.mark.slow
def test_torchrun_two_processes(box_data, tmp_path):
    """DistributedDataParallel on CPU (gloo): two ranks train and rank 0 writes the run."""
    import subprocess
    import sys

    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        "--nproc_per_node=2",
        "-m",
        "assembly_sim.cli",
        "train",
        "--config",
        "tiny",
        "--data",
        str(box_data),
        "--out",
        str(tmp_path / "run"),
        "--cache",
        str(tmp_path / "cache"),
        "--no-progress",
        "--threads",
        "1",
    ]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (tmp_path / "run" / "model.safetensors").exists()
    assert load_state(tmp_path / "run" / "pose" / "state.pt")["epoch"] == 2


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_stops_training_keeps_finished_epochs_and_resume_is_exact(box_data, tmp_path, sig):
    """A real signal to ``assembly-sim train``: it stops within seconds (exit 128 + signal),
    keeping every finished epoch, and a resumed run gives the weights of a run never interrupted."""
    long = ["order_train.epochs=400"]  # far more than can finish before the signal
    # One thread everywhere, as the command's --threads 1: float sums depend on the thread count.
    kw = dict(cache=tmp_path / "cache", progress=False, overrides=long, threads=1)
    threads = torch.get_num_threads()
    try:
        _signal_then_resume(box_data, tmp_path, sig, long, kw)
    finally:
        torch.set_num_threads(threads)


def _signal_then_resume(box_data, tmp_path, sig, long, kw):
    run_training("tiny", box_data, tmp_path / "warm", stop_after_epochs=1, **kw)  # builds the cache
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "assembly_sim.cli", "train", "--config", "tiny", "--data", str(box_data),
           "--out", str(run), "--cache", str(tmp_path / "cache"), "--no-progress", "--threads", "1",
           "--set", long[0]]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    state = run / "order" / "state.pt"
    deadline = time.monotonic() + 300
    while not state.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert proc.poll() is None, proc.communicate()[1][-2000:]
    proc.send_signal(sig)
    sent = time.monotonic()
    _, err = proc.communicate(timeout=60)
    stopped_in = time.monotonic() - sent
    assert proc.returncode == 128 + sig, err[-2000:]
    assert "interrupted; finished work is kept" in err and "Traceback" not in err
    assert stopped_in < 5.0, stopped_in
    done = load_state(state)["epoch"]
    assert 1 <= done < 400
    assert not list(run.rglob("*.tmp*"))  # no half-written file left behind
    resumed = run_training(None, box_data, run, resume=True, stop_after_epochs=1, **kw)
    assert resumed.stages[Stage.ORDER]["epoch"] == done + 1
    run_training("tiny", box_data, tmp_path / "ref", stop_after_epochs=done + 1, **kw)
    a, b = load_state(state), load_state(tmp_path / "ref" / "order" / "state.pt")
    assert a["epoch"] == b["epoch"] == done + 1 and state_equal(a["model"], b["model"])
    assert _rows(run / "order" / "log.csv") == _rows(tmp_path / "ref" / "order" / "log.csv")
