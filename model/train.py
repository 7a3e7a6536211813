"""Two-stage training of Manual-PA (``assembly-sim train``).

Stage ``order`` trains the permutation-learning model with the InfoNCE order loss; stage
``pose`` then trains the pose model, its positional encodings fed by the trained order model's
predicted steps (or the ground-truth steps, ``pose_train.order_source``). Baseline configs
without order guidance have only the pose stage.

Run folder layout::

    RUN/config.json            the effective config (overrides applied)
    RUN/split.json             training and validation assembly ids
    RUN/order/state.pt         resumable training state (weights, optimiser, epoch, history)
    RUN/order/log.csv          one row per epoch: losses, learning rate, validation figures
    RUN/order/predicted_steps.json   the order model's steps for every assembly (pose-stage input)
    RUN/pose/state.pt, RUN/pose/log.csv
    RUN/model.safetensors      the trained networks + config (what ``assembly-sim predict`` reads)

Every write is atomic and every epoch ends with a saved state, so an interrupted run resumes
with ``--resume`` from the last finished epoch and, since each epoch reseeds every random
source from ``(seed, stage, epoch)``, produces exactly the weights an uninterrupted run would.
Runs under ``torchrun`` use DistributedDataParallel (one process per GPU, or gloo on CPU).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import random
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from assembly_sim import atomic_io
from assembly_sim.errors import UserError
from model.checkpoint import build_models, load_state, load_state_into, save_checkpoint, save_state
from model.config import RunConfig, TrainConfig, load_config
from model.data import AssemblyDataset, Batch, build_cache, collate, encoder_points, subsample_points
from model.losses import assembly_metrics, pose_losses
from model.order import info_nce, sample_positive_pairs

STAGES = ("order", "pose")
_STAGE_SALT = {"order": 1, "pose": 2}


# --------------------------------------------------------------------------------------------
# distributed helpers


@dataclass
class Dist:
    """Process-group facts (a single process when not launched by torchrun)."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        """Whether this process writes files and shows progress."""
        return self.rank == 0

    def barrier(self) -> None:
        """Wait for every process (no-op when alone)."""
        if self.world > 1:
            torch.distributed.barrier()


def init_distributed(device: str | None) -> tuple[Dist, torch.device]:
    """Join the process group when ``WORLD_SIZE > 1`` and pick this process's device."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    use_cuda = (device or ("cuda" if torch.cuda.is_available() else "cpu")).startswith("cuda")
    if world > 1:
        rank, local = int(os.environ["RANK"]), int(os.environ.get("LOCAL_RANK", "0"))
        if not torch.distributed.is_initialized():
            torch.distributed.init_process_group(backend="nccl" if use_cuda else "gloo")
        dist = Dist(rank, world, local)
    else:
        dist = Dist()
    if use_cuda:
        torch.cuda.set_device(dist.local_rank)
        return dist, torch.device("cuda", dist.local_rank)
    return dist, torch.device(device or "cpu")


def seed_everything(seed: int, stage: str, epoch: int) -> torch.Generator:
    """Reseed Python, numpy and torch for one epoch; returns the CPU generator for sampling."""
    s = (seed * 1000003 + _STAGE_SALT[stage] * 7919 + epoch) % (2**31)
    random.seed(s)
    np.random.seed(s)
    torch.manual_seed(s)
    return torch.Generator().manual_seed(s)


# --------------------------------------------------------------------------------------------
# learning-rate schedule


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


# --------------------------------------------------------------------------------------------
# per-stage loss and validation


def order_step(
    model: nn.Module, batch: Batch, cfg: RunConfig, gen: torch.Generator
) -> dict[str, torch.Tensor]:
    """InfoNCE order loss of one batch (parts subsampled to ``data.encoder_points``).

    The positive pairs (one random member of every group of every manual, with its step) are
    drawn first and only those parts and steps are encoded: the loss sees nothing else, and it
    halves the work. In multi-part manuals all members of a group share its step, so the same
    draw gives one unit per step. Multi-view pairs need every step (each is fused with the one
    before it), so all steps are encoded then.
    """
    core = model.module if hasattr(model, "module") else model
    bi, pi = sample_positive_pairs(batch.part_mask, batch.group_ids, gen)
    si = batch.gt_steps[bi, pi]
    part_mask = torch.zeros_like(batch.part_mask)
    part_mask[bi, pi] = True
    step_mask = batch.step_mask
    if not core.step_encoder.pair:
        step_mask = torch.zeros_like(batch.step_mask)
        step_mask[bi, si] = True
    pts = subsample_points(batch.points, cfg.data.encoder_points, gen)
    parts, steps = model(pts, part_mask, batch.float_images(), step_mask)
    loss, acc = info_nce(parts[bi, pi], steps[bi, si], core.temperature)
    return {"loss": loss, "acc": acc}


def pose_step(
    model: nn.Module, batch: Batch, cfg: RunConfig, gen: torch.Generator
) -> dict[str, torch.Tensor]:
    """Pose loss of one batch (one random point subset per part serves encoder and losses)."""
    d = cfg.data
    pts = subsample_points(batch.points, max(d.encoder_points, d.loss_points, d.shape_loss_points), gen)
    pred = model(
        pts[:, :, : d.encoder_points],
        batch.part_mask,
        batch.float_images(),
        batch.step_mask,
        batch.input_steps,
        batch.instance,
    )
    return pose_losses(
        pred,
        batch.poses,
        pts[:, :, : d.loss_points],
        batch.group_ids,
        batch.part_mask,
        cfg.pose_train.loss_weights,
        d.shape_loss_points,
        (batch.input_steps, batch.gt_steps) if cfg.pose_train.step_matching and cfg.model.use_pe else None,
    )


@torch.no_grad()
def validate_order(model: nn.Module, loader: Any, cfg: RunConfig, device: torch.device) -> dict[str, float]:
    """Step accuracy, group-level accuracy and Kendall tau of the Hungarian-matched steps."""
    from scipy.stats import kendalltau

    from model.order import predict_steps

    core = model.module if hasattr(model, "module") else model
    core.eval()
    acc, gacc, kts = [], [], []
    for batch in loader:
        batch = batch.to(device)
        pred = predict_steps(
            core,
            encoder_points(batch.points, cfg),
            batch.part_mask,
            batch.group_ids,
            batch.float_images(),
            batch.step_mask,
            cfg.model.sinkhorn_iters,
        )
        for b, steps in enumerate(pred):
            n = len(steps)
            gt = batch.gt_steps[b, :n].cpu().numpy()
            gid = batch.group_ids[b, :n].cpu().numpy()
            acc.append(float(np.mean(steps == gt)))
            group_at_step = np.empty(int(gt.max()) + 1, dtype=np.int64)
            group_at_step[gt] = gid
            gacc.append(float(np.mean(group_at_step[steps] == gid)))
            if n > 1:
                tau = kendalltau(steps, gt, variant="b").statistic
                kts.append(float(tau) if np.isfinite(tau) else 0.0)
    return {
        "val_acc": float(np.mean(acc)),
        "val_group_acc": float(np.mean(gacc)),
        "val_kt": float(np.mean(kts)) if kts else float("nan"),
    }


@torch.no_grad()
def validate_pose(model: nn.Module, loader: Any, cfg: RunConfig, device: torch.device) -> dict[str, float]:
    """PA, SR and SCD on the validation manuals (their steps as the dataset feeds them).

    Metrics use the first ``data.val_points`` points of each part, which keeps validation cheap;
    ``assembly-sim evaluate`` gives the exact figures on all points.
    """
    core = model.module if hasattr(model, "module") else model
    core.eval()
    pa, sr, scd = [], [], []
    for batch in loader:
        batch = batch.to(device)
        pred = core(
            encoder_points(batch.points, cfg),
            batch.part_mask,
            batch.float_images(),
            batch.step_mask,
            batch.input_steps,
            batch.instance,
        )
        pts = batch.points[:, :, : cfg.data.val_points]
        m = assembly_metrics(pred, batch.poses, pts, batch.group_ids, batch.part_mask)
        pa += m["pa"].tolist()
        sr += m["sr"].tolist()
        scd += m["scd"].tolist()
    return {"val_pa": float(np.mean(pa)), "val_sr": float(np.mean(sr)), "val_scd": float(np.mean(scd))}


# --------------------------------------------------------------------------------------------
# the generic stage loop


def _write_log(path: Path, history: list[dict[str, Any]]) -> None:
    keys: list[str] = []
    for row in history:
        keys += [k for k in row if k not in keys]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    writer.writeheader()
    for row in history:
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    atomic_io.write_text(path, buf.getvalue())


def _loader(
    ds: AssemblyDataset, batch_size: int, shuffle: bool, seed: int, epoch: int, dist: Dist, num_workers: int
) -> torch.utils.data.DataLoader:
    sampler = None
    gen = None
    if dist.world > 1:
        sampler = torch.utils.data.distributed.DistributedSampler(
            ds, num_replicas=dist.world, rank=dist.rank, shuffle=shuffle, seed=seed, drop_last=False
        )
        sampler.set_epoch(epoch)
    elif shuffle:
        gen = torch.Generator().manual_seed(seed * 7907 + epoch)
    return torch.utils.data.DataLoader(
        ds,
        batch_size=batch_size,
        shuffle=shuffle and sampler is None,
        sampler=sampler,
        generator=gen,
        collate_fn=collate,
        num_workers=num_workers,
        drop_last=False,
    )


def train_stage(
    stage: str,
    model: nn.Module,
    cfg: RunConfig,
    train_ds: AssemblyDataset,
    val_ds: AssemblyDataset | None,
    run_dir: Path,
    device: torch.device,
    dist: Dist,
    progress: bool = True,
    stop_after_epochs: int | None = None,
) -> dict[str, Any]:
    """Train one stage to ``epochs`` (continuing from its saved state if any); returns its last log row."""
    tcfg = cfg.order_train if stage == "order" else cfg.pose_train
    step_fn: Callable = order_step if stage == "order" else pose_step
    val_fn: Callable = validate_order if stage == "order" else validate_pose
    state_path = run_dir / stage / "state.pt"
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
    last_val: dict[str, float] = {}
    for row in reversed(history):
        if any(k.startswith("val_") for k in row):
            last_val = {k: v for k, v in row.items() if k.startswith("val_")}
            break
    end = tcfg.epochs if stop_after_epochs is None else min(tcfg.epochs, start + stop_after_epochs)
    for epoch in range(start, end):
        gen = seed_everything(cfg.seed, stage, epoch)
        loader = _loader(train_ds, tcfg.batch_size, True, cfg.seed, epoch, dist, cfg.data.num_workers)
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
                vloader = _loader(val_ds, tcfg.batch_size, False, cfg.seed, epoch, Dist(), 0)
                last_val = val_fn(model, vloader, cfg, device)
                row.update(last_val)
        history.append(row)
        if dist.main:
            save_state(
                state_path,
                {
                    "model": model.state_dict(),
                    "optimizer": opt.state_dict(),
                    "epoch": epoch + 1,
                    "history": history,
                    "config": cfg.to_json(),
                },
            )
            _write_log(run_dir / stage / "log.csv", history)
            if progress:
                shown = {k: v for k, v in row.items() if k != "epoch"}
                tqdm.write(
                    f"{stage} epoch {epoch + 1}/{tcfg.epochs}: "
                    + ", ".join(
                        f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in shown.items()
                    )
                )
        dist.barrier()
    return history[-1] if history else {}


# --------------------------------------------------------------------------------------------
# the whole run


def _split(ids: list[str], cfg: RunConfig) -> tuple[list[str], list[str]]:
    rng = np.random.default_rng(cfg.seed)
    perm = [ids[i] for i in rng.permutation(len(ids))]
    n_val = min(cfg.data.max_val, int(round(cfg.data.val_fraction * len(ids))))
    if len(ids) - n_val < 1:
        n_val = 0
    return sorted(perm[n_val:]), sorted(perm[:n_val])


def _prepare_run_dir(out: Path, cfg: RunConfig, resume: bool, stages: tuple[str, ...]) -> RunConfig:
    cfg_path = out / "config.json"
    if cfg_path.exists():
        saved = load_config(cfg_path)
        if saved.to_json() != cfg.to_json():
            raise UserError(
                "config differs from the one this run was started with (see its config.json)", out
            )
        if not resume and any((out / s / "state.pt").exists() for s in stages):
            raise UserError(
                "run folder already holds training for this stage; pass --resume to continue it "
                "or choose another --out",
                out,
            )
        return saved
    if resume and any((out / s / "state.pt").exists() for s in STAGES):
        raise UserError("run folder has training states but no config.json", out)
    atomic_io.write_json(cfg_path, cfg.to_dict())
    return cfg


def _epochs_done(out: Path, stage: str) -> int:
    path = out / stage / "state.pt"
    return int(read_state(path)["epoch"]) if path.exists() else 0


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


def _read_split(path: Path, ids: list[str]) -> tuple[list[str], list[str]]:
    """The run's ``split.json``; unreadable, or naming assemblies the dataset lacks: :class:`UserError`."""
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


def _read_steps(path: Path) -> dict[str, np.ndarray] | None:
    """Saved predicted steps, or None when absent or damaged (they are recomputed then)."""
    try:
        return {str(k): np.asarray(v, dtype=np.int64) for k, v in json.loads(path.read_text()).items()}
    except (OSError, json.JSONDecodeError, UnicodeDecodeError, AttributeError, TypeError, ValueError):
        return None


def predicted_steps_for(
    order_model: nn.Module,
    datasets: list[AssemblyDataset],
    cfg: RunConfig,
    device: torch.device,
    progress: bool,
) -> dict[str, list[int]]:
    """The order model's step of every part of every sample (Hungarian on full point clouds)."""
    from model.order import predict_steps

    order_model.eval()
    out: dict[str, list[int]] = {}
    for ds in datasets:
        loader = torch.utils.data.DataLoader(ds, batch_size=16, shuffle=False, collate_fn=collate)
        for batch in tqdm(loader, desc="predict orders", unit="batch", leave=False, disable=not progress):
            batch = batch.to(device)
            steps = predict_steps(
                order_model,
                encoder_points(batch.points, cfg),
                batch.part_mask,
                batch.group_ids,
                batch.float_images(),
                batch.step_mask,
                cfg.model.sinkhorn_iters,
            )
            for i, s in zip(batch.ids, steps, strict=True):
                out[i] = [int(v) for v in s]
    return out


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
) -> dict[str, Any]:
    """Train the configured networks on the dataset at ``data`` into the run folder ``out``.

    Args:
        config: config file or shipped config name (``None`` with ``resume``: the run's own).
        stage: ``"order"``, ``"pose"`` or ``"both"``.
        cache: folder for prepared inputs (default ``DATA/.cache/model``).
        overrides: ``section.key=value`` changes to the config.
        stop_after_epochs: train at most this many epochs per stage in this call (the run stays
            resumable); the pose stage never starts before the order stage it depends on is done.
    Returns:
        Summary: the last log row of each stage trained and the checkpoint path.
    """
    from assembly_sim.datasets.folder import load_dataset

    if stage not in ("order", "pose", "both"):
        raise UserError(f"--stage must be order, pose or both, got {stage!r}")
    if threads:
        torch.set_num_threads(threads)
    out = Path(out)
    if config is None:
        if not (resume and (out / "config.json").exists()):
            raise UserError("--config is required (unless resuming a run that has a config.json)", out)
        config = out / "config.json"
    cfg = load_config(config, overrides)
    dist, dev = init_distributed(device)
    if dist.main:
        cfg = _prepare_run_dir(out, cfg, resume, STAGES if stage == "both" else (stage,))
    dist.barrier()
    ds = load_dataset(data, max_parts=cfg.model.max_parts)
    if len(ds) == 0:
        raise UserError("dataset has no assemblies", data)
    split_path = out / "split.json"
    if split_path.exists():
        train_ids, val_ids = _read_split(split_path, ds.ids)
    else:
        train_ids, val_ids = _split(ds.ids, cfg)
        if dist.main:
            atomic_io.write_json(split_path, {"train": train_ids, "val": val_ids})
    cache_root = Path(cache) if cache else Path(data) / ".cache" / "model"
    if dist.main:
        train_paths = build_cache(ds, cfg, cache_root, train_ids, progress)
        val_paths = build_cache(ds, cfg, cache_root, val_ids, progress)
    dist.barrier()
    if not dist.main:
        train_paths = build_cache(ds, cfg, cache_root, train_ids, False)
        val_paths = build_cache(ds, cfg, cache_root, val_ids, False)
    mem = cfg.data.memory_cache
    summary: dict[str, Any] = {"run": str(out), "train": len(train_ids), "val": len(val_ids)}
    torch.manual_seed(cfg.seed)  # initial weights depend on the seed only, whatever ran before
    models = build_models(cfg)
    trained: dict[str, nn.Module] = {}

    if cfg.uses_order and stage in ("order", "both"):
        summary["order"] = train_stage(
            "order",
            models["order"],
            cfg,
            AssemblyDataset(train_paths, mem),
            AssemblyDataset(val_paths, mem),
            out,
            dev,
            dist,
            progress,
            stop_after_epochs,
        )
    order_done = _epochs_done(out, "order") >= cfg.order_train.epochs
    if cfg.uses_order and (out / "order" / "state.pt").exists():
        read_state(out / "order" / "state.pt", models["order"])
        models["order"].to(dev)
        trained["order"] = models["order"]
    if dist.main and trained:
        save_checkpoint(out / "model.safetensors", cfg, trained)

    needs_order = cfg.pose_train.order_source == "predicted"
    if stage == "both" and needs_order and not order_done:
        stage = "order"  # interrupted before the order model was finished: resume it first
    if stage in ("pose", "both"):
        override = None
        if needs_order:
            if not order_done:
                raise UserError(
                    "pose stage with order_source 'predicted' needs the order stage first "
                    "(--stage order or both)",
                    out,
                )
            steps_path = out / "order" / "predicted_steps.json"
            saved = _read_steps(steps_path)
            if saved is not None:
                override = saved
            else:
                raw = predicted_steps_for(
                    trained["order"],
                    [AssemblyDataset(train_paths, False), AssemblyDataset(val_paths, False)],
                    cfg,
                    dev,
                    progress,
                )
                if dist.main:
                    atomic_io.write_json(steps_path, raw, indent=None)
                override = {k: np.asarray(v) for k, v in raw.items()}
        summary["pose"] = train_stage(
            "pose",
            models["pose"],
            cfg,
            AssemblyDataset(train_paths, mem, override),
            AssemblyDataset(val_paths, mem, override),
            out,
            dev,
            dist,
            progress,
            stop_after_epochs,
        )
    if (out / "pose" / "state.pt").exists():
        read_state(out / "pose" / "state.pt", models["pose"])
        trained["pose"] = models["pose"]
    if dist.main and trained:
        save_checkpoint(out / "model.safetensors", cfg, trained)
        summary["checkpoint"] = str(out / "model.safetensors")
    dist.barrier()
    return summary
