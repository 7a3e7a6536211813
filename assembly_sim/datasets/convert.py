"""Copying any readable dataset into this project's layout (``assembly-sim convert``).

Resumable: assemblies already converted (their ``assembly.json`` exists) are kept. An assembly
that cannot be read (a missing or malformed file, one part, too many parts) is skipped with a
warning naming it, and the rest are converted; the index lists what was written, so a rerun
after fixing the source converts only what is missing.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from assembly_sim.datasets import folder
from assembly_sim.datasets.ids import safe_name
from assembly_sim.datasets.opener import load_dataset
from assembly_sim.errors import UserError


@dataclass
class Conversion:
    """What :func:`convert_dataset` did.

    Attributes:
        entries: index entries of the assemblies in the output (converted now or kept).
        skipped: ``(id, problem)`` of the source assemblies that could not be read.
        layout: the source's layout name.
    """

    entries: list[dict] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    layout: str = ""


def _warn(message: str) -> None:
    tqdm.write(f"warning: {message}", file=sys.stderr)


def _check_out(src: Path, out: Path, up: str | None) -> None:
    """Refuse an output folder that is the source, a file, or holds another conversion."""
    if out.resolve() == src.resolve():
        raise UserError("--out must differ from the source dataset", out)
    if out.exists() and not out.is_dir():
        raise UserError("exists and is not a folder", out)
    index = out / folder.INDEX
    if not index.exists():
        return
    try:
        meta = json.loads(index.read_text(encoding="utf-8"))
        origin, old_up = meta.get("converted_from"), meta.get("up")
    except (json.JSONDecodeError, UnicodeDecodeError, AttributeError, OSError):
        origin = old_up = None
    if origin is None or Path(origin).resolve() != src.resolve():
        # Rewriting its index would drop the assemblies it lists.
        raise UserError("already holds another dataset; choose another --out", out)
    if old_up != up:
        was, now = old_up or "unset", up or "unset"
        raise UserError(f"holds a conversion with up axis {was}, not {now}; choose another --out", out)


def _kept_entry(done: Path, name: str) -> dict | None:
    try:
        meta = json.loads(done.read_text(encoding="utf-8"))
        return {"id": meta["id"], "category": meta["category"], "n_parts": meta["n_parts"], "path": name}
    except (OSError, json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError):
        return None  # missing, or damaged (written by something else): convert it again


def convert_dataset(
    src: str | Path, out: str | Path, up: str | None = None, progress: bool = True, warn=_warn
) -> Conversion:
    """Convert the dataset at ``src`` (any layout :func:`load_dataset` reads) into ``out``.

    ``up`` is the up axis of a parts tree (``y`` default, or ``z``). ``warn`` receives one line
    per skipped assembly.
    """
    src, out = Path(src), Path(out)
    ds = load_dataset(src, up=up)
    if ds.layout == "parts-tree":
        up = up or "y"
    _check_out(src, out, up)
    out.mkdir(parents=True, exist_ok=True)
    result = Conversion(layout=ds.layout)
    for entry in tqdm(ds.entries, desc="convert", unit="asm", disable=not progress, file=sys.stderr):
        name = safe_name(entry["id"])
        kept = _kept_entry(out / name / folder.ASSEMBLY_JSON, name)
        if kept is not None:
            result.entries.append(kept)
            continue
        try:
            asm = ds.get(entry["id"])
        except UserError as err:
            result.skipped.append((entry["id"], str(err)))
            warn(f"{err}; skipped")
            continue
        folder.save_assembly(asm, out / name)
        result.entries.append(folder.index_entry(asm, name))
    extra = {"converted_from": str(src.resolve()), **({"up": up} if up else {})}
    folder.write_index(out, result.entries, extra)
    return result
