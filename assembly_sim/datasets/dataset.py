"""The read side every layout shares: a lazily loaded :class:`Dataset` and a checked JSON reader.

Layouts build a :class:`Dataset` from index entries (plain dicts with at least ``id``) and a
loader that turns one entry into an :class:`Assembly`. Nothing is read until an assembly is
asked for, so one unreadable assembly fails alone and the others still load.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path

from assembly_sim.assembly import Assembly
from assembly_sim.errors import UserError


def read_json(path: Path):
    """Parse a JSON file; a missing, unreadable or malformed file raises :class:`UserError`."""
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except FileNotFoundError:
        raise UserError("file not found", path) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise UserError(f"malformed JSON ({err})", path) from None
    except OSError as err:  # a folder in its place, no permission
        raise UserError(f"unreadable ({err.strerror or err})", path) from None


class Dataset:
    """A read-only, lazily loaded collection of assemblies.

    ``len(ds)``, ``ds.ids``, ``ds[i]`` / ``ds.get(id)`` (an :class:`Assembly`), iteration, and
    ``ds.assembly_dir(id)`` (the writable folder of an assembly; only for the project's own layout).

    Attributes:
        root: the dataset folder.
        layout: the layout's name (``assembly-sim-dataset``, ``manual-pa``, ``ikea-manual``,
            ``parts-tree``).
        writable: whether commands may write into its assembly folders (manuals).
    """

    def __init__(
        self,
        root: Path,
        entries: list[dict],
        loader: Callable[[dict], Assembly],
        layout: str,
        writable: bool = False,
    ) -> None:
        self.root = root
        self.layout = layout
        self.writable = writable
        self._entries = entries
        self._by_id = {e["id"]: e for e in entries}
        self._loader = loader

    @property
    def ids(self) -> list[str]:
        """Assembly ids in index order."""
        return [e["id"] for e in self._entries]

    @property
    def entries(self) -> list[dict]:
        """Index entries (id, category, n_parts when known, ...) without loading any assembly."""
        return list(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __getitem__(self, i: int) -> Assembly:
        return self._loader(self._entries[i])

    def __iter__(self) -> Iterator[Assembly]:
        for e in self._entries:
            yield self._loader(e)

    def __contains__(self, assembly_id: str) -> bool:
        return assembly_id in self._by_id

    def get(self, assembly_id: str) -> Assembly:
        """The assembly with id ``assembly_id`` (``KeyError`` if absent)."""
        return self._loader(self._by_id[assembly_id])

    def assembly_dir(self, assembly_id: str) -> Path:
        """The folder holding ``assembly_id`` (manuals are written inside it)."""
        if not self.writable:
            raise UserError(
                f"a {self.layout} dataset is read-only; convert it first with "
                "'assembly-sim convert SRC --out DIR'",
                self.root,
            )
        return self.root / self._by_id[assembly_id]["path"]
