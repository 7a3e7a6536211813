"""Preview pictures of assemblies: the assembled shape from view 0 with parts tinted by group."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from assembly_sim import atomic_io
from assembly_sim.assembly import Assembly
from assembly_sim.manual.render import highlight, render_assembly

# Tableau-10: distinct, print-friendly tints for equivalence groups.
PALETTE: tuple[tuple[int, int, int], ...] = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
)


def preview_image(
    assembly: Assembly, size: int = 320, view: int = 0, poses: np.ndarray | None = None
) -> np.ndarray:
    """``(size, size, 3)`` uint8 drawing of ``assembly`` (default: ground-truth poses), a tint per group."""
    image, ids = render_assembly(assembly, poses, view=view, size=size)
    gid = assembly.group_ids
    colors = {i: PALETTE[int(gid[i]) % len(PALETTE)] for i in range(assembly.n_parts)}
    return highlight(image, ids, colors, alpha=0.4)


def render_preview(assembly: Assembly, path: str | Path, size: int = 320, view: int = 0) -> Path:
    """Write :func:`preview_image` of ``assembly`` as a PNG at ``path`` (atomically)."""
    from assembly_sim.manual.manual import png_bytes

    return atomic_io.write_bytes(path, png_bytes(preview_image(assembly, size, view)))
