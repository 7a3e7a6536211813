"""Two-stage training of Manual-PA (``assembly-sim train``).

Stage ``order`` trains the permutation-learning model with the InfoNCE order loss; stage
``pose`` then trains the pose model, its positional encodings fed by the trained order model's
predicted steps (or the ground-truth steps, ``pose_train.order_source``). Baseline configs
without order guidance have only the pose stage (:mod:`model.stages`).

The pieces: :mod:`model.run_folder` (what the run folder holds), :mod:`model.loop` (the epoch
loop of one stage), :mod:`model.steps` (each stage's loss and validation),
:mod:`model.distributed` (``torchrun``: DistributedDataParallel, one process per GPU, or gloo
on CPU). This module runs the stages in order.

An interrupted run keeps every finished epoch and resumes with ``--resume``; since each epoch
reseeds every random source from ``(seed, stage, epoch)``, it produces exactly the weights an
uninterrupted run would. (The CLI turns SIGINT and SIGTERM into a ``KeyboardInterrupt``,
:mod:`assembly_sim.interrupt`, which ends training between two operations.)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from assembly_sim.errors import UserError
from model.checkpoint import build_models
from model.config import RunConfig, load_config
from model.data import AssemblyDataset, build_cache
from model.distributed import Dist, init_distributed
from model.loop import train_stage
from model.run_folder import RunFolder, draw_split
from model.stages import Stage, config_stages, parse_stages
from model.steps import predicted_steps_for


@dataclass
class TrainingSummary:
    """What one call of :func:`run_training` did.

    Attributes:
        run: the run folder.
        train, val: numbers of training and validation assemblies.
        stages: the last log row of each stage trained in this call (a stage already finished
            before the call gives its final row).
        checkpoint: the model checkpoint written, or None when no stage has weights yet.
    """

    run: str
    train: int
    val: int
    stages: dict[Stage, dict[str, Any]] = field(default_factory=dict)
    checkpoint: str | None = None


def run_training(
    config: str | Path | None,
    data: str | Path,
    out: str | Path,
    resume: bool = False,
    stage: str = "both",
    cache: str | Path | None = None,
    device: str | None = None,
    overrides: list[str] | None = None,
    progress: bool = True,
    threads: int | None = None,
    stop_after_epochs: int | None = None,
) -> TrainingSummary:
    """Train the configured networks on the dataset at ``data`` into the run folder ``out``.

    Args:
        config: config file or shipped config name (``None`` with ``resume``: the run's own).
        stage: a stage name (:class:`model.stages.Stage`) or ``"both"``.
        cache: folder for prepared inputs (default ``DATA/.cache/model``).
        overrides: ``section.key=value`` changes to the config.
        stop_after_epochs: train at most this many epochs per stage in this call (the run stays
            resumable); the pose stage never starts before the order stage it depends on is done.
    Returns:
        The stages trained and the checkpoint written.
    """
    from assembly_sim.datasets.opener import load_dataset

    wanted = parse_stages(stage)
    if threads:
        torch.set_num_threads(threads)
    run = RunFolder(Path(out))
    if config is None:
        if not (resume and run.config_path.exists()):
            raise UserError("--config is required (unless resuming a run that has a config.json)", run.root)
        config = run.config_path
    cfg = load_config(config, overrides)
    dist, dev = init_distributed(device)
    if dist.main:
        cfg = run.prepare(cfg, resume, wanted)
    dist.barrier()
    ds = load_dataset(data, max_parts=cfg.model.max_parts)
    if len(ds) == 0:
        raise UserError("dataset has no assemblies", data)
    split = run.read_split(ds.ids)
    if split is None:
        split = draw_split(ds.ids, cfg)
        if dist.main:
            run.write_split(*split)
    train_ids, val_ids = split
    cache_root = Path(cache) if cache else Path(data) / ".cache" / "model"
    if dist.main:
        train_paths = build_cache(ds, cfg, cache_root, train_ids, progress)
        val_paths = build_cache(ds, cfg, cache_root, val_ids, progress)
    dist.barrier()
    if not dist.main:
        train_paths = build_cache(ds, cfg, cache_root, train_ids, False)
        val_paths = build_cache(ds, cfg, cache_root, val_ids, False)
    mem = cfg.data.memory_cache
    summary = TrainingSummary(str(run.root), len(train_ids), len(val_ids))
    torch.manual_seed(cfg.seed)  # initial weights depend on the seed only, whatever ran before
    models = build_models(cfg)
    trained: dict[Stage, nn.Module] = {}

    for st in config_stages(cfg):
        steps = None
        train_it = st in wanted
        if st is Stage.POSE and train_it and cfg.pose_train.order_source == "predicted":
            if run.epochs_done(Stage.ORDER) < cfg.order_train.epochs:
                if len(wanted) == 1:
                    raise UserError(
                        "pose stage with order_source 'predicted' needs the order stage first "
                        "(--stage order or both)",
                        run.root,
                    )
                train_it = False  # interrupted before the order model was finished: resume it first
            else:
                order_model = trained[Stage.ORDER]
                steps = _predicted_steps(run, order_model, train_paths, val_paths, cfg, dev, dist, progress)
        if train_it:
            summary.stages[st] = train_stage(
                st,
                models[st],
                cfg,
                AssemblyDataset(train_paths, mem, steps),
                AssemblyDataset(val_paths, mem, steps),
                run,
                dev,
                dist,
                progress,
                stop_after_epochs,
            )
        if run.load_trained(st, models[st]):
            trained[st] = models[st].to(dev)
        if dist.main and trained:
            summary.checkpoint = str(run.write_checkpoint(cfg, trained))
    dist.barrier()
    return summary


def _predicted_steps(
    run: RunFolder,
    order_model: nn.Module,
    train_paths: list[Path],
    val_paths: list[Path],
    cfg: RunConfig,
    device: torch.device,
    dist: Dist,
    progress: bool,
) -> dict[str, np.ndarray]:
    """The trained order model's steps of every assembly, saved in the run (computed once)."""
    saved = run.read_steps()
    if saved is not None:
        return saved
    raw = predicted_steps_for(
        order_model,
        [AssemblyDataset(train_paths, False), AssemblyDataset(val_paths, False)],
        cfg,
        device,
        progress,
    )
    if dist.main:
        run.write_steps(raw)
    return {k: np.asarray(v) for k, v in raw.items()}
