"""The parts-tree layout: folders of part meshes in assembled placement, no annotation file.

What a CAD export or IKEA-Manual's ``parts/`` folder looks like. Three shapes of it are read:

- ``TREE/<Category>/<name>/*.obj`` (a full tree: ``../shared/data/ikea-parts`` is one);
- ``CATEGORY/<name>/*.obj`` (one category level: the folder's name is the category);
- ``PRODUCT/*.obj`` (one product: its parent folder's name is the category).

The shallowest level holding OBJ files decides which; every folder at that level is a product
(one without OBJs is a broken product, reported when it is loaded). Folders whose names start
with ``.`` are ignored. A product's parts are its OBJ files in natural order (``2.obj`` before
``10.obj``); each is one part, already placed where it sits in the assembled product, in the
product's own units and ``up`` axis (``y``, as IKEA-Manual, or ``z``). Ids are
``<category>_<name>`` lowercased (as the IKEA-Manual layout), categories the folder names
lowercased. Equivalence groups and the order are derived from the geometry by
:func:`assembly_sim.assembly.build_assembly`, as for any layout without them.

Meshes are taken as they are (open shells, duplicated vertices and zero-area faces included):
nothing is merged or dropped, so the geometry is the file's.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from assembly_sim.assembly import MAX_PARTS, Assembly
from assembly_sim.datasets.dataset import Dataset
from assembly_sim.datasets.ids import derived_id
from assembly_sim.datasets.layouts import Y_UP_TO_Z_UP, build_checked, read_part_obj
from assembly_sim.errors import UserError

LAYOUT = "parts-tree"
# The rotation taking each ``up`` axis to the project's Z up.
UP_AXES: dict[str, np.ndarray] = {"y": Y_UP_TO_Z_UP, "z": np.eye(3)}
DEFAULT_UP = "y"


def _visible_dirs(folder: Path) -> list[Path]:
    try:
        return sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith("."))
    except OSError:  # unreadable folder: it holds no products we can see
        return []


def _natural_key(path: Path) -> list:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", path.name)]


def part_files(folder: Path) -> list[Path]:
    """The OBJ files of a product folder (any case of ``.obj``), in natural order."""
    try:
        files = [p for p in folder.iterdir() if p.suffix.lower() == ".obj" and not p.name.startswith(".")]
    except OSError:
        return []
    return sorted(files, key=_natural_key)


def find_products(root: Path) -> list[tuple[str, Path]] | None:
    """``(category, folder)`` of every product under ``root``, or None when no level holds OBJs."""
    if part_files(root):
        parent = root.resolve().parent.name
        return [(parent or "unknown", root)]
    children = _visible_dirs(root)
    if any(part_files(c) for c in children):
        return [(root.resolve().name or "unknown", c) for c in children]
    grandchildren = [(c.name, g) for c in children for g in _visible_dirs(c)]
    if any(part_files(g) for _, g in grandchildren):
        return grandchildren
    return None


def load_product(
    folder: Path, asm_id: str, category: str, up: str = DEFAULT_UP, max_parts: int = MAX_PARTS
) -> Assembly:
    """One product folder of OBJ parts as an :class:`Assembly`; bad input raises :class:`UserError`.

    A product needs at least 2 parts and at most ``max_parts``.
    """
    if up not in UP_AXES:
        raise UserError(f"up axis must be one of {', '.join(UP_AXES)}, got {up!r}")
    files = part_files(folder)
    if not files:
        raise UserError("no part OBJs", folder)
    if len(files) == 1:
        raise UserError(f"only one part ({files[0].name}): nothing to assemble", folder)
    if len(files) > max_parts:
        raise UserError(f"{len(files)} parts exceed the configured maximum of {max_parts}", folder)
    rot = UP_AXES[up]
    meshes = []
    for path in files:
        v, f = read_part_obj(path)
        meshes.append((v @ rot.T, f))
    # A file stem that says what the part is (a CAD export's "leg_left") is its label; numbers are not.
    labels = ["" if p.stem.isdigit() else p.stem for p in files]
    metadata = {"source": LAYOUT, "name": folder.name, "up": up, "files": [p.name for p in files]}
    return build_checked(asm_id, category, meshes, folder, max_parts, labels=labels, metadata=metadata)


def detect(root: Path, max_parts: int = MAX_PARTS, up: str = DEFAULT_UP) -> Dataset | None:
    """A read-only Dataset over the parts tree at ``root``, or None if ``root`` holds no OBJ parts.

    Only folder listings are read here (``n_parts`` is the OBJ count); the meshes of a product
    are read when it is asked for, so one unreadable OBJ fails that product alone.
    """
    products = find_products(root)
    if products is None:
        return None
    entries, seen = [], {}
    for category, folder in products:
        asm_id = derived_id(category, folder.name)
        if asm_id in seen:
            raise UserError(f"{seen[asm_id]} and {folder} both give assembly id {asm_id!r}; rename one", root)
        seen[asm_id] = folder
        n = len(part_files(folder))
        entries.append(
            {
                "id": asm_id,
                "category": category.lower(),
                "path": folder.relative_to(root).as_posix(),
                **({"n_parts": n} if n else {}),
            }
        )

    def load(entry: dict) -> Assembly:
        return load_product(root / entry["path"], entry["id"], entry["category"], up, max_parts)

    return Dataset(root, entries, load, LAYOUT)
