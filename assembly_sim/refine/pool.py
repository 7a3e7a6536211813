"""Worker processes for ``assembly-sim refine``: one assembly per worker at a time, with a timeout.

A refinement calls the judge, whose linear programs run in native code (HiGHS) that Python
cannot interrupt; a task that outlives its timeout, or whose worker dies, costs that assembly
alone: the worker is killed with its process group, the task is reported as failed and a fresh
worker takes its place. On an interrupt (or any exception) every worker is killed at once
(:mod:`assembly_sim.interrupt`). Workers are spawned (no state shared with the parent) and
each keeps its surfaces and query trees between tasks.
"""

from __future__ import annotations

import time
import traceback
from collections import deque
from collections.abc import Callable, Iterator
from multiprocessing import get_context
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any

from assembly_sim import interrupt
from assembly_sim.worker_process import Worker, start_worker, stop_worker

Task = tuple[str, Any]  # (id, payload)
Result = tuple[str, Any, str | None]  # (id, result or None, error or None)


def run_task(fn: Callable[[Any], Any], task: Task) -> Result:
    """``fn(payload)`` as a :data:`Result`; an exception becomes its one-line message."""
    key, payload = task
    try:
        return key, fn(payload), None
    except Exception as err:  # noqa: BLE001 - reported per assembly, the run goes on
        last = traceback.extract_tb(err.__traceback__)[-1]
        return key, None, f"{type(err).__name__}: {err} ({Path(last.filename).name}:{last.lineno})"


def _worker_main(conn: Connection, fn: Callable[[Any], Any], parent: int) -> None:
    interrupt.child_setup(parent, own_group=True)
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        conn.send(run_task(fn, task))


def run_pool(
    fn: Callable[[Any], Any], tasks: Iterator[Task], workers: int, timeout: float | None
) -> Iterator[Result]:
    """Run ``fn`` over ``tasks`` in ``workers`` spawned processes; yield results as they finish.

    ``fn`` must be importable (a module-level function). A task running longer than
    ``timeout`` seconds (None: no limit), or whose worker dies, yields an error.
    """
    ctx = get_context("spawn")
    pending = iter(tasks)
    queued: deque[Task] = deque()
    exhausted, done = False, False
    pool: list[Worker] = []
    try:
        pool = [start_worker(ctx, _worker_main, fn) for _ in range(workers)]
        while True:
            while not exhausted and len(queued) < workers:
                task = next(pending, None)
                if task is None:
                    exhausted = True
                else:
                    queued.append(task)
            for k, w in enumerate(pool):
                if w.job is None and queued:
                    if not w.process.is_alive():
                        stop_worker(w)
                        pool[k] = w = start_worker(ctx, _worker_main, fn)
                    w.job, w.started = queued.popleft(), time.monotonic()
                    w.conn.send(w.job)
            busy = [w for w in pool if w.job is not None]
            if not busy:
                break
            wait_for = None
            if timeout is not None:
                wait_for = max(0.0, min(w.started for w in busy) + timeout - time.monotonic())
            ready = set(wait([w.conn for w in busy] + [w.process.sentinel for w in busy], wait_for))
            now = time.monotonic()
            for k, w in enumerate(pool):
                if w.job is None:
                    continue
                result = None
                if w.conn in ready:
                    try:
                        result = w.conn.recv()
                    except (EOFError, OSError):
                        result = None
                if result is not None:
                    w.job = None
                    yield result
                    continue
                if w.conn in ready or w.process.sentinel in ready:
                    why = "the worker process died while refining it (a crash in native code)"
                elif timeout is not None and now - w.started >= timeout:
                    why = (f"timed out after {timeout:g} s (its worker was stopped; --task-timeout "
                           "changes the limit)")
                else:
                    continue
                key = w.job[0]
                stop_worker(w)
                pool[k] = start_worker(ctx, _worker_main, fn)
                yield key, None, why
        done = True
    finally:
        for w in pool:
            stop_worker(w, graceful=done)
