"""Writing procedural furniture datasets to disk (``assembly-sim generate``).

Resumable: assemblies already complete in the output folder (their ``assembly.json`` exists and
records the same generator settings) are kept, not regenerated, and the index is rewritten to
cover every complete assembly in the folder.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

from assembly_sim.assembly import MAX_PARTS, Assembly
from assembly_sim.datasets import folder
from assembly_sim.errors import UserError

Extra = Callable[[Assembly, Path], object]


def _existing_entry(path: Path, category: str, seed: int, max_parts: int) -> dict | None:
    meta_path = path / folder.ASSEMBLY_JSON
    if not meta_path.exists():
        return None
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
        md = meta["metadata"]
        same = md.get("seed") == seed and meta["category"] == category and md.get("max_parts") == max_parts
        entry = {"id": meta["id"], "category": meta["category"], "n_parts": meta["n_parts"]}
    except (json.JSONDecodeError, KeyError, TypeError, AttributeError, UnicodeDecodeError):
        return None  # incomplete or damaged: regenerate it
    if not same:
        raise UserError("holds an assembly generated with other settings; choose another --out", meta_path)
    return {**entry, "path": path.name}


def generate_dataset(
    out: str | Path,
    categories: Sequence[str],
    count: int,
    seed: int = 0,
    max_parts: int = MAX_PARTS,
    extras: Mapping[str, Extra] | None = None,
    progress: bool = True,
) -> list[dict]:
    """Generate ``count`` assemblies per category (seeds ``seed .. seed+count-1``) into ``out``.

    ``extras`` maps a file name to the function writing it for an assembly (e.g.
    ``{"assembled.obj": write_assembled_obj}``); each is written into every assembly folder
    that lacks it. Returns the index entries of the assemblies written or kept.
    """
    from assembly_sim.datasets import procedural

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError("exists and is not a folder", out)
    out.mkdir(parents=True, exist_ok=True)
    old_index = out / folder.INDEX
    previous: list[dict] = []
    if old_index.exists():
        try:
            previous = json.loads(old_index.read_text(encoding="utf-8"))["assemblies"]
            folder.check_entries(previous, old_index)
        except (json.JSONDecodeError, KeyError, TypeError, UnicodeDecodeError, UserError):
            raise UserError(
                "existing index.json is unreadable; remove it or choose another --out", old_index
            ) from None
    jobs = [(c, seed + k) for c in categories for k in range(count)]
    entries: dict[str, dict] = {
        e["id"]: e for e in previous if (out / e["path"] / folder.ASSEMBLY_JSON).exists()
    }
    bar = tqdm(jobs, desc="generate", unit="asm", disable=not progress)
    for n_done, (category, s) in enumerate(bar, 1):
        asm_id = f"{category}_{s:06d}"
        path = out / asm_id
        entry = _existing_entry(path, category, s, max_parts)
        asm = None
        if entry is None:
            asm = procedural.generate(category, s, max_parts=max_parts)
            asm.id = asm_id
            asm.metadata["max_parts"] = max_parts
            folder.save_assembly(asm, path)
            entry = folder.index_entry(asm, asm_id)
        # Extras go after assembly.json, so a kept assembly (an interrupted run, or a rerun
        # that asks for them) gets the ones it lacks.
        for name, write in (extras or {}).items():
            if not (path / name).exists():
                asm = asm or folder.load_assembly(path, max_parts)
                write(asm, path / name)
        entries[asm_id] = entry
        if n_done % 100 == 0:  # a crash loses at most the index tail; rerunning rebuilds it
            folder.write_index(out, list(entries.values()))
    folder.write_index(out, list(entries.values()))
    return [entries[f"{c}_{s:06d}"] for c, s in jobs]


def write_assembled_obj(asm: Assembly, path: Path) -> None:
    """The assembled shape as one OBJ with an ``o part_NN`` object per part."""
    from assembly_sim import atomic_io
    from assembly_sim.geometry.obj import obj_text

    verts, faces, owner = asm.world_mesh()
    bounds = np.searchsorted(owner, np.arange(asm.n_parts + 1))
    groups = [
        (f"part_{i:02d}_{asm.parts[i].label or 'part'}", bounds[i], bounds[i + 1]) for i in range(asm.n_parts)
    ]
    atomic_io.write_text(path, obj_text(verts, faces, groups))


def summarize(entries: list[dict], templates: dict[str, list[str]] | None = None) -> str:
    """A short per-category table: count and part-count range (and templates when known)."""
    lines = [f"{'category':<10} {'count':>5} {'parts min/mean/max':>20} templates"]
    for cat in sorted({e["category"] for e in entries}):
        n = np.array([e["n_parts"] for e in entries if e["category"] == cat])
        t = len(set(templates.get(cat, []))) if templates else "-"
        lines.append(f"{cat:<10} {len(n):>5} {n.min():>8d} / {n.mean():5.1f} / {n.max():<3d} {t:>4}")
    return "\n".join(lines)
