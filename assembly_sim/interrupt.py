"""Interrupts of long commands: SIGINT and SIGTERM end a run promptly, and nothing it started outlives it.

The pieces, for any command (``evaluate``, ``decompose``, ``render``, ``demo``, ``train``, ...):

- :func:`handle_signals` (the CLI wraps every command in it): in the main thread, the first SIGINT
  or SIGTERM kills the child processes registered here and raises :class:`Interrupted` (a
  ``KeyboardInterrupt``, so existing ``except KeyboardInterrupt`` cleanup runs for SIGTERM too);
  a second signal exits at once with status ``128 + signum``.
- :func:`run_child`: runs a helper subprocess (CoACD) registered for that kill, dying with its
  parent (Linux ``PR_SET_PDEATHSIG`` in the child, see :func:`child_setup`), and raises
  :class:`Interrupted` in any thread once a stop is requested, so no new child starts after it.
- :func:`child_setup`: the first call of a helper or worker process: SIGINT ignored (the parent
  stops it), death with the parent, optionally its own process group (so ``os.killpg`` ends it
  with its own children, see :func:`kill_group`).
- :func:`sigint_ignored`: start worker processes under it, so a Ctrl-C during their start-up
  cannot reach them before :func:`child_setup` runs.
- :func:`deferred`: a block that a signal does not cut in two (say, appending a record to a file
  and to the in-memory list a summary is written from); the interrupt is raised as it ends.

Finished work is the caller's business: write results atomically as they finish, and a rerun
resumes from them.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from types import FrameType

SIGNALS = (signal.SIGINT, signal.SIGTERM)

_lock = threading.RLock()  # re-entrant: the handler may run while the main thread holds it
_children: set[subprocess.Popen] = set()
_stop_signal: int | None = None
_defer_depth = 0
_deferred: int | None = None


class Interrupted(KeyboardInterrupt):
    """A run stopped by a signal.

    Attributes:
        signum: the signal (``signal.SIGINT`` or ``signal.SIGTERM``).
    """

    def __init__(self, signum: int = signal.SIGINT) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)

    @property
    def exit_status(self) -> int:
        """The shell convention: ``128 + signum`` (130 for SIGINT, 143 for SIGTERM)."""
        return 128 + self.signum


def exit_status(err: KeyboardInterrupt) -> int:
    """The exit status for an interrupt: ``128 + signum`` (a plain ``KeyboardInterrupt``: 130)."""
    return err.exit_status if isinstance(err, Interrupted) else 128 + signal.SIGINT


def stop_requested() -> bool:
    """Whether a signal asked this process to stop."""
    return _stop_signal is not None


def check_stop() -> None:
    """Raise :class:`Interrupted` when a stop was requested (for loops outside the main thread)."""
    if _stop_signal is not None:
        raise Interrupted(_stop_signal)


def request_stop(signum: int = signal.SIGINT) -> None:
    """Mark this process as stopping and kill every registered child (also callable without a signal)."""
    global _stop_signal
    with _lock:
        _stop_signal = int(signum)
        for proc in list(_children):
            _kill(proc)


def _handler(signum: int, frame: FrameType | None) -> None:
    global _deferred
    if _stop_signal is not None:  # a second signal: the user insists, or cleanup hangs
        request_stop(signum)
        os._exit(128 + signum)
    request_stop(signum)
    if _defer_depth:
        _deferred = signum  # raised when the deferred block ends
        return
    raise Interrupted(signum)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """A block of the main thread that a signal does not interrupt: it is raised as it ends.

    Keep such blocks short (a few writes): the stop is delayed by as long as they take. Children
    are still killed at once.
    """
    global _defer_depth, _deferred
    _defer_depth += 1
    try:
        yield
    finally:
        _defer_depth -= 1
    if _defer_depth == 0 and _deferred is not None:
        signum, _deferred = _deferred, None
        raise Interrupted(signum)


@contextlib.contextmanager
def handle_signals() -> Iterator[None]:
    """SIGINT and SIGTERM raise :class:`Interrupted` in the main thread while the block runs.

    Outside the main thread (where Python cannot install handlers) this does nothing. The stop
    flag is cleared on entry, so a process can run several commands in turn (tests do); after an
    interrupted block it stays set, so that threads of the interrupted work still running see it
    (:func:`clear_stop` clears it).
    """
    global _defer_depth, _deferred
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    clear_stop()
    _defer_depth, _deferred = 0, None
    previous = {s: signal.signal(s, _handler) for s in SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def clear_stop() -> None:
    """Forget a stop request (threads started afterwards run normally)."""
    global _stop_signal
    _stop_signal = None


@contextlib.contextmanager
def sigint_ignored() -> Iterator[None]:
    """Ignore SIGINT while the block runs (children started in it inherit that, across exec).

    A Ctrl-C that arrives in this window (the few milliseconds of a fork) is lost; the user's next
    one is not. Outside the main thread this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def die_with_parent(parent_pid: int) -> None:
    """Have the kernel kill this process when its parent dies (Linux); exit now if it already did."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
    if os.getppid() != parent_pid:  # the parent died before the line above took effect
        os._exit(128 + signal.SIGKILL)


def child_setup(parent_pid: int, own_group: bool = False) -> None:
    """First call of a helper or worker process started by this module's users.

    SIGINT is ignored (a Ctrl-C in a terminal reaches the whole process group; the parent decides
    and kills its children), the process dies with its parent, and with ``own_group`` it leads
    its own process group, so :func:`kill_group` ends it together with its own children.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # blocked by run_child until now
    if own_group:
        with contextlib.suppress(OSError):
            os.setpgid(0, 0)
    die_with_parent(parent_pid)


def kill_group(pid: int) -> None:
    """SIGKILL the process group led by ``pid`` (a worker and its children), or ``pid`` alone."""
    try:
        os.killpg(pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(pid, signal.SIGKILL)


def _kill(proc: subprocess.Popen) -> None:
    with contextlib.suppress(OSError):
        proc.kill()


@contextlib.contextmanager
def tracked(proc: subprocess.Popen) -> Iterator[subprocess.Popen]:
    """Register ``proc`` for the kill on a stop; on leaving the block it is killed and reaped."""
    with _lock:
        _children.add(proc)
        if _stop_signal is not None:  # the stop's kill sweep ran before this child was registered
            _kill(proc)
    try:
        yield proc
    finally:
        with _lock:
            _children.discard(proc)
        if proc.poll() is None:
            _kill(proc)
        with contextlib.suppress(Exception):
            proc.wait()


@dataclass
class ChildResult:
    """How a :func:`run_child` process ended.

    Attributes:
        returncode: its exit status (negative: killed by that signal); None when it timed out.
        stderr: what it wrote to stderr (decoded, errors replaced).
    """

    returncode: int | None
    stderr: str

    @property
    def timed_out(self) -> bool:
        return self.returncode is None

    def reason(self, timeout: float) -> str:
        """Why it failed, in words, ending with the last line of its stderr if any."""
        if self.timed_out:
            why = f"timed out after {timeout:g} s"
        elif self.returncode < 0:
            why = f"killed by {signal.Signals(-self.returncode).name}"
        else:
            why = f"exited with status {self.returncode}"
        last = [line for line in self.stderr.strip().splitlines() if line.strip()]
        return f"{why}: {last[-1].strip()}" if last else why


def run_child(cmd: Sequence[str], timeout: float | None) -> ChildResult:
    """Run a helper subprocess to its end (stdout discarded, stderr kept).

    ``cmd``'s process should call :func:`child_setup` with the pid passed to it. Raises
    :class:`Interrupted` (in any thread) when a stop was requested before or while it ran.
    """
    check_stop()
    # SIGINT blocked from before the fork until the child is registered: the child inherits the
    # mask (so a Ctrl-C cannot kill it before child_setup ignores SIGINT), and a Ctrl-C to this
    # process meanwhile is delivered only once the kill on a stop can see the child.
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        proc = subprocess.Popen(
            list(cmd), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
        )
    except BaseException:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        raise
    with tracked(proc):
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        try:
            _, err = proc.communicate(timeout=timeout)
            code: int | None = proc.returncode
        except subprocess.TimeoutExpired:
            _kill(proc)
            _, err = proc.communicate()
            code = None
    check_stop()
    return ChildResult(code, (err or b"").decode("utf-8", errors="replace"))
