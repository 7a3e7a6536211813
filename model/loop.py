"""The epoch loop of one training stage: schedule, seeding, optimisation, validation, saving.

Every epoch reseeds every random source from ``(seed, stage, epoch)`` and ends with a saved
state, so a run interrupted at any point resumes from its last finished epoch and produces
exactly the weights an uninterrupted run would.
"""

from __future__ import annotations

import math
import random
import time
from typing import Any

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from assembly_sim.errors import UserError
from model.config import RunConfig, TrainConfig
from model.data import AssemblyDataset
from model.distributed import Dist, epoch_loader
from model.run_folder import RunFolder, read_state
from model.stages import Stage
from model.steps import step_function, validation_function


def seed_everything(seed: int, stage: Stage, epoch: int) -> torch.Generator:
    """Reseed Python, numpy and torch for one epoch; returns the CPU generator for sampling."""
    s = (seed * 1000003 + stage.salt * 7919 + epoch) % (2**31)
    random.seed(s)
    np.random.seed(s)
    torch.manual_seed(s)
    return torch.Generator().manual_seed(s)


def learning_rate(tcfg: TrainConfig, step: int, steps_per_epoch: int) -> float:
    """Warm-up (linear) then cosine decay to 1% or step decay (``gamma`` every ``step_size`` epochs)."""
    warm = tcfg.warmup_epochs * steps_per_epoch
    if warm > 0 and step < warm:
        return tcfg.lr * (step + 1) / warm
    total = max(1, tcfg.epochs * steps_per_epoch)
    if tcfg.schedule == "cosine":
        progress = min(1.0, (step - warm) / max(1.0, total - warm))
        return tcfg.lr * (0.01 + 0.99 * 0.5 * (1.0 + math.cos(math.pi * progress)))
    return tcfg.lr * tcfg.gamma ** ((step // max(1, steps_per_epoch)) // max(1, tcfg.step_size))


def _last_validation(history: list[dict[str, Any]]) -> dict[str, float]:
    """The latest row's validation figures (shown in the progress bar until the next ones)."""
    for row in reversed(history):
        if any(k.startswith("val_") for k in row):
            return {k: v for k, v in row.items() if k.startswith("val_")}
    return {}


def _print_row(stage: Stage, tcfg: TrainConfig, row: dict[str, Any]) -> None:
    shown = {k: v for k, v in row.items() if k != "epoch"}
    tqdm.write(
        f"{stage} epoch {row['epoch']}/{tcfg.epochs}: "
        + ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in shown.items())
    )


def train_stage(
    stage: Stage,
    model: nn.Module,
    cfg: RunConfig,
    train_ds: AssemblyDataset,
    val_ds: AssemblyDataset | None,
    run: RunFolder,
    device: torch.device,
    dist: Dist,
    progress: bool = True,
    stop_after_epochs: int | None = None,
) -> dict[str, Any]:
    """Train one stage to ``epochs`` (continuing from its saved state if any); returns its last log row."""
    tcfg = stage.train_config(cfg)
    step_fn = step_function(stage)
    val_fn = validation_function(stage)
    state_path = run.state_path(stage)
    model.to(device)
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=tcfg.lr, weight_decay=tcfg.weight_decay)
    start, history = 0, []
    if state_path.exists():
        state = read_state(state_path, model)
        try:
            opt.load_state_dict(state["optimizer"])
        except (ValueError, KeyError, TypeError) as err:
            raise UserError(f"optimiser state does not fit this run ({err})", state_path) from None
        start, history = int(state["epoch"]), list(state["history"])
    if start >= tcfg.epochs:
        return history[-1] if history else {}
    ddp = model
    if dist.world > 1:
        ddp = nn.parallel.DistributedDataParallel(
            model, device_ids=[device.index] if device.type == "cuda" else None
        )
    per_rank = math.ceil(len(train_ds) / dist.world)
    steps_per_epoch = max(1, math.ceil(per_rank / tcfg.batch_size))
    last_val = _last_validation(history)
    end = tcfg.epochs if stop_after_epochs is None else min(tcfg.epochs, start + stop_after_epochs)
    for epoch in range(start, end):
        gen = seed_everything(cfg.seed, stage, epoch)
        loader = epoch_loader(train_ds, tcfg.batch_size, True, cfg.seed, epoch, dist, cfg.data.num_workers)
        ddp.train()
        sums: dict[str, float] = {}
        count = 0
        t0 = time.perf_counter()
        bar = tqdm(
            loader,
            desc=f"{stage} {epoch + 1}/{tcfg.epochs}",
            unit="batch",
            leave=False,
            disable=not (progress and dist.main),
        )
        for k, batch in enumerate(bar):
            lr = learning_rate(tcfg, epoch * steps_per_epoch + k, steps_per_epoch)
            for g in opt.param_groups:
                g["lr"] = lr
            out = step_fn(ddp, batch.to(device), cfg, gen)
            opt.zero_grad(set_to_none=True)
            out["loss"].backward()
            if tcfg.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(params, tcfg.grad_clip)
            opt.step()
            for key, v in out.items():
                sums[key] = sums.get(key, 0.0) + float(v.detach())
            count += 1
            bar.set_postfix(
                loss=f"{sums['loss'] / count:.4f}", **{k: f"{v:.3f}" for k, v in last_val.items()}
            )
        row: dict[str, Any] = {"epoch": epoch + 1, "lr": lr, "seconds": time.perf_counter() - t0}
        row.update({f"train_{k}": v / max(1, count) for k, v in sums.items()})
        if (
            val_ds is not None
            and len(val_ds)
            and ((epoch + 1) % tcfg.val_every == 0 or epoch + 1 == tcfg.epochs)
        ):
            if dist.main:
                vloader = epoch_loader(val_ds, tcfg.batch_size, False, cfg.seed, epoch, Dist(), 0)
                last_val = val_fn(model, vloader, cfg, device)
                row.update(last_val)
        history.append(row)
        if dist.main:
            run.save_state(
                stage,
                {
                    "model": model.state_dict(),
                    "optimizer": opt.state_dict(),
                    "epoch": epoch + 1,
                    "history": history,
                    "config": cfg.to_json(),
                },
            )
            run.write_log(stage, history)
            if progress:
                _print_row(stage, tcfg, row)
        dist.barrier()
    return history[-1] if history else {}
