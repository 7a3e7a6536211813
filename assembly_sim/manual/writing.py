"""Writing an assembly's manual into its folder, and where it goes.

Per assembly a manual lives in ``<assembly>/<subfolder>/`` (``manual``, ``manual_multi``,
``manual_multipart`` or ``manual_multi_multipart``, by the options) and holds the step and
difference PNGs, ``masks.npz``, ``contact_sheet.png`` and, written last, ``manual.json``: a
folder without ``manual.json`` is incomplete. Nothing here knows about dataset folders; the
``render`` command (:mod:`assembly_sim.commands.render`) loops over them.
"""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np

from assembly_sim import atomic_io
from assembly_sim.assembly import Assembly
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


def write_manual(
    asm: Assembly,
    out: Path,
    views: str = "single",
    multi_part: bool = False,
    size: int = 224,
    seed: int = 0,
) -> Path:
    """Render ``asm``'s manual and its contact sheet into the folder ``out``; returns ``out``.

    ``seed`` is the run's seed; the views are drawn with :func:`assembly_seed` of it and the id.
    """
    manual = render_manual(asm, size=size, views=views, multi_part=multi_part,
                           seed=assembly_seed(seed, asm.id))
    sheet = contact_sheet(manual, labels=[p.label for p in asm.parts],
                          title=f"{asm.id} ({asm.category}, {asm.n_parts} parts)")
    # Drop a stale completion mark first: a rerun interrupted mid-way must not look complete.
    (out / MANUAL_JSON).unlink(missing_ok=True)
    atomic_io.write_bytes(out / "contact_sheet.png", png_bytes(sheet))
    manual.save(out)
    return out
