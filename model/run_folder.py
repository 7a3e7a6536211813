"""The run folder of ``assembly-sim train``: what is stored where, read and written atomically.

Layout (``S`` is a stage name, :class:`model.stages.Stage`)::

    RUN/config.json            the effective config (overrides applied)
    RUN/split.json             training and validation assembly ids
    RUN/S/state.pt             resumable training state (weights, optimiser, epoch, history)
    RUN/S/log.csv              one row per epoch: losses, learning rate, validation figures
    RUN/order/predicted_steps.json   the order model's steps for every assembly (pose-stage input)
    RUN/model.safetensors      the trained networks + config (what ``assembly-sim predict`` reads)

Every write is atomic, so an interrupted run leaves only whole files. Damaged inputs a run relies
on (a state, the split) are one-line :class:`UserError`; derived files that can be recomputed
(the predicted steps) are recomputed.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from torch import nn

from assembly_sim import atomic_io
from assembly_sim.errors import UserError
from model.checkpoint import load_state, load_state_into, save_checkpoint, save_state
from model.config import RunConfig, load_config
from model.stages import STAGES, Stage

STATE_KEYS = ("model", "optimizer", "epoch", "history")


def read_state(path: Path, model: nn.Module | None = None) -> dict[str, Any]:
    """A stage's training state, its weights loaded into ``model`` when given.

    A file that is not a training state, or weights of another network, raise :class:`UserError`.
    """
    state = load_state(path)
    if not isinstance(state, dict) or not all(k in state for k in STATE_KEYS):
        raise UserError("not a training state written by 'assembly-sim train'", path)
    if model is not None:
        load_state_into(model, state["model"], path)
    return state


def draw_split(ids: list[str], cfg: RunConfig) -> tuple[list[str], list[str]]:
    """Training and validation ids, drawn by ``cfg.seed`` (``data.val_fraction``, at most ``max_val``)."""
    rng = np.random.default_rng(cfg.seed)
    perm = [ids[i] for i in rng.permutation(len(ids))]
    n_val = min(cfg.data.max_val, int(round(cfg.data.val_fraction * len(ids))))
    if len(ids) - n_val < 1:
        n_val = 0
    return sorted(perm[n_val:]), sorted(perm[:n_val])


@dataclass(frozen=True)
class RunFolder:
    """One run folder (see the module docstring); ``root`` need not exist yet."""

    root: Path

    @property
    def config_path(self) -> Path:
        return self.root / "config.json"

    @property
    def split_path(self) -> Path:
        return self.root / "split.json"

    @property
    def checkpoint_path(self) -> Path:
        return self.root / "model.safetensors"

    @property
    def steps_path(self) -> Path:
        return self.root / Stage.ORDER / "predicted_steps.json"

    def state_path(self, stage: Stage) -> Path:
        return self.root / stage / "state.pt"

    def log_path(self, stage: Stage) -> Path:
        return self.root / stage / "log.csv"

    def has_state(self, stage: Stage) -> bool:
        """Whether ``stage`` has a saved training state."""
        return self.state_path(stage).exists()

    def prepare(self, cfg: RunConfig, resume: bool, stages: tuple[Stage, ...]) -> RunConfig:
        """Check the folder fits this run and write its ``config.json``; returns the run's config.

        A folder started with another config, or one that already trained ``stages`` without
        ``resume``, is refused with a :class:`UserError`.
        """
        if self.config_path.exists():
            saved = load_config(self.config_path)
            if saved.to_json() != cfg.to_json():
                raise UserError(
                    "config differs from the one this run was started with (see its config.json)", self.root
                )
            if not resume and any(self.has_state(s) for s in stages):
                raise UserError(
                    "run folder already holds training for this stage; pass --resume to continue it "
                    "or choose another --out",
                    self.root,
                )
            return saved
        if resume and any(self.has_state(s) for s in STAGES):
            raise UserError("run folder has training states but no config.json", self.root)
        atomic_io.write_json(self.config_path, cfg.to_dict())
        return cfg

    def epochs_done(self, stage: Stage) -> int:
        """Epochs of ``stage`` finished and saved (0 before the first)."""
        path = self.state_path(stage)
        return int(read_state(path)["epoch"]) if path.exists() else 0

    def save_state(self, stage: Stage, state: dict[str, Any]) -> None:
        """Write a stage's training state (``STATE_KEYS`` and the config)."""
        save_state(self.state_path(stage), state)

    def load_trained(self, stage: Stage, model: nn.Module) -> bool:
        """Load the saved weights of ``stage`` into ``model``; False when it has none yet."""
        if not self.has_state(stage):
            return False
        read_state(self.state_path(stage), model)
        return True

    def read_split(self, ids: list[str]) -> tuple[list[str], list[str]] | None:
        """The saved split (None when there is none); unreadable or naming ids the dataset lacks:
        :class:`UserError`."""
        path = self.split_path
        if not path.exists():
            return None
        try:
            split = json.loads(path.read_text(encoding="utf-8"))
            train_ids, val_ids = list(split["train"]), list(split["val"])
        except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError):
            raise UserError("unreadable split; delete it to draw the split again", path) from None
        missing = sorted(set(train_ids + val_ids) - set(ids))
        if missing:
            raise UserError(
                f"lists {len(missing)} assemblies the dataset lacks (e.g. {missing[0]!r}); "
                "train on the dataset the run started with, or choose another --out",
                path,
            )
        return train_ids, val_ids

    def write_split(self, train_ids: list[str], val_ids: list[str]) -> None:
        atomic_io.write_json(self.split_path, {"train": train_ids, "val": val_ids})

    def read_steps(self) -> dict[str, np.ndarray] | None:
        """Saved predicted steps, or None when absent or damaged (they are recomputed then)."""
        try:
            raw = json.loads(self.steps_path.read_text())
            return {str(k): np.asarray(v, dtype=np.int64) for k, v in raw.items()}
        except (OSError, json.JSONDecodeError, UnicodeDecodeError, AttributeError, TypeError, ValueError):
            return None

    def write_steps(self, steps: dict[str, list[int]]) -> None:
        atomic_io.write_json(self.steps_path, steps, indent=None)

    def write_log(self, stage: Stage, history: list[dict[str, Any]]) -> None:
        """``log.csv`` of ``stage``: one row per epoch, columns in order of first appearance."""
        keys: list[str] = []
        for row in history:
            keys += [k for k in row if k not in keys]
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
        writer.writeheader()
        for row in history:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
        atomic_io.write_text(self.log_path(stage), buf.getvalue())

    def write_checkpoint(self, cfg: RunConfig, trained: dict[Stage, nn.Module]) -> Path:
        """``model.safetensors`` of the networks trained so far."""
        return save_checkpoint(self.checkpoint_path, cfg, trained)
