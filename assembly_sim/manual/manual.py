"""Instruction manuals: the step diagrams of an assembly, their differences and new-part masks.

A manual is drawn like the paper's (Blender Freestyle, one part removed per re-render): step ``k``
shows the parts of steps ``1..k`` in their assembled poses from a fixed camera that frames the
whole shape. Every part is rasterised once per view used, and each step is a depth composite of
its parts (see :mod:`assembly_sim.manual.lines`).

Stored layout of a saved manual (``Manual.save``)::

    step_00.png ...   step diagrams, 8-bit grey (255 = paper, 0 = line)
    diff_00.png ...   |I_k - I_{k-1}| (a blank page before step 1), 0 = unchanged
    masks.npz         masks (S, H, W) bool new-part pixels; part_masks (S, H, W) int16 visible part
    manual.json       steps, views, cameras, style; written last (its presence marks a complete manual)
"""

from __future__ import annotations

import io
import json
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from assembly_sim import atomic_io
from assembly_sim.assembly import Assembly
from assembly_sim.camera import N_VIEWS, Camera, view_camera
from assembly_sim.errors import UserError
from assembly_sim.manual.lines import (
    DEFAULT_STYLE,
    Compositor,
    LineStyle,
    PartLayer,
    downsample_any,
    downsample_ids,
    downsample_lines,
    part_layers,
    supersampled,
)
from assembly_sim.manual.render import image_size

FORMAT = "assembly-sim-manual"
VERSION = 1
MANUAL_JSON = "manual.json"


@dataclass
class Manual:
    """The step diagrams of one assembly.

    Attributes:
        images: ``(S, H, W)`` uint8 step diagrams; step ``k`` shows the parts of steps ``0..k``.
        diffs: ``(S, H, W)`` uint8 ``|I_k - I_{k-1}|`` with a blank (all-255) page before step 0.
        masks: ``(S, H, W)`` bool, pixels covered by the new part(s) of step ``k`` in image ``k``.
        part_masks: ``(S, H, W)`` int16, visible part index per pixel in image ``k`` (-1 = paper).
        step_parts: part indices added at each step.
        views: view index (0..8) of each step.
        cameras: camera of each step, at the output resolution.
        metadata: assembly id, options and line style, stored in ``manual.json``.
    """

    images: np.ndarray
    diffs: np.ndarray
    masks: np.ndarray
    part_masks: np.ndarray
    step_parts: list[list[int]]
    views: list[int]
    cameras: list[Camera]
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        """Number of steps S."""
        return len(self.step_parts)

    @property
    def order(self) -> list[int]:
        """Placement sequence of the parts (the steps flattened)."""
        return [i for step in self.step_parts for i in step]

    def save(self, folder: str | Path) -> Path:
        """Write the manual into ``folder`` atomically (``manual.json`` last)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        for k in range(self.n_steps):
            atomic_io.write_bytes(folder / f"step_{k:02d}.png", png_bytes(self.images[k]))
            atomic_io.write_bytes(folder / f"diff_{k:02d}.png", png_bytes(self.diffs[k]))
        atomic_io.save_npz(folder / "masks.npz", masks=self.masks, part_masks=self.part_masks)
        atomic_io.write_json(
            folder / MANUAL_JSON,
            {
                "format": FORMAT,
                "version": VERSION,
                "n_steps": self.n_steps,
                "height": int(self.images.shape[1]),
                "width": int(self.images.shape[2]),
                "step_parts": self.step_parts,
                "views": self.views,
                "cameras": [c.to_json() for c in self.cameras],
                "metadata": self.metadata,
            },
        )
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> Manual:
        """Read a manual written by :meth:`save`; missing or malformed files raise :class:`UserError`."""
        folder = Path(folder)
        path = folder / MANUAL_JSON
        try:
            meta = json.loads(path.read_text(encoding="utf-8"))
            n, h, w = int(meta["n_steps"]), int(meta["height"]), int(meta["width"])
            step_parts = [[int(i) for i in s] for s in meta["step_parts"]]
            views = [int(v) for v in meta["views"]]
            cameras = [camera_from_json(c) for c in meta["cameras"]]
        except FileNotFoundError:
            raise UserError("file not found", path) from None
        except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, ValueError) as err:
            raise UserError(f"malformed manual description ({err})", path) from None
        if meta.get("format") != FORMAT or n < 1 or not (len(step_parts) == len(views) == len(cameras) == n):
            raise UserError("not a manual description, or its step lists disagree", path)
        images = np.stack([_read_png(folder / f"step_{k:02d}.png", (h, w)) for k in range(n)])
        diffs = np.stack([_read_png(folder / f"diff_{k:02d}.png", (h, w)) for k in range(n)])
        mpath = folder / "masks.npz"
        try:
            with np.load(mpath, allow_pickle=False) as z:
                masks, part_masks = z["masks"].astype(bool), z["part_masks"].astype(np.int16)
        except FileNotFoundError:
            raise UserError("file not found", mpath) from None
        except (ValueError, OSError, KeyError, EOFError, zipfile.BadZipFile, zlib.error) as err:
            raise UserError(f"unreadable masks ({err})", mpath) from None
        if masks.shape != (n, h, w) or part_masks.shape != (n, h, w):
            raise UserError(f"masks have shape {masks.shape}, expected {(n, h, w)}", mpath)
        extra = dict(meta.get("metadata") or {})
        return cls(images, diffs, masks, part_masks, step_parts, views, cameras, extra)


def png_bytes(image: np.ndarray) -> bytes:
    """PNG encoding of a ``(H, W)`` grey or ``(H, W, 3)`` RGB uint8 image."""
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image)).save(buf, format="PNG", optimize=False)
    return buf.getvalue()


def _read_png(path: Path, shape: tuple[int, int]) -> np.ndarray:
    try:
        with Image.open(path) as im:
            arr = np.asarray(im.convert("L"))
    except FileNotFoundError:
        raise UserError("file not found", path) from None
    except (OSError, SyntaxError, ValueError, Image.DecompressionBombError) as err:
        raise UserError(f"unreadable PNG ({err})", path) from None
    if arr.shape != shape:
        raise UserError(f"image is {arr.shape}, expected {shape}", path)
    return arr


def camera_from_json(d: dict) -> Camera:
    """Rebuild a :class:`Camera` from :meth:`Camera.to_json` output."""
    return Camera(
        np.asarray(d["eye"], dtype=np.float64),
        np.asarray(d["target"], dtype=np.float64),
        np.asarray(d["up"], dtype=np.float64),
        float(d["fov_y_deg"]),
        int(d["width"]),
        int(d["height"]),
    )


def manual_steps(
    assembly: Assembly, order: list[int] | None = None, multi_part: bool = False
) -> list[list[int]]:
    """Part indices added at each step.

    Single-part: one part per step in ``order`` (default ``assembly.order``). Multi-part: one step
    per equivalence group, in the order the groups first appear in ``order``, all members together
    (members in their ``order`` sequence).
    """
    n = assembly.n_parts
    seq = list(assembly.order if order is None else order)
    try:
        seq = [int(i) for i in seq]
    except (TypeError, ValueError):
        raise ValueError(f"order must be a list of part indices, got {order!r}") from None
    if sorted(seq) != list(range(n)):
        raise ValueError(f"order must be a permutation of 0..{n - 1}, got {seq}")
    if not multi_part:
        return [[i] for i in seq]
    gid = assembly.group_ids
    steps: dict[int, list[int]] = {}
    for i in seq:
        steps.setdefault(int(gid[i]), []).append(i)
    return list(steps.values())


def manual_views(n_steps: int, views: str | list[int] = "single", seed: int = 0) -> list[int]:
    """The view of each step.

    ``"single"``: every step from view 0. ``"multi"``: each step from a view drawn uniformly from
    the cube views 1..8 with ``seed``, the last step from view 0 (as in the paper's supplement).
    An explicit list of view indices is checked and returned.
    """
    if isinstance(views, str):
        if views == "single":
            return [0] * n_steps
        if views == "multi":
            out = np.random.default_rng(seed).integers(1, N_VIEWS, size=n_steps).tolist()
            if n_steps:
                out[-1] = 0
            return [int(v) for v in out]
        raise ValueError(f"views must be 'single', 'multi' or a list of view indices, got {views!r}")
    out = [int(v) for v in views]
    if len(out) != n_steps:
        raise ValueError(f"{len(out)} views given for {n_steps} steps")
    for v in out:
        if not 0 <= v < N_VIEWS:
            raise ValueError(f"view index {v} out of range 0..{N_VIEWS - 1}")
    return out


def render_manual(
    assembly: Assembly,
    order: list[int] | None = None,
    size: int | tuple[int, int] = 224,
    views: str | list[int] = "single",
    multi_part: bool = False,
    seed: int = 0,
    style: LineStyle = DEFAULT_STYLE,
) -> Manual:
    """Draw the instruction manual of ``assembly`` in its ground-truth poses.

    Args:
        order: placement sequence (default ``assembly.order``).
        size: image size, an int (square) or ``(height, width)``.
        views: ``"single"`` (every step from view 0), ``"multi"`` (random cube views 1..8 chosen
            with ``seed``, the last step from view 0) or an explicit list of view indices.
        multi_part: one step per equivalence group instead of one per part.
        seed: seeds the view choice of ``"multi"`` (deterministic for a given seed).
        style: line drawing settings.
    """
    style.validate()
    height, width = image_size(size)
    assembly.validate()
    step_parts = manual_steps(assembly, order, multi_part)
    step_views = manual_views(len(step_parts), views, seed)
    s = int(style.supersample)
    world = [assembly.world_vertices(i) for i in range(assembly.n_parts)]
    pts = np.concatenate(world)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    cameras = {v: view_camera(v, lo, hi, width=width, height=height) for v in sorted(set(step_views))}
    fine = {v: supersampled(c, s) for v, c in cameras.items()}
    comps = {v: Compositor(c.height, c.width) for v, c in fine.items()}
    done = dict.fromkeys(cameras, 0)  # steps already composited into each view's buffers
    layers: dict[tuple[int, int], PartLayer] = {}

    n = len(step_parts)
    images = np.empty((n, height, width), dtype=np.uint8)
    masks = np.empty((n, height, width), dtype=bool)
    part_masks = np.empty((n, height, width), dtype=np.int16)
    last_step = {v: k for k, v in enumerate(step_views)}
    for k, v in enumerate(step_views):
        comp = comps[v]
        if done[v] == 0:
            # Rasterise, in one pass, every part this view will ever show.
            need = [i for j in range(last_step[v] + 1) for i in step_parts[j]]
            made = part_layers([world[i] for i in need], [assembly.parts[i].faces for i in need],
                               fine[v], style)
            layers.update({(v, i): layer for i, layer in zip(need, made, strict=True)})
        for j in range(done[v], k + 1):
            for i in step_parts[j]:
                comp.add(layers[(v, i)], i)
        done[v] = k + 1
        images[k] = downsample_lines(comp.line_mask(style), s)
        new = np.isin(comp.ids, np.asarray(step_parts[k], dtype=np.int16))
        masks[k] = downsample_any(new, s)
        part_masks[k] = downsample_ids(comp.ids, s)
    prev = np.concatenate([np.full((1, height, width), 255, np.uint8), images[:-1]])
    diffs = np.abs(images.astype(np.int16) - prev.astype(np.int16)).astype(np.uint8)
    metadata = {
        "assembly_id": assembly.id,
        "category": assembly.category,
        "views_mode": views if isinstance(views, str) else "explicit",
        "multi_part": bool(multi_part),
        "seed": int(seed),
        "style": {
            "supersample": s,
            "line_width": float(style.line_width),
            "crease_deg": float(style.crease_deg),
            "gap_px": float(style.gap_px),
        },
    }
    return Manual(images, diffs, masks, part_masks, step_parts, step_views,
                  [cameras[v] for v in step_views], metadata)
