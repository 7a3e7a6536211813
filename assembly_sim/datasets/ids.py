"""Assembly ids: safe as one file name, since commands write ``<folder>/<id>...`` paths.

An id names results records, predictions-file keys and files (``model/data.py`` caches
``<cache>/<id>.npz``), so an id read from an index must not be able to point anywhere else: no
separators, no ``..``, nothing a file system refuses in a name. Ids a layout derives from names
(IKEA-Manual's ``<category>_<name>``, a parts tree's folder names) keep only letters, digits and
``-_.``, the way ``convert`` has always named its folders.
"""

from __future__ import annotations

from pathlib import Path

from assembly_sim.errors import UserError

# Bytes, not characters: file names are limited to 255 bytes, and ``<id>.npz`` must fit.
MAX_ID_BYTES = 200
# Characters no id may hold: path separators, and those Windows forbids in file names.
_FORBIDDEN = set('/\\<>:"|?*')
# What derived names keep (anything else becomes "_"), as ``convert`` has always named folders.
_PUNCTUATION = "-_."


def _safe_char(ch: str) -> bool:
    return ch.isalnum() or ch in _PUNCTUATION


def id_problem(value: object) -> str | None:
    """Why ``value`` is not a usable assembly id, or None when it is one.

    An id is one file name: not empty, no path separator, no ``..``, not hidden (leading
    ``.``), no control character or character Windows forbids, no leading or trailing
    space, at most :data:`MAX_ID_BYTES` bytes.
    """
    if not isinstance(value, str):
        return f"must be a string, got {type(value).__name__}"
    if not value:
        return "is empty"
    if "/" in value or "\\" in value:
        return "contains a path separator"
    if ".." in value:
        return "contains '..'"
    if value.startswith("."):
        return "starts with '.' (a hidden file name)"
    if value != value.strip():
        return "starts or ends with white space"
    if len(value.encode("utf-8")) > MAX_ID_BYTES:
        return f"is longer than {MAX_ID_BYTES} bytes"
    bad = sorted({ch for ch in value if ch in _FORBIDDEN or not ch.isprintable()})
    if bad:
        return f"contains {''.join(bad)!r}, unsafe in a file name"
    return None


def check_id(value: object, where: str | Path, what: str = "assembly id") -> str:
    """``value`` if it is a safe id, else :class:`UserError` naming ``where`` (the file listing it)."""
    problem = id_problem(value)
    if problem:
        raise UserError(f"{what} {value!r} {problem}", where)
    return value  # type: ignore[return-value]


def safe_name(text: str) -> str:
    """``text`` with every character but letters, digits and ``-_.`` replaced by ``_``: a safe id.

    A leading ``.`` and each ``..`` become ``_`` too.
    """
    name = "".join(ch if _safe_char(ch) else "_" for ch in text)
    while ".." in name:
        name = name.replace("..", "_.")
    if name.startswith("."):
        name = "_" + name[1:]
    return name.encode("utf-8")[:MAX_ID_BYTES].decode("utf-8", errors="ignore") or "_"


def derived_id(category: str, name: str) -> str:
    """The id of a product named by folders: ``<category>_<name>`` lowercased, made safe."""
    return safe_name(f"{category}_{name}".lower())
