"""A contact sheet: every step of a manual in one picture, for people to follow along.

Each cell is one step diagram with its number; the part(s) added at that step are tinted, so the
sheet reads like an instruction booklet with the new part pointed out.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from assembly_sim.manual.manual import Manual

NEW_PART_RGB = (255, 140, 0)
GAP = 6


def contact_sheet(
    manual: Manual,
    columns: int | None = None,
    labels: Sequence[str] | None = None,
    title: str | None = None,
    tint: tuple[int, int, int] = NEW_PART_RGB,
    alpha: float = 0.55,
) -> np.ndarray:
    """All steps of ``manual`` in a grid: returns an ``(H, W, 3)`` uint8 RGB image.

    Args:
        columns: cells per row (default: about square, at most 6).
        labels: per part label (e.g. ``[p.label for p in assembly.parts]``), printed under each step.
        title: printed above the grid.
        tint: colour of the new part(s) of each step.
        alpha: strength of the tint (0 = none, 1 = the paper under the new part is ``tint``).
    """
    n, h, w = manual.images.shape
    cols = columns or min(6, int(np.ceil(np.sqrt(n))))
    if cols < 1:
        raise ValueError(f"columns must be positive, got {columns}")
    rows = int(np.ceil(n / cols))
    font_size = max(10, h // 16)
    font = ImageFont.load_default(size=font_size)
    caption_h = font_size + 6
    title_h = font_size + 10 if title else 0
    cell_h = h + caption_h
    sheet_w = cols * w + (cols + 1) * GAP
    sheet = Image.new("RGB", (sheet_w, title_h + rows * cell_h + (rows + 1) * GAP), "white")
    draw = ImageDraw.Draw(sheet)
    if title:
        draw.text((GAP, GAP), title, fill=(0, 0, 0), font=font)
    colour = np.asarray(tint, dtype=np.float32) / 255.0
    for k in range(n):
        r, c = divmod(k, cols)
        x0, y0 = GAP + c * (w + GAP), title_h + GAP + r * (cell_h + GAP)
        rgb = np.repeat(manual.images[k].astype(np.float32)[..., None], 3, axis=-1)
        sel = manual.masks[k]
        # Multiplicative tint: paper under the new part takes the colour, lines stay black.
        rgb[sel] = rgb[sel] * ((1 - alpha) + alpha * colour)
        sheet.paste(Image.fromarray(np.round(rgb).astype(np.uint8)), (x0, y0))
        draw.rectangle((x0, y0, x0 + w - 1, y0 + h - 1), outline=(190, 190, 190))
        draw.text((x0 + 4, y0 + 3), str(k + 1), fill=(0, 0, 0), font=font)
        caption = ("" if len(set(manual.views)) == 1 else f"view {manual.views[k]}: ") + _added(
            manual.step_parts[k], labels
        )
        draw.text((x0 + 2, y0 + h + 2), _fit(draw, caption, font, w - 4), fill=(60, 60, 60), font=font)
    return np.asarray(sheet)


def _added(parts: list[int], labels: Sequence[str] | None) -> str:
    """Caption of the parts added at a step: ``"+ #3 leg"``, or ``"+ 4x leg"`` for a group."""
    names = [labels[i] if labels and i < len(labels) else "" for i in parts]
    if len(parts) > 1 and names[0] and len(set(names)) == 1:
        return f"+ {len(parts)}x {names[0]}"
    return "+ " + ", ".join(f"#{i}" + (f" {n}" if n else "") for i, n in zip(parts, names, strict=True))


def _fit(draw: ImageDraw.ImageDraw, text: str, font: ImageFont.FreeTypeFont, width: int) -> str:
    """``text`` shortened with an ellipsis to fit ``width`` pixels."""
    if draw.textlength(text, font=font) <= width:
        return text
    while text and draw.textlength(text + "...", font=font) > width:
        text = text[:-1]
    return text + "..."
