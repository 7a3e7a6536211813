"""Benchmark Manual-PA training and inference steps on synthetic batches (prints figures).

    python scripts/bench_model.py --config cpu --batch 16 --parts 10 --steps 5

Reports parameter counts, checkpoint size, seconds per training step of each stage and
milliseconds per assembly at inference, so a training run can be sized before it starts.
"""

from __future__ import annotations

import argparse
import io
import time

import numpy as np
import torch

from model.checkpoint import build_models
from model.config import RunConfig, load_config
from model.data import Batch, collate
from model.pose import count_parameters
from model.stages import STAGES, Stage
from model.steps import step_function


def synthetic_batch(n_manuals: int, n_parts: int, cfg: RunConfig, seed: int = 0) -> Batch:
    """Random manuals of ``n_parts`` parts (1000 points each) and line-like sparse images."""
    rng = np.random.default_rng(seed)
    size = cfg.model.image_size
    samples = []
    for k in range(n_manuals):
        q = rng.normal(size=(n_parts, 4))
        samples.append(
            {
                "id": np.array(f"b{k}"),
                "category": np.array("bench"),
                "points": (rng.normal(size=(n_parts, 1000, 3)) * 0.1).astype(np.float32),
                "poses": np.concatenate(
                    [rng.normal(size=(n_parts, 3)) * 0.2, q / np.linalg.norm(q, axis=1)[:, None]], axis=1
                ).astype(np.float32),
                "group_ids": rng.integers(0, max(1, n_parts // 2), n_parts),
                "order": rng.permutation(n_parts),
                "part_steps": rng.permutation(n_parts),
                "images": ((rng.random((n_parts, size, size)) > 0.97) * 255).astype(np.uint8),
            }
        )
    return collate(samples)


def _time(fn, repeat: int) -> float:
    fn()  # warm-up (allocations, kernel selection)
    t = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - t) / repeat


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="cpu")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--parts", type=int, default=10, help="parts (and steps) per assembly")
    ap.add_argument("--steps", type=int, default=3, help="timed repetitions")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    cfg = load_config(args.config, args.overrides)
    torch.manual_seed(0)
    models = build_models(cfg, pretrained=cfg.model.image_encoder == "conv")
    batch = synthetic_batch(args.batch, args.parts, cfg)
    print(
        f"config {cfg.name}: D={cfg.model.dim}, {cfg.model.layers} layers, {cfg.model.heads} heads, "
        f"image {cfg.model.image_size}px, torch threads {torch.get_num_threads()}"
    )
    total_bytes = 0
    for name, model in models.items():
        n = count_parameters(model)
        buf = io.BytesIO()
        torch.save(model.state_dict(), buf)
        total_bytes += buf.tell()
        print(f"  {name} model: {n / 1e6:.2f} M trainable parameters")
    print(f"  checkpoint size about {total_bytes / 2**20:.1f} MiB")
    gen = torch.Generator().manual_seed(0)
    for name in STAGES:
        if name not in models:
            continue
        step = step_function(name)
        model = models[name].train()
        opt = torch.optim.AdamW(model.parameters(), lr=1e-4)

        def train_step(model=model, step=step, opt=opt) -> None:
            out = step(model, batch, cfg, gen)
            opt.zero_grad()
            out["loss"].backward()
            opt.step()

        sec = _time(train_step, args.steps)
        print(
            f"  {name} training step (batch {args.batch} x {args.parts} parts): {sec:.3f} s "
            f"= {sec / args.batch * 1e3:.1f} ms per assembly"
        )
    pose = models[Stage.POSE].eval()
    one = synthetic_batch(1, args.parts, cfg, seed=1)
    with torch.no_grad():
        sec = _time(
            lambda: pose(
                one.points, one.part_mask, one.float_images(), one.step_mask, one.gt_steps, one.instance
            ),
            args.steps,
        )
    print(f"  pose inference, 1 assembly of {args.parts} parts (1000 points each): {sec * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
