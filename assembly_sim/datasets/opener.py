"""Opening a dataset folder in any layout the project reads (what every command does first).

- this project's layout (``index.json``; :mod:`assembly_sim.datasets.folder`), writable;
- the Manual-PA release and IKEA-Manual layouts (:mod:`assembly_sim.datasets.layouts`), read-only;
- a parts tree of OBJ files (:mod:`assembly_sim.datasets.parts_tree`), read-only.

The layouts know nothing of each other or of this module; it only tries them in that order.
"""

from __future__ import annotations

from pathlib import Path

from assembly_sim.assembly import MAX_PARTS
from assembly_sim.datasets import folder, layouts, parts_tree
from assembly_sim.datasets.dataset import Dataset
from assembly_sim.errors import UserError


def load_dataset(root: str | Path, max_parts: int = MAX_PARTS, up: str | None = None) -> Dataset:
    """Open the dataset folder ``root`` in whichever layout it is in.

    Args:
        max_parts: assemblies with more parts fail to load (with a :class:`UserError`).
        up: the up axis of a parts tree's meshes, ``"y"`` (default, as IKEA-Manual) or ``"z"``;
            the other layouts fix their own axes, so giving it for one of them is an error.

    Raises :class:`UserError` naming the folder when it is missing or in no known layout.
    """
    root = Path(root)
    if not root.is_dir():
        raise UserError("dataset folder not found", root)
    if up is not None and up not in parts_tree.UP_AXES:
        raise UserError(f"up axis must be one of {', '.join(parts_tree.UP_AXES)}, got {up!r}")
    found = _open(root, max_parts, up)
    if up is not None and found.layout != parts_tree.LAYOUT:
        raise UserError(f"an up axis applies to a parts tree only; this is a {found.layout} dataset", root)
    return found


def _open(root: Path, max_parts: int, up: str | None) -> Dataset:
    if (root / folder.INDEX).exists():
        return folder.open_index(root, max_parts)
    found = layouts.detect(root, max_parts)
    if found is not None:
        return found
    if any((d / folder.ASSEMBLY_JSON).exists() for d in root.iterdir() if d.is_dir()):
        # Its part OBJs would read as a parts tree of "<id>/parts" products: refuse instead.
        raise UserError(
            "holds assembly folders but no index.json; regenerate or reconvert it", root / folder.INDEX
        )
    found = parts_tree.detect(root, max_parts, up or parts_tree.DEFAULT_UP)
    if found is None:
        raise UserError(
            "not a dataset folder: no index.json (assembly-sim layout), data/*/meta.json "
            "(Manual-PA layout), main_data.json (IKEA-Manual layout) or OBJ part files "
            "(parts tree: <Category>/<name>/*.obj)",
            root,
        )
    return found
