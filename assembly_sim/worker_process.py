"""One worker process of a task pool (evaluation's and refinement's): start it, stop it.

A worker is a spawned process reading tasks from a pipe; it starts with SIGINT ignored (a
Ctrl-C must not hit it before its own setup runs) and is stopped with its whole process group,
so a native call it is stuck in (CoACD, PyBullet) dies with it.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from typing import Any

from assembly_sim import interrupt


@dataclass
class Worker:
    """A worker process, its end of the pipe, and the job it runs (None: idle) since ``started``."""

    process: BaseProcess
    conn: Connection
    job: Any = None
    started: float = 0.0


def start_worker(ctx: Any, target: Callable[..., None], payload: Any) -> Worker:
    """Spawn ``target(conn, payload, parent_pid)`` in a process of context ``ctx``."""
    parent_end, child_end = ctx.Pipe()
    proc = ctx.Process(target=target, args=(child_end, payload, os.getpid()), daemon=True)
    with interrupt.sigint_ignored():  # inherited: a Ctrl-C cannot hit it before child_setup runs
        proc.start()
    child_end.close()
    return Worker(proc, parent_end)


def stop_worker(w: Worker, graceful: bool = False) -> None:
    """Stop ``w``: ask it to finish (``graceful``), else kill its process group."""
    if graceful and w.process.is_alive():
        try:
            w.conn.send(None)
            w.process.join(timeout=5)
        except OSError:
            pass
    if w.process.is_alive() or not graceful:
        if w.process.pid is not None:
            interrupt.kill_group(w.process.pid)
        w.process.join(timeout=5)
    w.conn.close()
