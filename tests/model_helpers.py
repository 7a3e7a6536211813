"""Helpers for the model tests: tiny configs, synthetic batches and a small on-disk dataset."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from assembly_sim.commands.render import render_dataset
from assembly_sim.datasets import folder
from model.config import RunConfig, load_config
from model.data import Batch, collate
from tests.common import box_stack, box_table


def tiny_config(**model: object) -> RunConfig:
    """The shipped ``tiny`` config with model fields replaced."""
    cfg = load_config("tiny")
    for k, v in model.items():
        setattr(cfg.model, k, v)
    return cfg


def synthetic_samples(part_counts: list[int], cfg: RunConfig, seed: int = 0, points: int = 64) -> list[dict]:
    """Random samples (parts, poses, groups, one step per part, random images) of the given sizes."""
    rng = np.random.default_rng(seed)
    size = cfg.model.image_size
    out = []
    for k, n in enumerate(part_counts):
        groups = rng.integers(0, max(1, n // 2), size=n)
        _, group_ids = np.unique(groups, return_inverse=True)
        quat = rng.normal(size=(n, 4))
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        out.append(
            {
                "id": np.array(f"syn{k}"),
                "category": np.array("synthetic"),
                "points": (rng.normal(size=(n, points, 3)) * 0.1).astype(np.float32),
                "poses": np.concatenate([rng.normal(size=(n, 3)) * 0.2, quat], axis=1).astype(np.float32),
                "group_ids": group_ids.astype(np.int64),
                "order": rng.permutation(n).astype(np.int64),
                "part_steps": rng.permutation(n).astype(np.int64),
                "images": (rng.random((n, size, size)) > 0.95).astype(np.uint8) * 255,
            }
        )
    return out


def synthetic_batch(part_counts: list[int], cfg: RunConfig, seed: int = 0) -> Batch:
    """A collated batch of :func:`synthetic_samples`."""
    return collate(synthetic_samples(part_counts, cfg, seed))


def write_box_dataset(root: Path, render: bool = True) -> Path:
    """A 10-assembly dataset of box tables and cube stacks, with single-view manuals."""
    asms = []
    for k in range(4):
        a = box_table(seed=k, leg="box" if k % 2 else "cylinder")
        a.id = f"table{k}"
        asms.append(a)
    for k, n in enumerate((2, 3, 4, 2, 3, 5)):
        a = box_stack(n)
        a.id = f"stack{k}"
        asms.append(a)
    entries = []
    for a in asms:
        folder.save_assembly(a, root / a.id)
        entries.append(folder.index_entry(a, a.id))
    folder.write_index(root, entries)
    if render:
        render_dataset(root, progress=False)
    return root


def state_equal(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    """Whether two state dicts hold the same keys and bit-identical tensors."""
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
