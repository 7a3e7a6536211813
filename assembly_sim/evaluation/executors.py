"""Executors: run :func:`~assembly_sim.evaluation.assess.task` over a stream of jobs.

Each takes an iterator of ``(assembly, prediction, options)`` jobs and yields
:data:`~assembly_sim.evaluation.assess.TaskResult` tuples in completion order:

- :func:`run_serial`: in this process;
- :func:`run_pool`: a spawn-context process pool (PyBullet holds the GIL, threads would not help)
  that survives workers killed by native crashes;
- :func:`run_ray`: tasks on a Ray cluster (``"local"`` starts a local instance unless Ray is
  already initialised).

Assemblies are loaded by the caller and shipped to the workers, so cluster nodes need no access to
the dataset folder. At most ``2 * workers`` jobs are in flight, which bounds memory on large datasets.
"""

from __future__ import annotations

from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from typing import Any

from assembly_sim.errors import UserError
from assembly_sim.evaluation.assess import Judge, TaskResult, task

CRASH_MESSAGE = "the worker process died while evaluating it (a crash in native code)"


def run_serial(jobs: Iterator[tuple], judge: Judge | None) -> Iterator[TaskResult]:
    """Run every job in this process."""
    for asm, pred, options in jobs:
        yield task(asm, pred, options, judge)


def run_pool(jobs: Iterator[tuple], judge: Judge | None, workers: int) -> Iterator[TaskResult]:
    """Run jobs in a spawn process pool, surviving workers killed by native crashes.

    When a worker dies (an abort in PyBullet, FCL or CoACD), every task in flight is lost with it
    and the culprit is unknown. Those suspects are rerun one at a time in a fresh pool: a suspect
    that kills a worker on its own is reported as failed, the others complete normally.
    """
    ctx = get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
    inflight: dict[Future, tuple] = {}
    suspects: list[tuple] = []
    isolating = False
    pending = iter(jobs)
    exhausted = False
    try:
        while True:
            if isolating and not inflight:
                if suspects:
                    job = suspects.pop(0)
                    inflight[pool.submit(task, *job, judge)] = job
                else:
                    isolating = False
            if not isolating:
                while not exhausted and len(inflight) < 2 * workers:
                    job = next(pending, None)
                    if job is None:
                        exhausted = True
                    else:
                        try:
                            inflight[pool.submit(task, *job, judge)] = job
                        except BrokenProcessPool:
                            # A worker died since the last wait (its own future reports it below);
                            # this job never ran: it waits with the suspects for a fresh pool.
                            suspects.append(job)
                            break
            if not inflight:
                if not suspects:
                    break
                pool.shutdown(wait=False, cancel_futures=True)  # broken with nothing left to report it
                pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
                isolating = True
                continue
            done, _ = wait(inflight, return_when=FIRST_COMPLETED)
            broken = False
            for fut in done:
                job = inflight.pop(fut)
                try:
                    yield fut.result()
                except BrokenProcessPool:
                    broken = True
                    if isolating:
                        yield job[0].id, None, CRASH_MESSAGE
                    else:
                        suspects.append(job)
            if broken:
                suspects.extend(inflight.values())
                inflight.clear()
                pool.shutdown(wait=False, cancel_futures=True)
                pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
                isolating = True
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def run_ray(jobs: Iterator[tuple], judge: Judge | None, address: str, workers: int) -> Iterator[TaskResult]:
    """Run jobs as Ray tasks at ``address`` (``"local"``: a local instance of ``workers`` CPUs)."""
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
    remote = ray.remote(num_cpus=1)(task)
    limit = 2 * max(1, workers if address == "local" else int(ray.cluster_resources().get("CPU", workers)))
    inflight: list = []
    ids: dict[Any, str] = {}

    def collect() -> tuple:
        nonlocal inflight
        done, inflight = ray.wait(inflight, num_returns=1)
        asm_id = ids.pop(done[0])
        try:
            return ray.get(done[0])
        except ray.exceptions.RayError as err:
            return asm_id, None, f"Ray task failed: {type(err).__name__}: {str(err).splitlines()[0]}"

    try:
        for job in jobs:
            while len(inflight) >= limit:
                yield collect()
            ref = remote.remote(*job, judge)
            ids[ref] = job[0].id
            inflight.append(ref)
        while inflight:
            yield collect()
    finally:
        for ref in inflight:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()
