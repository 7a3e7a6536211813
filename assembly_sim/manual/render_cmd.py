"""The ``assembly-sim render`` command: write a manual into every assembly folder of a dataset.

Per assembly it writes ``<assembly>/<subfolder>/`` (``manual``, ``manual_multi``,
``manual_multipart`` or ``manual_multi_multipart``) holding the step and difference PNGs,
``masks.npz``, ``contact_sheet.png`` and, last, ``manual.json``. An assembly whose ``manual.json``
exists is skipped unless ``overwrite``, so an interrupted run resumes where it stopped.
"""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
from tqdm import tqdm

from assembly_sim import atomic_io
from assembly_sim.errors import UserError
from assembly_sim.manual.contact_sheet import contact_sheet
from assembly_sim.manual.manual import MANUAL_JSON, png_bytes, render_manual


def manual_subfolder(views: str = "single", multi_part: bool = False) -> str:
    """Name of the manual folder inside an assembly folder for these options."""
    name = "manual"
    if views == "multi":
        name += "_multi"
    if multi_part:
        name += "_multipart"
    return name


def assembly_seed(seed: int, assembly_id: str) -> int:
    """A per-assembly seed, so multi-view manuals of different assemblies pick different views."""
    seq = np.random.SeedSequence([int(seed), zlib.crc32(assembly_id.encode("utf-8"))])
    return int(seq.generate_state(1)[0])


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

    Returns counts ``{"rendered": ..., "skipped": ...}``. Bad input raises :class:`UserError`.
    """
    from assembly_sim.datasets.folder import load_dataset

    if views not in ("single", "multi"):
        raise UserError(f"--views must be 'single' or 'multi', got {views!r}")
    if size <= 0:
        raise UserError(f"--size must be positive, got {size}")
    ds = load_dataset(root)
    if len(ds) == 0:
        raise UserError("dataset has no assemblies", root)
    sub = manual_subfolder(views, multi_part)
    counts = {"rendered": 0, "skipped": 0}
    for assembly_id in tqdm(ds.ids, desc=f"render {sub}", unit="assembly", disable=not progress):
        out = ds.assembly_dir(assembly_id) / sub
        if not overwrite and (out / MANUAL_JSON).exists():
            counts["skipped"] += 1
            continue
        asm = ds.get(assembly_id)
        manual = render_manual(asm, size=size, views=views, multi_part=multi_part,
                               seed=assembly_seed(seed, assembly_id))
        sheet = contact_sheet(manual, labels=[p.label for p in asm.parts],
                              title=f"{asm.id} ({asm.category}, {asm.n_parts} parts)")
        # Drop a stale completion mark first: a rerun interrupted mid-way must not look complete.
        (out / MANUAL_JSON).unlink(missing_ok=True)
        atomic_io.write_bytes(out / "contact_sheet.png", png_bytes(sheet))
        manual.save(out)
        counts["rendered"] += 1
    return counts
