"""``assembly-sim render``: write a manual into every assembly folder of a dataset.

An assembly whose ``manual.json`` exists and records the same image size and seed is skipped
unless ``overwrite``, so an interrupted run resumes where it stopped and a run with another
``--size`` or ``--seed`` redoes the manuals drawn otherwise. An assembly that cannot be read is
named in a warning and left out; the others are rendered. What a manual folder holds:
:mod:`assembly_sim.manual.writing`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from tqdm import tqdm

from assembly_sim.datasets.opener import load_dataset
from assembly_sim.errors import UserError
from assembly_sim.manual.manual import MANUAL_JSON
from assembly_sim.manual.writing import assembly_seed, manual_subfolder, write_manual


def _drawn_with(out: Path, assembly_id: str, size: int, seed: int) -> bool:
    """Whether the manual in ``out`` is complete and was drawn at ``size`` with ``seed``."""
    try:
        meta = json.loads((out / MANUAL_JSON).read_text(encoding="utf-8"))
        drawn = (meta["height"], meta["width"], meta["metadata"]["seed"])
    except (OSError, ValueError, KeyError, TypeError):
        return False  # absent, or unreadable: drawn again
    return drawn == (size, size, assembly_seed(seed, assembly_id))


def render_dataset(
    root: str | Path,
    views: str = "single",
    multi_part: bool = False,
    size: int = 224,
    overwrite: bool = False,
    seed: int = 0,
    progress: bool = True,
) -> dict[str, int]:
    """Render the manual of every assembly in the dataset at ``root``.

    Returns counts ``{"rendered": ..., "skipped": ..., "failed": ...}`` (skipped: already there;
    failed: unreadable, each named on stderr). Bad arguments or dataset raise :class:`UserError`.
    """
    if views not in ("single", "multi"):
        raise UserError(f"--views must be 'single' or 'multi', got {views!r}")
    if size <= 0:
        raise UserError(f"--size must be positive, got {size}")
    ds = load_dataset(root)
    if len(ds) == 0:
        raise UserError("dataset has no assemblies", root)
    ds.assembly_dir(ds.ids[0])  # a read-only layout is refused before any work starts
    sub = manual_subfolder(views, multi_part)
    counts = {"rendered": 0, "skipped": 0, "failed": 0}
    for assembly_id in tqdm(ds.ids, desc=f"render {sub}", unit="assembly", disable=not progress):
        out = ds.assembly_dir(assembly_id) / sub
        if not overwrite and _drawn_with(out, assembly_id, size, seed):
            counts["skipped"] += 1
            continue
        try:
            asm = ds.get(assembly_id)
        except UserError as err:
            tqdm.write(f"warning: {err}; no manual rendered", file=sys.stderr)
            counts["failed"] += 1
            continue
        write_manual(asm, out, views, multi_part, size, seed)
        counts["rendered"] += 1
    return counts
