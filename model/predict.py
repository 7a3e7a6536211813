"""Inference: predicted orders and poses for a dataset, as the project's predictions file.

:func:`predict_assemblies` returns them as :class:`~assembly_sim.predictions_file.Prediction`
objects (poses in the dataset's part order, world frame, unit quaternions with ``w >= 0``; no
``order`` with ``--order none``); :func:`predict_dataset` writes them with the file's one writer,
:func:`assembly_sim.predictions_file.write_predictions`.

Order modes: ``predicted`` (the order model's Hungarian assignment feeds the positional
encodings; the output order is the parts sorted by assigned step; the assignment is then
checked against the manual's drawings, :mod:`model.drawn_order`, and made again), ``gt`` (the manual's own
steps: the upper bound) and ``none`` (a model trained without positional guidance).

With a manual to guide it (every step conditioning, and an order), each predicted pose is then
fitted to the manual's step drawings (:func:`assembly_sim.manual.image_fit.fit_to_manual`: a part
given a square turn or a tilt, or slid in the image plane, onto the lines its step adds);
``image_fit=None`` turns that off.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from assembly_sim import pose as P
from assembly_sim.errors import UserError
from assembly_sim.manual.image_fit import DEFAULT_IMAGE_FIT, ImageFitConfig, fit_to_manual
from assembly_sim.manual.step_match import DEFAULT_STEP_MATCH, StepMatchConfig
from assembly_sim.predictions_file import Prediction, write_predictions
from model.config import RunConfig
from model.data import Batch, collate, encoder_points, make_sample, manual_folder_name, render_hint
from model.drawn_order import drawn_penalty
from model.order import OrderModel, order_from_steps, predict_steps
from model.stages import Stage

ORDER_MODES = ("predicted", "gt", "none")


def default_order_mode(cfg: RunConfig) -> str:
    """The natural order mode for a checkpoint's config."""
    if not cfg.model.use_pe or cfg.model.conditioning == "final":
        return "none"
    return "predicted" if cfg.uses_order else "gt"


def check_modes(
    cfg: RunConfig, models: dict[Stage, nn.Module], order: str, conditioning: str, source: str
) -> None:
    """Raise :class:`UserError` when the requested modes do not fit the checkpoint."""
    if order not in ORDER_MODES:
        raise UserError(f"--order must be one of {', '.join(ORDER_MODES)}, got {order!r}")
    if Stage.POSE not in models:
        raise UserError("checkpoint holds no pose model (train the pose stage first)", source)
    if conditioning != cfg.model.conditioning:
        raise UserError(
            f"checkpoint was trained with --conditioning {cfg.model.conditioning}, not {conditioning}", source
        )
    uses_pe = cfg.model.use_pe and cfg.model.conditioning == "manual"
    if order == "none" and uses_pe:
        raise UserError("checkpoint was trained with order guidance; use --order predicted or gt", source)
    if order != "none" and not uses_pe:
        raise UserError("checkpoint was trained without order guidance; use --order none", source)
    if order == "predicted" and Stage.ORDER not in models:
        raise UserError("checkpoint holds no order model; use --order gt", source)


@torch.no_grad()
def predicted_steps(cfg: RunConfig, models: dict[Stage, nn.Module], batch: Batch,
                    penalty: list[np.ndarray | None] | None = None) -> list[np.ndarray]:
    """The order model's step of every part, per manual of ``batch`` (``(N_b,)`` arrays).

    ``penalty``: per manual, None or ``(N_b, S_b)`` taken off the order model's similarities
    before its matching (:mod:`model.drawn_order`).
    """
    return _steps(cfg, models, batch, encoder_points(batch.points, cfg), batch.float_images(), penalty)


def _steps(cfg: RunConfig, models: dict[Stage, nn.Module], batch: Batch, points: torch.Tensor,
           images: torch.Tensor, penalty: list[np.ndarray | None] | None) -> list[np.ndarray]:
    """:func:`predicted_steps` from the batch's points and images as the networks take them."""
    order_model: OrderModel = models[Stage.ORDER]
    return predict_steps(order_model, points, batch.part_mask, batch.group_ids, images, batch.step_mask,
                         cfg.model.sinkhorn_iters, batch.extents, penalty)


@torch.no_grad()
def infer_batch(
    cfg: RunConfig,
    models: dict[Stage, nn.Module],
    batch: Batch,
    order: str,
    penalty: list[np.ndarray | None] | None = None,
) -> tuple[list[np.ndarray] | None, torch.Tensor]:
    """Steps (per manual; None for ``order="none"``) and poses ``(B, N, 7)`` of a batch.

    ``penalty``: as for :func:`predicted_steps` (``order="predicted"``).
    """
    points, images = encoder_points(batch.points, cfg), batch.float_images()
    steps_list = None
    input_steps = batch.gt_steps
    if order == "predicted":
        steps_list = _steps(cfg, models, batch, points, images, penalty)
        input_steps = torch.full_like(batch.gt_steps, -1)
        for b, s in enumerate(steps_list):
            input_steps[b, : len(s)] = torch.as_tensor(s, device=input_steps.device)
    elif order == "gt":
        steps_list = [batch.gt_steps[b, :n].cpu().numpy() for b, n in enumerate(batch.n_parts)]
    poses = models[Stage.POSE](points, batch.part_mask, images, batch.step_mask, input_steps, batch.instance)
    return steps_list, poses


def unit_poses(poses: np.ndarray) -> np.ndarray:
    """``(N, 7)`` float64 poses with unit, w >= 0 quaternions (what the file holds)."""
    poses = np.asarray(poses, dtype=np.float64)
    return np.concatenate([poses[:, :3], P.normalize_quat(poses[:, 3:])], axis=1)


def describe(summary: dict[str, Any]) -> str:
    """Two lines on what :func:`predict_assemblies` did (its summary)."""
    s = summary
    order_fit = f"{s['order_fit_reordered']} parts given another step" if s["order_fit"] else "off"
    image_fit = f"{s['image_fit_moved']} parts moved" if s["image_fit"] else "off"
    return (f"{s['assemblies']} assemblies, order {s['order']}, conditioning {s['conditioning']}, "
            f"{s['device']}; order fit: {order_fit}; image fit: {image_fit})\n"
            f"latency per assembly: mean {s['latency_ms_mean']:.1f} ms, median "
            f"{s['latency_ms_median']:.1f} ms, max {s['latency_ms_max']:.1f} ms (model only; reading "
            f"inputs {s['input_ms_mean']:.1f} ms, order fit {s['order_fit_ms_mean']:.0f} ms, image fit "
            f"{s['image_fit_ms_mean']:.0f} ms")


def predict_dataset(
    data: str | Path,
    checkpoint: str | Path,
    out: str | Path,
    order: str | None = None,
    conditioning: str | None = None,
    device: str | None = None,
    progress: bool = True,
    threads: int | None = None,
    image_fit: ImageFitConfig | None = DEFAULT_IMAGE_FIT,
    order_fit: StepMatchConfig | None = DEFAULT_STEP_MATCH,
) -> dict[str, Any]:
    """Predict every assembly of the dataset at ``data`` and write the predictions file ``out``.

    Returns the summary of :func:`predict_assemblies`.
    """
    predictions, summary = predict_assemblies(
        data, checkpoint, order, conditioning, device, progress, threads, image_fit, order_fit
    )
    write_predictions(out, predictions)
    return summary


def predict_assemblies(
    data: str | Path,
    checkpoint: str | Path,
    order: str | None = None,
    conditioning: str | None = None,
    device: str | None = None,
    progress: bool = True,
    threads: int | None = None,
    image_fit: ImageFitConfig | None = DEFAULT_IMAGE_FIT,
    order_fit: StepMatchConfig | None = DEFAULT_STEP_MATCH,
) -> tuple[dict[str, Prediction], dict[str, Any]]:
    """Predict every assembly of the dataset at ``data``.

    ``image_fit``: the settings of the fit to the manual's drawings (None: no fit; it only runs
    with every step's image and an order). ``order_fit``: the settings of the check of the
    predicted order against the drawings (:mod:`model.drawn_order`; None, a weight of 0, an
    order other than ``predicted`` or a multi-part order model: none). Returns the predictions
    by assembly id and a summary: counts, latency per assembly in milliseconds (model only:
    order model, Hungarian matching and pose model; reading the inputs, the order fit and the
    image fit are timed apart), the parts the image fit moved and those the order fit gave
    another step.
    """
    from assembly_sim.datasets.opener import load_dataset
    from assembly_sim.manual import Manual
    from assembly_sim.manual.manual import MANUAL_JSON
    from model.checkpoint import load_models

    if threads:
        torch.set_num_threads(threads)
    dev = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
    cfg, models = load_models(checkpoint, dev)
    order = order or default_order_mode(cfg)
    conditioning = conditioning or cfg.model.conditioning
    check_modes(cfg, models, order, conditioning, str(checkpoint))
    if conditioning != "manual" or order == "none":
        image_fit = None  # the fit reads every step's drawing and the step of each part
    if (conditioning != "manual" or order != "predicted" or order_fit is None or order_fit.weight == 0
            or models[Stage.ORDER].multi_part):
        order_fit = None
    ds = load_dataset(data, max_parts=max(cfg.model.max_parts, 64))
    if len(ds) == 0:
        raise UserError("dataset has no assemblies", data)
    sub = manual_folder_name(cfg)
    for entry in ds.entries:
        n = int(entry.get("n_parts", 0) or 0)
        if n > cfg.model.max_parts:
            raise UserError(
                f"assembly {entry['id']} has {n} parts, more than the model's maximum {cfg.model.max_parts}",
                data,
            )
    predictions: dict[str, Prediction] = {}
    latencies, io_times, fit_times, order_times, moved, reordered = [], [], [], [], 0, 0
    bar = tqdm(ds.ids, desc="predict", unit="asm", disable=not progress)
    for assembly_id in bar:
        t0 = time.perf_counter()
        folder = ds.assembly_dir(assembly_id) / sub
        if not (folder / MANUAL_JSON).exists():
            raise UserError(f"no rendered manual ({sub}/); run '{render_hint(cfg)}' first", folder.parent)
        asm = ds.get(assembly_id)
        manual = Manual.load(folder)
        sample = make_sample(asm, manual, cfg, folder)
        batch = collate([sample]).to(dev)
        t1 = time.perf_counter()
        steps, poses = infer_batch(cfg, models, batch, order)
        if dev.type == "cuda":
            torch.cuda.synchronize()
        t2 = time.perf_counter()
        io_times.append(t1 - t0)
        latencies.append(t2 - t1)
        if order_fit is not None:
            penalty = drawn_penalty(cfg, models, batch, asm, manual, steps[0], order_fit,
                                    lambda pen, b=batch: predicted_steps(cfg, models, b, [pen])[0])
            matched = steps[0]
            steps, poses = infer_batch(cfg, models, batch, order, [penalty])
            reordered += int((steps[0] != matched).sum())
            t2 = time.perf_counter()
            order_times.append(t2 - t1 - latencies[-1])
        posed = unit_poses(poses[0, : asm.n_parts].cpu().numpy())
        if image_fit is not None:
            fit = fit_to_manual(asm, manual, posed, steps[0], image_fit)
            posed, moved = fit.poses, moved + int(fit.moved.sum())
            fit_times.append(time.perf_counter() - t2)
        predictions[asm.id] = Prediction(posed, None if steps is None else order_from_steps(steps[0]))
        bar.set_postfix(ms=f"{1e3 * latencies[-1]:.0f}")
    lat = np.asarray(latencies) * 1e3
    return predictions, {
        "assemblies": len(predictions),
        "order": order,
        "conditioning": conditioning,
        "device": str(dev),
        "latency_ms_mean": float(lat.mean()),
        "latency_ms_median": float(np.median(lat)),
        "latency_ms_max": float(lat.max()),
        "input_ms_mean": float(np.mean(io_times) * 1e3),
        "image_fit": image_fit is not None,
        "image_fit_ms_mean": float(np.mean(fit_times) * 1e3) if fit_times else 0.0,
        "image_fit_moved": moved,
        "order_fit": order_fit is not None,
        "order_fit_ms_mean": float(np.mean(order_times) * 1e3) if order_times else 0.0,
        "order_fit_reordered": reordered,
    }
