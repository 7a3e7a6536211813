"""Model inputs: per-assembly cached arrays and padded batches with masks.

Reading an assembly and its rendered manual (PNG decoding, resizing) costs far more than a
training step needs, so every assembly is converted once into a small ``.npz``
(:func:`build_cache`) holding exactly what the network reads:

- ``points (N, P, 3)`` float32 canonical points, ``poses (N, 7)``, ``group_ids (N,)``,
  ``order (N,)`` (ground-truth placement sequence), ``part_steps (N,)`` (the manual step each part
  is added in);
- ``images (S, h, w)`` uint8 step images at the model's resolution, lines bright on black:
  difference images (``step_input="diff"``), the diagrams themselves (``"pair"``, multi-view) or
  only the final diagram (``conditioning="final"``). Downscaling is a max-pool, which keeps
  one-pixel lines visible.

The cache file is keyed by the settings it depends on and by checksums of the assembly's and the
manual's description files, so a re-rendered manual or a different image size is rebuilt,
never silently reused. :func:`collate` pads a list of samples into a :class:`Batch`
(padding at the end; masks are True for real parts and steps).
"""

from __future__ import annotations

import json
import zipfile
import zlib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from assembly_sim import atomic_io
from assembly_sim.errors import UserError
from model.config import RunConfig

CACHE_VERSION = 1


def manual_folder_name(cfg: RunConfig) -> str:
    """The manual subfolder (inside each assembly folder) this config reads."""
    from assembly_sim.manual.writing import manual_subfolder

    return manual_subfolder(cfg.data.views, cfg.model.multi_part)


def render_hint(cfg: RunConfig) -> str:
    """The command that renders the manuals this config needs."""
    opts = " --views multi" if cfg.data.views == "multi" else ""
    opts += " --multi-part" if cfg.model.multi_part else ""
    return f"assembly-sim render DATASET{opts}"


def resize_max(images: np.ndarray, size: int) -> np.ndarray:
    """``(S, H, W)`` uint8 -> ``(S, size, size)`` uint8 by adaptive max-pooling (nearest if enlarging)."""
    t = torch.from_numpy(np.ascontiguousarray(images)).float()[:, None]
    if t.shape[-1] == size and t.shape[-2] == size:
        return np.ascontiguousarray(images)
    if t.shape[-1] >= size and t.shape[-2] >= size:
        t = F.adaptive_max_pool2d(t, size)
    else:
        t = F.interpolate(t, size=(size, size), mode="nearest")
    return t[:, 0].round().clamp(0, 255).to(torch.uint8).numpy()


def step_images(manual: Any, cfg: RunConfig) -> np.ndarray:
    """The ``(S, h, w)`` uint8 images the model sees for ``manual`` (lines bright on black)."""
    m = cfg.model
    if m.conditioning == "final":
        imgs = 255 - manual.images[-1:]
    elif m.step_input == "pair":
        imgs = 255 - manual.images
    else:
        imgs = manual.diffs
    return resize_max(imgs, m.image_size)


def part_steps_from(step_parts: list[list[int]], n_parts: int) -> np.ndarray:
    """``(N,)`` step index of every part from a manual's ``step_parts``."""
    steps = np.full(n_parts, -1, dtype=np.int64)
    for s, members in enumerate(step_parts):
        steps[np.asarray(members, dtype=np.int64)] = s
    if (steps < 0).any():
        raise ValueError(f"manual leaves parts {np.flatnonzero(steps < 0).tolist()} out of every step")
    return steps


def make_sample(assembly: Any, manual: Any, cfg: RunConfig, source: str | Path = "") -> dict[str, np.ndarray]:
    """The arrays of one assembly (see the module docstring), checked against ``cfg``.

    Raises :class:`UserError` when the manual does not fit the config (multi-part steps expected
    or not, a different part count, more parts than the model handles).
    """
    n = assembly.n_parts
    if n > cfg.model.max_parts:
        raise UserError(
            f"{assembly.id} has {n} parts, more than the model's maximum of {cfg.model.max_parts}",
            source or None,
        )
    if bool(manual.metadata.get("multi_part", False)) != cfg.model.multi_part:
        want = "multi-part" if cfg.model.multi_part else "single-part"
        raise UserError(
            f"manual of {assembly.id} is not a {want} manual; render it with '{render_hint(cfg)}'",
            source or None,
        )
    try:
        steps = part_steps_from(manual.step_parts, n)
    except (ValueError, IndexError) as err:
        raise UserError(f"manual does not match assembly {assembly.id} ({err})", source or None) from None
    return {
        "id": np.array(str(assembly.id)),
        "category": np.array(str(assembly.category)),
        "points": assembly.canonical_points().astype(np.float32),
        "poses": np.asarray(assembly.poses, dtype=np.float32),
        "group_ids": assembly.group_ids.astype(np.int64),
        "order": np.asarray(assembly.order, dtype=np.int64),
        "part_steps": steps,
        "images": step_images(manual, cfg),
    }


def _cache_settings(cfg: RunConfig) -> dict[str, Any]:
    m = cfg.model
    return {
        "version": CACHE_VERSION,
        "image_size": m.image_size,
        "conditioning": m.conditioning,
        "step_input": m.step_input if m.conditioning == "manual" else "final",
        "manual": manual_folder_name(cfg),
    }


def cache_subdir(cfg: RunConfig) -> str:
    """Folder name (inside the cache root) for samples prepared with these settings."""
    s = _cache_settings(cfg)
    return f"{s['manual']}_{s['step_input']}_{s['image_size']}_v{s['version']}"


def _crc(path: Path) -> int:
    try:
        return zlib.crc32(path.read_bytes())
    except FileNotFoundError:
        return -1


def build_cache(
    dataset: Any,
    cfg: RunConfig,
    cache_root: str | Path,
    ids: list[str] | None = None,
    progress: bool = True,
) -> list[Path]:
    """Prepare (or reuse) the cached sample of every assembly; returns their paths in ``ids`` order.

    A dataset whose assemblies lack the manual this config reads raises :class:`UserError`
    naming the render command.
    """
    from assembly_sim.datasets.folder import ASSEMBLY_JSON
    from assembly_sim.manual import Manual
    from assembly_sim.manual.manual import MANUAL_JSON

    ids = list(dataset.ids if ids is None else ids)
    sub = manual_folder_name(cfg)
    out_dir = Path(cache_root) / cache_subdir(cfg)
    settings = json.dumps(_cache_settings(cfg), sort_keys=True)
    paths = []
    for assembly_id in tqdm(ids, desc="prepare inputs", unit="asm", disable=not progress, leave=False):
        folder = dataset.assembly_dir(assembly_id)
        manual_dir = folder / sub
        if not (manual_dir / MANUAL_JSON).exists():
            raise UserError(f"no rendered manual ({sub}/); run '{render_hint(cfg)}' first", folder)
        key = f"{settings}|{_crc(folder / ASSEMBLY_JSON)}|{_crc(manual_dir / MANUAL_JSON)}"
        path = out_dir / f"{assembly_id}.npz"
        if not _cache_valid(path, key):
            sample = make_sample(dataset.get(assembly_id), Manual.load(manual_dir), cfg, manual_dir)
            atomic_io.save_npz(path, key=np.array(key), **sample)
        paths.append(path)
    return paths


def _cache_valid(path: Path, key: str) -> bool:
    if not path.exists():
        return False
    try:
        with np.load(path, allow_pickle=False) as z:
            return str(z["key"]) == key
    except (OSError, ValueError, KeyError, EOFError, zlib.error, zipfile.BadZipFile):
        return False  # damaged or from an older version: rebuild


def load_sample(path: str | Path) -> dict[str, np.ndarray]:
    """Read one cached sample (no pickle)."""
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files if k != "key"}


class AssemblyDataset(torch.utils.data.Dataset):
    """Cached samples, optionally with each part's step replaced (e.g. by predicted steps).

    Args:
        paths: cached ``.npz`` files from :func:`build_cache`.
        memory_cache: keep samples in memory after the first read.
        step_override: ``{assembly id: (N,) steps}`` used instead of the manual's steps as the
            parts' positional guidance (the ground-truth steps stay in ``gt_steps``).
    """

    def __init__(
        self,
        paths: list[Path],
        memory_cache: bool = True,
        step_override: dict[str, np.ndarray] | None = None,
    ) -> None:
        self.paths = list(paths)
        self.memory_cache = memory_cache
        self.step_override = step_override
        self._memo: dict[int, dict[str, np.ndarray]] = {}

    def __len__(self) -> int:
        return len(self.paths)

    def __getitem__(self, i: int) -> dict[str, np.ndarray]:
        sample = self._memo.get(i)
        if sample is None:
            sample = load_sample(self.paths[i])
            if self.memory_cache:
                self._memo[i] = sample
        if self.step_override is not None:
            sid = str(sample["id"])
            if sid in self.step_override:
                sample = {**sample, "input_steps": np.asarray(self.step_override[sid], dtype=np.int64)}
        return sample


@dataclass
class Batch:
    """Padded tensors of a mini-batch (padding at the end; masks True where real).

    Attributes:
        points: ``(B, N, P, 3)``; poses ``(B, N, 7)``; part_mask ``(B, N)``;
        group_ids, instance: ``(B, N)`` group of each part, index inside its group (-1/0 pad);
        gt_steps: ``(B, N)`` ground-truth step of each part (-1 pad);
        input_steps: ``(B, N)`` the steps fed to positional encodings (ground truth unless
            overridden, e.g. by the order model's prediction);
        images: ``(B, S, 1, h, w)`` uint8; step_mask ``(B, S)``;
        ids, categories: per manual.
    """

    points: torch.Tensor
    poses: torch.Tensor
    part_mask: torch.Tensor
    group_ids: torch.Tensor
    instance: torch.Tensor
    gt_steps: torch.Tensor
    input_steps: torch.Tensor
    images: torch.Tensor
    step_mask: torch.Tensor
    ids: list[str]
    categories: list[str]

    def to(self, device: torch.device | str) -> Batch:
        """The batch with every tensor on ``device``."""
        moved = {
            f.name: (
                getattr(self, f.name).to(device, non_blocking=True)
                if isinstance(getattr(self, f.name), torch.Tensor)
                else getattr(self, f.name)
            )
            for f in fields(self)
        }
        return Batch(**moved)

    def float_images(self) -> torch.Tensor:
        """``images`` as float32 in [0, 1]."""
        return self.images.float() / 255.0

    @property
    def extents(self) -> torch.Tensor:
        """``(B, N, 3)`` canonical box extents of each part over all its points (0 for padding)."""
        return self.points.amax(dim=2) - self.points.amin(dim=2)

    @property
    def n_parts(self) -> list[int]:
        """Real part count of each manual."""
        return self.part_mask.sum(1).tolist()


def instance_indices(group_ids: np.ndarray) -> np.ndarray:
    """``(N,)`` index of each part among the members of its group (in part-index order)."""
    out = np.zeros(len(group_ids), dtype=np.int64)
    seen: dict[int, int] = {}
    for i, g in enumerate(group_ids.tolist()):
        out[i] = seen.get(g, 0)
        seen[g] = out[i] + 1
    return out


def collate(samples: list[dict[str, np.ndarray]]) -> Batch:
    """Pad samples with different part and step counts into one :class:`Batch`."""
    b = len(samples)
    n = max(len(s["poses"]) for s in samples)
    s_max = max(len(s["images"]) for s in samples)
    p = samples[0]["points"].shape[1]
    h, w = samples[0]["images"].shape[1:]
    points = np.zeros((b, n, p, 3), np.float32)
    poses = np.zeros((b, n, 7), np.float32)
    poses[..., 3] = 1.0
    part_mask = np.zeros((b, n), bool)
    group_ids = np.full((b, n), -1, np.int64)
    instance = np.zeros((b, n), np.int64)
    gt_steps = np.full((b, n), -1, np.int64)
    input_steps = np.full((b, n), -1, np.int64)
    images = np.zeros((b, s_max, 1, h, w), np.uint8)
    step_mask = np.zeros((b, s_max), bool)
    for i, s in enumerate(samples):
        k, m = len(s["poses"]), len(s["images"])
        if s["points"].shape[1] != p or s["images"].shape[1:] != (h, w):
            raise ValueError("samples in one batch must share point count and image size")
        points[i, :k] = s["points"]
        poses[i, :k] = s["poses"]
        part_mask[i, :k] = True
        group_ids[i, :k] = s["group_ids"]
        instance[i, :k] = instance_indices(s["group_ids"])
        gt_steps[i, :k] = s["part_steps"]
        input_steps[i, :k] = s.get("input_steps", s["part_steps"])
        images[i, :m, 0] = s["images"]
        step_mask[i, :m] = True
    return Batch(
        points=torch.from_numpy(points),
        poses=torch.from_numpy(poses),
        part_mask=torch.from_numpy(part_mask),
        group_ids=torch.from_numpy(group_ids),
        instance=torch.from_numpy(instance),
        gt_steps=torch.from_numpy(gt_steps),
        input_steps=torch.from_numpy(input_steps),
        images=torch.from_numpy(images),
        step_mask=torch.from_numpy(step_mask),
        ids=[str(s["id"]) for s in samples],
        categories=[str(s["category"]) for s in samples],
    )


def subsample_points(
    points: torch.Tensor, count: int, generator: torch.Generator | None = None
) -> torch.Tensor:
    """A random subset of ``count`` points per part: ``(B, N, P, 3)`` -> ``(B, N, count, 3)``.

    Each part gets its own random subset (drawn on the CPU from ``generator`` so runs are
    reproducible whatever the device).
    """
    b, n, p, _ = points.shape
    if count >= p:
        return points
    idx = torch.rand(b, n, p, generator=generator).argsort(dim=-1)[..., :count].to(points.device)
    return torch.gather(points, 2, idx[..., None].expand(b, n, count, 3))


def encoder_points(points: torch.Tensor, cfg: RunConfig) -> torch.Tensor:
    """The points the encoders see at inference: the first ``data.encoder_points`` of each part.

    ``(B, N, P, 3)`` -> ``(B, N, min(P, encoder_points), 3)``; stored points are in farthest-point
    order, so the prefix covers each part evenly.
    """
    return points[:, :, : cfg.data.encoder_points]
