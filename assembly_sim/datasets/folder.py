"""The project's dataset folder: human-inspectable, pickle-free, written atomically.

Layout::

    DATASET/
      index.json                 {"format": "assembly-sim-dataset", "version": 1,
                                  "assemblies": [{"id", "category", "n_parts", "path"}, ...]}
      <id>/
        assembly.json            id, category, poses (N x 7, wxyz), groups, order, labels, metadata
        points.npy               (N, 1000, 3) float32 canonical points
        parts/NN.obj             canonical-frame part meshes
        manual/ ...              written by ``assembly-sim render``

``assembly.json`` is written last, so an assembly folder without it is incomplete and is redone.
:func:`open_index` opens such a folder; :func:`assembly_sim.datasets.opener.load_dataset` opens
it or any other layout.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from assembly_sim import atomic_io
from assembly_sim.assembly import MAX_PARTS, Assembly, Part
from assembly_sim.datasets.dataset import Dataset, read_json
from assembly_sim.datasets.ids import check_id
from assembly_sim.errors import UserError
from assembly_sim.geometry.obj import read_obj, write_obj

FORMAT = "assembly-sim-dataset"
VERSION = 1
INDEX = "index.json"
ASSEMBLY_JSON = "assembly.json"


def save_assembly(assembly: Assembly, folder: str | Path) -> Path:
    """Write one assembly folder (part OBJs, points, then ``assembly.json`` as the completion mark)."""
    folder = Path(folder)
    (folder / "parts").mkdir(parents=True, exist_ok=True)
    for i, part in enumerate(assembly.parts):
        write_obj(folder / "parts" / f"{i:02d}.obj", part.vertices, part.faces)
    atomic_io.save_npy(folder / "points.npy", assembly.canonical_points().astype(np.float32))
    atomic_io.write_json(
        folder / ASSEMBLY_JSON,
        {
            "format_version": VERSION,
            "id": assembly.id,
            "category": assembly.category,
            "n_parts": assembly.n_parts,
            "poses": np.round(assembly.poses, 12).tolist(),
            "groups": assembly.groups,
            "order": list(assembly.order),
            "labels": [p.label for p in assembly.parts],
            "metadata": assembly.metadata,
        },
    )
    return folder


def load_assembly(folder: str | Path, max_parts: int = MAX_PARTS) -> Assembly:
    """Read one assembly folder written by :func:`save_assembly`; bad content raises :class:`UserError`."""
    folder = Path(folder)
    meta = read_json(folder / ASSEMBLY_JSON)
    try:
        n = int(meta["n_parts"])
        poses = np.asarray(meta["poses"], dtype=np.float64)
        groups = [[int(i) for i in g] for g in meta["groups"]]
        order = [int(i) for i in meta["order"]]
        labels = list(meta.get("labels") or [""] * n)
        asm_id, category = str(meta["id"]), str(meta["category"])
    except (KeyError, TypeError, ValueError) as err:
        raise UserError(f"missing or malformed field ({err})", folder / ASSEMBLY_JSON) from None
    check_id(asm_id, folder / ASSEMBLY_JSON)
    if n > max_parts:
        raise UserError(f"{n} parts exceed the configured maximum of {max_parts}", folder / ASSEMBLY_JSON)
    points_path = folder / "points.npy"
    try:
        points = np.load(points_path, allow_pickle=False)
    except FileNotFoundError:
        raise UserError("file not found", points_path) from None
    except (ValueError, OSError, EOFError) as err:
        raise UserError(f"unreadable or truncated .npy ({err})", points_path) from None
    if points.ndim != 3 or points.shape[0] != n or points.shape[2] != 3:
        raise UserError(f"expected shape ({n}, P, 3), got {points.shape}", points_path)
    parts = []
    for i in range(n):
        obj = folder / "parts" / f"{i:02d}.obj"
        try:
            v, f = read_obj(obj)
        except FileNotFoundError:
            raise UserError("file not found", obj) from None
        except ValueError as err:
            raise UserError(f"malformed OBJ ({err})", obj) from None
        except OSError as err:
            raise UserError(f"unreadable OBJ ({err.strerror or err})", obj) from None
        parts.append(Part(v, f, points[i].astype(np.float32), labels[i] if i < len(labels) else ""))
    asm = Assembly(asm_id, category, parts, poses, groups, order, dict(meta.get("metadata") or {}))
    try:
        asm.validate()
    except ValueError as err:
        raise UserError(str(err), folder) from None
    return asm


def write_index(root: str | Path, entries: list[dict], extra: dict | None = None) -> Path:
    """Atomically write ``index.json`` listing ``entries`` (dicts with id, category, n_parts, path)."""
    return atomic_io.write_json(
        Path(root) / INDEX, {"format": FORMAT, "version": VERSION, **(extra or {}), "assemblies": entries}
    )


def index_entry(assembly: Assembly, path: str) -> dict:
    """The ``index.json`` entry describing ``assembly`` stored under ``path`` (relative)."""
    return {"id": assembly.id, "category": assembly.category, "n_parts": assembly.n_parts, "path": path}


def _load_listed(root: Path, entry: dict, max_parts: int) -> Assembly:
    """The assembly an index entry points at; it must carry the entry's id (results are keyed by it)."""
    asm = load_assembly(root / entry["path"], max_parts)
    if asm.id != entry["id"]:
        raise UserError(
            f"holds assembly {asm.id!r} but index.json lists it as {entry['id']!r}",
            root / entry["path"] / ASSEMBLY_JSON,
        )
    return asm


def check_entries(entries: list, index: str | Path) -> None:
    """Raise :class:`UserError` unless ``entries`` are index entries a :class:`Dataset` can serve.

    Each must be an object with a safe ``id`` (unique; see :mod:`assembly_sim.datasets.ids`) and a
    relative ``path`` inside the dataset folder; ``n_parts``, when present, an integer.
    """
    seen: set[str] = set()
    for k, e in enumerate(entries):
        if not isinstance(e, dict) or not {"id", "path"} <= set(e):
            raise UserError(f"entry {k} lacks 'id' or 'path'", index)
        if not isinstance(e["id"], str) or not isinstance(e["path"], str) or not e["path"]:
            raise UserError(f"entry {k}: 'id' and 'path' must be strings", index)
        check_id(e["id"], index, f"entry {k}: assembly id")
        if Path(e["path"]).is_absolute() or ".." in Path(e["path"]).parts:
            raise UserError(f"entry {k}: path {e['path']!r} leaves the dataset folder", index)
        n = e.get("n_parts")
        if n is not None and (not isinstance(n, int) or isinstance(n, bool) or n < 1):
            raise UserError(f"entry {k}: 'n_parts' must be a positive integer, got {n!r}", index)
        if e["id"] in seen:
            raise UserError(f"assembly id {e['id']!r} is listed twice", index)
        seen.add(e["id"])


def open_index(root: Path, max_parts: int = MAX_PARTS) -> Dataset:
    """The dataset that ``root/index.json`` (this project's layout) lists; bad index: :class:`UserError`."""
    index = root / INDEX
    meta = read_json(index)
    if not isinstance(meta, dict) or meta.get("format") != FORMAT or not isinstance(
        meta.get("assemblies"), list
    ):
        raise UserError(f"not an {FORMAT} index", index)
    entries = meta["assemblies"]
    check_entries(entries, index)
    return Dataset(root, entries, lambda e: _load_listed(root, e, max_parts), FORMAT, writable=True)
