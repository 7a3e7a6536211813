"""Watching an agent assemble: episodes as annotated animated GIFs (Pillow)."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from assembly_sim import atomic_io

CAPTION_HEIGHT = 22


def caption(frame: np.ndarray, text: str) -> np.ndarray:
    """``frame`` (H, W, 3) uint8 with a white strip above it carrying ``text``."""
    h, w = frame.shape[:2]
    img = Image.new("RGB", (w, h + CAPTION_HEIGHT), "white")
    img.paste(Image.fromarray(np.ascontiguousarray(frame)), (0, CAPTION_HEIGHT))
    draw = ImageDraw.Draw(img)
    draw.text((6, 4), text, fill=(20, 20, 20), font=ImageFont.load_default(14))
    return np.asarray(img)


def step_captions(infos: Sequence[dict[str, Any]], n_parts: int) -> list[str]:
    """One caption per frame of an episode (the reset frame, then each step)."""
    texts = [f"0/{n_parts} placed"]
    for info in infos:
        text = f"{info['placed_count']}/{n_parts}  part {info['part']}  CD {info['part_cd']:.4f}"
        text += "  ok" if info["correct"] else "  wrong"
        if info.get("interpenetrating_parts"):
            text += f"  overlaps {len(info['interpenetrating_parts'])}"
        if info.get("new_unstable"):
            text += "  unstable"
        if "episode" in info:
            text += f"  | PA {info['episode']['pa']:.2f}"
        texts.append(text)
    return texts


def write_gif(frames: Sequence[np.ndarray], path: str | Path, fps: float = 2.0, hold_last: int = 3) -> Path:
    """Write ``frames`` ((H, W, 3) uint8 each) as a looping animated GIF, atomically.

    ``hold_last`` repeats the final frame so the finished assembly stays on screen a moment.
    """
    if not frames:
        raise ValueError("no frames to write")
    images = [Image.fromarray(np.ascontiguousarray(f)) for f in frames]
    images += [images[-1]] * hold_last
    buf = io.BytesIO()
    images[0].save(
        buf,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=int(1000 / fps),
        loop=0,
        optimize=False,
    )
    return atomic_io.write_bytes(path, buf.getvalue())


def episode_gif(result: dict[str, Any], path: str | Path, fps: float = 2.0) -> Path:
    """GIF of a :func:`envs.agents.run_episode` result recorded with ``record=True``, captioned per step."""
    frames = result["frames"]
    if not frames or frames[0] is None:
        raise ValueError("the episode was not recorded: run it with record=True and render_mode='rgb_array'")
    n = int(result["summary"].get("n_parts", result["steps"]))
    texts = step_captions(result["infos"], n)
    return write_gif([caption(f, t) for f, t in zip(frames, texts, strict=True)], path, fps)
