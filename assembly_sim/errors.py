"""User-facing errors.

A :class:`UserError` is a problem with the user's input (a missing file, a malformed dataset, a
bad argument). The CLI prints its message on one line and exits with status 2; it never shows a
traceback for it. Messages name the file and the problem: ``"<path>: <what is wrong>"``.
"""

from __future__ import annotations

from pathlib import Path


class UserError(Exception):
    """Bad input from the user; the CLI prints ``str(err)`` and exits with status 2."""

    def __init__(self, message: str, path: str | Path | None = None) -> None:
        self.path = None if path is None else str(path)
        super().__init__(message if path is None else f"{path}: {message}")
