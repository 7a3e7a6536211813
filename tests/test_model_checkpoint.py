"""Checkpoints round-trip exactly; foreign or damaged files are user errors."""

from __future__ import annotations

import json

import pytest
import torch
from safetensors.torch import load_file, save_file

from assembly_sim.errors import UserError
from model.checkpoint import (
    build_models,
    load_models,
    load_state,
    read_checkpoint,
    save_checkpoint,
    save_state,
)
from model.stages import STAGES, Stage
from tests.model_helpers import state_equal, synthetic_batch, tiny_config


def test_round_trip_is_exact(tmp_path):
    torch.manual_seed(0)
    cfg = tiny_config()
    models = build_models(cfg)
    path = save_checkpoint(tmp_path / "m.safetensors", cfg, models)
    cfg2, loaded = load_models(path)
    assert cfg2 == cfg and loaded.keys() == set(STAGES)
    for k in models:
        assert state_equal(models[k].state_dict(), loaded[k].state_dict())
    batch = synthetic_batch([4, 6], cfg)
    args = (
        batch.points,
        batch.part_mask,
        batch.float_images(),
        batch.step_mask,
        batch.gt_steps,
        batch.instance,
    )
    with torch.no_grad():
        assert torch.equal(models[Stage.POSE].eval()(*args), loaded[Stage.POSE](*args))


def test_training_state_loads_with_weights_only(tmp_path):
    model = build_models(tiny_config())[Stage.POSE]
    opt = torch.optim.AdamW(model.parameters())
    model(*_args(model)).sum().backward()
    opt.step()
    save_state(
        tmp_path / "s.pt",
        {
            "model": model.state_dict(),
            "optimizer": opt.state_dict(),
            "epoch": 3,
            "history": [{"epoch": 1, "loss": 0.5}],
        },
    )
    state = load_state(tmp_path / "s.pt")  # torch.load(weights_only=True) inside
    assert state["epoch"] == 3 and state_equal(state["model"], model.state_dict())
    opt2 = torch.optim.AdamW(model.parameters())
    opt2.load_state_dict(state["optimizer"])


def _args(model):
    cfg = model.cfg
    batch = synthetic_batch([3], tiny_config(**{k: getattr(cfg, k) for k in ("dim",)}))
    return (
        batch.points,
        batch.part_mask,
        batch.float_images(),
        batch.step_mask,
        batch.gt_steps,
        batch.instance,
    )


def test_checkpoint_of_another_config_is_a_user_error(tmp_path):
    cfg = tiny_config()
    path = save_checkpoint(tmp_path / "m.safetensors", cfg, build_models(cfg))
    tensors = load_file(str(path))
    other = tiny_config(dim=48)
    meta = {
        "format": "manual-pa-checkpoint",
        "version": "1",
        "config": other.to_json(),
        "models": "order,pose",
    }
    save_file(tensors, str(tmp_path / "mixed.safetensors"), metadata=meta)
    with pytest.raises(UserError, match="do not fit"):
        load_models(tmp_path / "mixed.safetensors")
    save_file(tensors, str(tmp_path / "bare.safetensors"))
    with pytest.raises(UserError, match="not a Manual-PA checkpoint"):
        read_checkpoint(tmp_path / "bare.safetensors")
    (tmp_path / "junk.safetensors").write_bytes(b"\x00" * 64)
    with pytest.raises(UserError, match="not a safetensors"):
        read_checkpoint(tmp_path / "junk.safetensors")
    with pytest.raises(UserError, match="not found"):
        read_checkpoint(tmp_path / "missing.safetensors")
    bad = dict(meta, config=json.dumps({"model": {"dim": "wide"}}))
    save_file(tensors, str(tmp_path / "badcfg.safetensors"), metadata=bad)
    with pytest.raises(UserError):
        load_models(tmp_path / "badcfg.safetensors")
