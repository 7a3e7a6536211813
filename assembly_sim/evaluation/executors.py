"""Executors: run :func:`~assembly_sim.evaluation.assess.task` over a stream of jobs.

Each takes an iterator of ``(assembly, prediction, options)`` jobs and :class:`TaskSettings`, and
yields :data:`~assembly_sim.evaluation.assess.TaskResult` tuples in completion order:

- :func:`run_serial`: in this process (no task timeout: a native call cannot be stopped here);
- :func:`run_pool`: worker processes, one job each at a time, so a worker that dies (an abort in
  PyBullet, FCL or CoACD) or outlives the task timeout costs exactly its own assembly: it is
  killed with its children, reported as failed, and replaced;
- :func:`run_ray`: tasks on a Ray cluster (``"local"`` starts a local instance unless Ray is
  already initialised), with the same timeout.

Assemblies are loaded by the caller and shipped to the workers, so cluster nodes need no access to
the dataset folder. At most ``2 * workers`` jobs are loaded at once, which bounds memory.

On an interrupt (or any exception) the pool's workers are killed at once with their process
groups (the CoACD subprocesses they started die with them); a local Ray instance is shut down.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from multiprocessing import get_context
from multiprocessing.connection import Connection, wait
from typing import Any

from assembly_sim import interrupt
from assembly_sim.errors import UserError
from assembly_sim.evaluation.assess import PhysicsJudge, TaskResult, task
from assembly_sim.worker_process import Worker, start_worker, stop_worker

# Per assembly, in a worker: well above a cold-cache 20-part assembly (CoACD's own limit is 120 s
# per distinct concave mesh; the judge itself takes seconds), far below "forever".
DEFAULT_TASK_TIMEOUT = 1800.0
CRASH_MESSAGE = "the worker process died while evaluating it (a crash in native code)"


def timeout_message(seconds: float) -> str:
    """The failure message of a task stopped by the timeout."""
    return f"timed out after {seconds:g} s (its worker was stopped; --task-timeout changes the limit)"


@dataclass(frozen=True)
class TaskSettings:
    """How tasks run; nothing here changes results (so none of it is in the run fingerprint).

    Attributes:
        judge: physics judge (:data:`~assembly_sim.evaluation.assess.PhysicsJudge`); None: the real one.
        hull_cache: hull cache folder of the real judge (None: its default root).
        timeout: seconds one task may run in a worker before it is stopped and reported as
            failed; None: no limit. Not enforced by :func:`run_serial`.
    """

    judge: PhysicsJudge | None = None
    hull_cache: str | None = None
    timeout: float | None = DEFAULT_TASK_TIMEOUT


def _call(job: tuple, settings: TaskSettings) -> TaskResult:
    asm, pred, options = job
    return task(asm, pred, options, settings.judge, settings.hull_cache)


def run_serial(jobs: Iterator[tuple], settings: TaskSettings) -> Iterator[TaskResult]:
    """Run every job in this process."""
    for job in jobs:
        yield _call(job, settings)


def _worker_main(conn: Connection, settings: TaskSettings, parent: int) -> None:
    """A pool worker: its own process group, dies with the parent, one job at a time."""
    interrupt.child_setup(parent, own_group=True)
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        conn.send(_call(job, settings))


def _hand_over(w: Worker, job: tuple, ctx: Any, settings: TaskSettings) -> Worker:
    """Give ``job`` to idle worker ``w``, or to a fresh one if ``w`` died while idle."""
    for _ in range(2):
        if w.process.is_alive():
            try:
                w.conn.send(job)
                w.job, w.started = job, time.monotonic()
                return w
            except OSError:  # it died between the check and the send
                pass
        stop_worker(w)
        w = start_worker(ctx, _worker_main, settings)
    raise RuntimeError("evaluation worker processes die as soon as they start")


def run_pool(jobs: Iterator[tuple], settings: TaskSettings, workers: int) -> Iterator[TaskResult]:
    """Run jobs in ``workers`` spawned processes (PyBullet holds the GIL, threads would not help)."""
    ctx = get_context("spawn")
    pending = iter(jobs)
    loaded: deque[tuple] = deque()
    exhausted = False
    pool: list[Worker] = []
    done = False
    try:
        pool = [start_worker(ctx, _worker_main, settings) for _ in range(workers)]
        while True:
            while not exhausted and len(loaded) < workers:  # load ahead while the workers run
                job = next(pending, None)
                if job is None:
                    exhausted = True
                else:
                    loaded.append(job)
            for k, w in enumerate(pool):
                if w.job is None and loaded:
                    pool[k] = w = _hand_over(w, loaded.popleft(), ctx, settings)
            busy = [w for w in pool if w.job is not None]
            if not busy:
                break
            wait_for = None
            if settings.timeout is not None:
                wait_for = max(0.0, min(w.started for w in busy) + settings.timeout - time.monotonic())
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
                elif w.conn in ready or w.process.sentinel in ready:
                    yield w.job[0].id, None, CRASH_MESSAGE
                    stop_worker(w)
                    pool[k] = start_worker(ctx, _worker_main, settings)
                elif settings.timeout is not None and now - w.started >= settings.timeout:
                    yield w.job[0].id, None, timeout_message(settings.timeout)
                    stop_worker(w)
                    pool[k] = start_worker(ctx, _worker_main, settings)
        done = True
    finally:
        for w in pool:
            stop_worker(w, graceful=done)


def run_ray(
    jobs: Iterator[tuple], settings: TaskSettings, address: str, workers: int
) -> Iterator[TaskResult]:
    """Run jobs as Ray tasks at ``address`` (``"local"``: a local instance of ``workers`` CPUs).

    As many tasks are in flight as the cluster has CPUs, so a task's clock for the timeout starts
    about when it starts running.
    """
    try:
        import ray
    except ImportError:
        raise UserError("--ray needs the 'ray' package (pip install 'assembly-sim[ray]')") from None
    started = False
    if not ray.is_initialized():
        try:
            if address == "local":
                ray.init(num_cpus=max(1, workers), include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=address, log_to_driver=False)
        except (ConnectionError, ValueError, RuntimeError) as err:
            raise UserError(f"cannot connect to Ray at {address!r}: {err}") from None
        started = True
    remote = ray.remote(num_cpus=1, max_retries=0)(_call)
    limit = max(1, workers if address == "local" else int(ray.cluster_resources().get("CPU", workers)))
    inflight: dict[Any, tuple[str, float]] = {}

    def collect() -> Iterator[TaskResult]:
        refs = list(inflight)
        wait_for = None
        if settings.timeout is not None:
            oldest = min(t for _, t in inflight.values())
            wait_for = max(0.0, oldest + settings.timeout - time.monotonic())
        done, _ = ray.wait(refs, num_returns=1, timeout=wait_for)
        for ref in done:
            asm_id, _ = inflight.pop(ref)
            try:
                yield ray.get(ref)
            except ray.exceptions.RayError as err:
                yield asm_id, None, f"Ray task failed: {type(err).__name__}: {str(err).splitlines()[0]}"
        if not done:
            now = time.monotonic()
            for ref, (asm_id, t) in list(inflight.items()):
                if now - t >= settings.timeout:
                    ray.cancel(ref, force=True)
                    del inflight[ref]
                    yield asm_id, None, timeout_message(settings.timeout)

    try:
        for job in jobs:
            while len(inflight) >= limit:
                yield from collect()
            inflight[remote.remote(job, settings)] = (job[0].id, time.monotonic())
        while inflight:
            yield from collect()
    finally:
        for ref in inflight:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()
