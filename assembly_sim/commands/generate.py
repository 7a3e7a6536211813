"""``assembly-sim generate``: procedural furniture into a dataset folder, with optional extras.

The extras are files written into each assembly folder that lacks them: ``preview.png`` (a line
drawing from view 0, parts tinted by group) and ``assembled.obj`` (the assembled shape as one OBJ).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from assembly_sim.assembly import MAX_PARTS, Assembly
from assembly_sim.datasets import generation
from assembly_sim.manual.preview import render_preview

PREVIEW_SIZE = 320


def write_preview(asm: Assembly, path: Path) -> None:
    """The PNG preview of ``asm`` at ``path``."""
    render_preview(asm, path, size=PREVIEW_SIZE)


def generate(
    out: str | Path,
    categories: Sequence[str],
    count: int,
    seed: int = 0,
    max_parts: int = MAX_PARTS,
    preview: bool = False,
    obj: bool = False,
    progress: bool = True,
) -> list[dict]:
    """:func:`assembly_sim.datasets.generation.generate_dataset` plus the extras asked for."""
    extras: dict[str, generation.Extra] = {}
    if preview:
        extras["preview.png"] = write_preview
    if obj:
        extras["assembled.obj"] = generation.write_assembled_obj
    return generation.generate_dataset(out, categories, count, seed, max_parts, extras, progress)
