"""Checkpoints: one ``.safetensors`` file per trained model, and resumable training states.

- A *model checkpoint* (``RUN/model.safetensors``, what ``assembly-sim predict`` reads) holds the
  weights of the networks of the trained stages (:class:`model.stages.Stage`: the order model's
  tensors prefixed ``order.``, the pose model's ``pose.``) and, in its
  metadata, the full run config as JSON, so it rebuilds its own network. It is plain tensors: no
  pickle, nothing executable.
- A *training state* (``RUN/<stage>/state.pt``) adds the optimiser state, the epoch and the
  per-epoch history so ``--resume`` continues exactly. It is written with ``torch.save`` of
  tensors and plain Python values only and read with ``torch.load(weights_only=True)``.

Both are written atomically (temporary file, then rename).
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import torch
from torch import nn

from assembly_sim import atomic_io
from assembly_sim.errors import UserError
from model.config import RunConfig, config_from_dict
from model.stages import STAGES, Stage, config_stages

FORMAT = "manual-pa-checkpoint"
VERSION = "1"


def _unwrap(model: nn.Module) -> nn.Module:
    return model.module if hasattr(model, "module") else model


def save_checkpoint(path: str | Path, cfg: RunConfig, models: dict[Stage, nn.Module]) -> Path:
    """Write ``models`` (one network per trained :class:`Stage`) with ``cfg`` to ``path``."""
    from safetensors.torch import save

    tensors: dict[str, torch.Tensor] = {}
    for prefix, model in models.items():
        if prefix not in STAGES:
            raise ValueError(f"unknown model name {prefix!r}")
        for k, v in _unwrap(model).state_dict().items():
            tensors[f"{prefix}.{k}"] = v.detach().cpu().contiguous()
    meta = {"format": FORMAT, "version": VERSION, "config": cfg.to_json(), "models": ",".join(sorted(models))}
    return atomic_io.write_bytes(path, save(tensors, metadata=meta))


def read_checkpoint(path: str | Path) -> tuple[RunConfig, dict[Stage, dict[str, torch.Tensor]]]:
    """Read a model checkpoint: its config and ``{stage: state_dict}``.

    Anything that is not a checkpoint written by :func:`save_checkpoint` raises :class:`UserError`.
    """
    from safetensors import SafetensorError, safe_open

    path = Path(path)
    if not path.is_file():
        raise UserError("checkpoint file not found", path)
    try:
        with safe_open(str(path), "pt", device="cpu") as f:
            meta = f.metadata() or {}
            tensors = {k: f.get_tensor(k) for k in f.keys()}
    except (SafetensorError, OSError, ValueError) as err:
        raise UserError(f"not a safetensors checkpoint ({err})", path) from None
    if meta.get("format") != FORMAT:
        raise UserError("not a Manual-PA checkpoint (no manual-pa-checkpoint metadata)", path)
    if meta.get("version") != VERSION:
        raise UserError(
            f"checkpoint version {meta.get('version')} is not supported (expected {VERSION})", path
        )
    try:
        cfg = config_from_dict(json.loads(meta["config"]), str(path))
    except (KeyError, json.JSONDecodeError) as err:
        raise UserError(f"checkpoint config unreadable ({err})", path) from None
    states: dict[Stage, dict[str, torch.Tensor]] = {}
    for k, v in tensors.items():
        prefix, _, rest = k.partition(".")
        if prefix not in STAGES:
            raise UserError(f"unexpected tensor {k!r}", path)
        states.setdefault(Stage(prefix), {})[rest] = v
    return cfg, states


def load_state_into(model: nn.Module, state: dict[str, torch.Tensor], source: str | Path) -> None:
    """Load ``state`` into ``model`` exactly; another config's weights raise :class:`UserError`."""
    own = model.state_dict()
    for k, v in state.items():
        # DINOv2 register tokens exist only in the "_reg" weights: create the slot before loading.
        if k.endswith("register_tokens") and k not in own:
            owner = model.get_submodule(k.rsplit(".", 1)[0])
            owner.register_tokens = nn.Parameter(torch.zeros_like(v), requires_grad=False)
        elif k.endswith("pos_embed") and k in own and own[k].shape != v.shape:
            owner = model.get_submodule(k.rsplit(".", 1)[0])
            owner.pos_embed = nn.Parameter(torch.zeros_like(v), requires_grad=False)
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    shapes = [k for k in own if k in state and own[k].shape != state[k].shape]
    if missing or unexpected or shapes:
        detail = (
            f"missing {missing[:2]}"
            if missing
            else f"unexpected {unexpected[:2]}"
            if unexpected
            else f"shape mismatch at {shapes[:2]}"
        )
        raise UserError(f"weights do not fit the network of the checkpoint's config ({detail})", source)
    model.load_state_dict(state, strict=True)


def save_state(path: str | Path, state: dict[str, Any]) -> Path:
    """Atomically write a training state (tensors and plain Python values only)."""
    buf = io.BytesIO()
    torch.save(state, buf)
    return atomic_io.write_bytes(path, buf.getvalue())


def load_state(path: str | Path) -> dict[str, Any]:
    """Read a training state with ``torch.load(weights_only=True)``."""
    path = Path(path)
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise UserError("training state not found", path) from None
    except Exception as err:  # noqa: BLE001 - a damaged file is the user's input problem
        raise UserError(f"unreadable training state ({type(err).__name__}: {err})", path) from None


def build_models(cfg: RunConfig, pretrained: bool = True) -> dict[Stage, nn.Module]:
    """Fresh networks for ``cfg``, one per stage it trains (:func:`model.stages.config_stages`)."""
    from model.order import OrderModel
    from model.pose import PoseModel

    # Built pose first, then order: the random initial weights depend on this order.
    models: dict[Stage, nn.Module] = {Stage.POSE: PoseModel(cfg.model, pretrained)}
    if Stage.ORDER in config_stages(cfg):
        models[Stage.ORDER] = OrderModel(cfg.model, pretrained)
    return models


def load_models(
    path: str | Path, device: torch.device | str = "cpu"
) -> tuple[RunConfig, dict[Stage, nn.Module]]:
    """Rebuild the networks stored in a model checkpoint, in eval mode on ``device``.

    Returns the config and the models the checkpoint holds, by stage.
    """
    cfg, states = read_checkpoint(path)
    fresh = build_models(cfg, pretrained=False)
    models = {}
    for name, state in states.items():
        if name not in fresh:
            raise UserError(f"checkpoint holds a {name} model its config does not use", path)
        load_state_into(fresh[name], state, path)
        models[name] = fresh[name].to(device).eval()
    return cfg, models
