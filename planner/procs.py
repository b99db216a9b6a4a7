"""Worker processes that end with their parent: killed (SIGKILL), stopped (SIGTERM) or
interrupted (Ctrl-C).

Why: a ``planner plan`` killed in the middle of planning left a forked worker alive, blocked
on the pipe to a parent that no longer existed, holding ~380 MB. Two mechanisms, because
neither covers every case alone:

- **In each worker** (:func:`die_with_parent`, from the pool's initializer): on Linux,
  ``prctl(PR_SET_PDEATHSIG, SIGKILL)``, so the kernel kills the worker when the process that
  forked it exits, however it exits; and a watchdog thread on the planning process itself
  (``pidfd_open``, else polling its pid), which also covers a worker forked by a fork server
  (whose direct parent is the server, not the planner) and systems without ``prctl``.
- **In the parent** (:func:`stop_workers_on_signals`): SIGTERM and SIGINT first kill the
  worker processes of every pool registered with :func:`track_pool`, then unwind as
  ``SystemExit(143)`` / ``KeyboardInterrupt``, so ``finally`` blocks (temporary folders) run
  and no pool waits for a move still being planned.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import importlib
import os
import select
import signal
import sys
import threading
import time
import weakref
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from types import FrameType

__all__ = [
    "die_with_parent",
    "import_when_forked",
    "join_background_imports",
    "received_signal",
    "set_parent_death_signal",
    "signals_deferred",
    "start_background_imports",
    "stop_workers_on_signals",
    "terminate_pool",
    "track_pool",
]

_WANTED: list[str] = []
_IMPORTER: list[threading.Thread] = []


def import_when_forked(*modules: str) -> None:
    """Import ``modules`` in a background thread once this process's worker processes are
    forked (:func:`start_background_imports`), rather than when they are first used.

    Why: ``planner plan`` writes its report with matplotlib (≈ 0.6 s to import) after the
    plan; while the workers route and plan moves this process mostly waits on them, so the
    import is done then, off the path the user waits for. Not before the fork: the workers
    would inherit nothing they need, and a fork while another thread holds an import lock can
    deadlock the child (every fork of ours calls :func:`join_background_imports` first).
    """
    _WANTED.extend(m for m in modules if m not in _WANTED)


def start_background_imports() -> None:
    """Start importing what :func:`import_when_forked` asked for (once; a failed import is
    left to the code that needs the module, which then raises it)."""
    if not _WANTED or _IMPORTER:
        return
    names = list(_WANTED)
    _WANTED.clear()

    def run() -> None:
        for name in names:
            with contextlib.suppress(Exception):
                importlib.import_module(name)

    t = threading.Thread(target=run, name="planner-background-import", daemon=True)
    _IMPORTER.append(t)
    t.start()


def join_background_imports() -> None:
    """Wait for the imports of :func:`start_background_imports`: call before forking."""
    while _IMPORTER:
        _IMPORTER.pop().join()


_PR_SET_PDEATHSIG = 1  # linux/prctl.h
_POLL_S = 0.5
"""Watchdog poll period where pidfd is missing, s (assumed: a dead parent's workers are gone
within a second, well inside the few seconds a user waits)."""

_pools: weakref.WeakSet[ProcessPoolExecutor] = weakref.WeakSet()
_lock = threading.Lock()


def set_parent_death_signal(sig: int = signal.SIGKILL) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent exits (Linux only).
    Returns whether it applied."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return int(libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _watch(pid: int) -> None:
    fd = -1
    with contextlib.suppress(OSError, AttributeError):
        fd = os.pidfd_open(pid)  # readable once the process has exited; immune to pid reuse
    if fd >= 0:
        while True:
            ready, _, _ = select.select([fd], [], [])
            if ready:
                os._exit(1)  # the parent is gone: no cleanup of its state is ours to do
    while _alive(pid):
        time.sleep(_POLL_S)
    os._exit(1)


def die_with_parent(parent_pid: int) -> None:
    """Make this (worker) process end when the planning process ``parent_pid`` ends.

    Call it first in a pool's initializer, with the pid of the process that made the pool
    (``os.getpid()`` there, passed in ``initargs``).
    """
    # A forked worker inherits the parent's Python handlers (stop_workers_on_signals): run in
    # the worker they would raise inside the pool's result pipe and block it. The worker ends
    # on SIGTERM at once; Ctrl-C at a terminal reaches the parent, which ends the workers.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    forked_by_it = os.getppid() == parent_pid
    if forked_by_it:
        set_parent_death_signal(signal.SIGKILL)
        if os.getppid() != parent_pid:  # it died before prctl took effect
            os._exit(1)
    elif not _alive(parent_pid):
        os._exit(1)
    threading.Thread(target=_watch, args=(parent_pid,), name="parent-watchdog", daemon=True).start()


def track_pool(pool: ProcessPoolExecutor) -> ProcessPoolExecutor:
    """Register ``pool`` so that :func:`stop_workers_on_signals` terminates its workers."""
    with _lock:
        _pools.add(pool)
    return pool


def terminate_pool(pool: ProcessPoolExecutor, timeout_s: float = 2.0) -> None:
    """Cancel what ``pool`` has not started and end its worker processes now (SIGTERM, then
    SIGKILL after ``timeout_s``)."""
    # the executor's processes: no public accessor (CPython keeps them in ``_processes``, pid
    # → Process); read as untyped, so each value is checked to be a process before use
    found = dict(pool.__dict__.get("_processes") or {})
    procs = {pid: p for pid, p in found.items() if isinstance(p, BaseProcess)}
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs.values():
        with contextlib.suppress(Exception):
            if p.is_alive():
                p.terminate()
    deadline = time.monotonic() + timeout_s
    for p in procs.values():
        with contextlib.suppress(Exception):
            p.join(max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.kill()
                p.join(1.0)


def _signal_workers() -> None:
    """SIGKILL every tracked pool's worker processes now and close this process's end of the
    pool's result pipe, taking no lock (for a signal handler; :func:`terminate_pool` then shuts
    the pools down).

    Why the pipe: a worker killed while writing a result leaves half a message in it, and the
    pool's manager thread then waits in ``recv`` for the rest forever (``shutdown`` and the
    interpreter's exit both join that thread). With every writer closed, it reads end-of-file
    instead, marks the pool broken and ends. CPython keeps the pipe in ``_result_queue._writer``
    (no public accessor): read untyped and checked to be a connection before use.
    """
    for pool in tuple(_pools):
        procs = dict(pool.__dict__.get("_processes") or {})
        for proc in procs.values():
            if isinstance(proc, BaseProcess) and proc.pid is not None:
                with contextlib.suppress(OSError):
                    os.kill(proc.pid, signal.SIGKILL)
        queue = pool.__dict__.get("_result_queue")
        writer = vars(queue).get("_writer") if queue is not None else None
        if isinstance(writer, Connection):
            with contextlib.suppress(OSError):
                writer.close()


def _terminate_all() -> None:
    with _lock:
        pools = list(_pools)
    for pool in pools:
        terminate_pool(pool)


_DEFERRING = [0]
"""Depth of :func:`signals_deferred` blocks the main thread is in."""
_PENDING: list[int] = []
"""A signal received inside :func:`signals_deferred`, raised when the outermost block ends."""
_RECEIVED: list[int] = []
"""Signals :func:`stop_workers_on_signals` has handled in this process, in order."""


def received_signal() -> int | None:
    """The last SIGTERM / SIGINT :func:`stop_workers_on_signals` handled in this process, or
    None: so that an error raised *because of* the interrupt is reported as the interrupt
    (some libraries turn the exception into their own, without a cause: pydantic's serialiser)."""
    return _RECEIVED[-1] if _RECEIVED else None


def _interrupt(signum: int) -> BaseException:
    return KeyboardInterrupt() if signum == signal.SIGINT else SystemExit(128 + signum)


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Inside, the interrupt of :func:`stop_workers_on_signals` waits until the block ends
    (the workers are still stopped at once): for the few statements between making something
    that must be cleaned up and arming its cleanup (a temporary folder and its ``finally``).
    Main thread only; elsewhere, and outside :func:`stop_workers_on_signals`, it changes nothing.
    """
    _DEFERRING[0] += 1
    try:
        yield
    finally:
        _DEFERRING[0] -= 1
    if _DEFERRING[0] == 0 and _PENDING:
        raise _interrupt(_PENDING.pop())


@contextlib.contextmanager
def stop_workers_on_signals() -> Iterator[None]:
    """While inside: SIGTERM and SIGINT end every tracked pool's workers, then raise
    ``SystemExit(143)`` (SIGTERM) or ``KeyboardInterrupt`` (SIGINT) here.

    The exception is raised where the main thread is when the signal arrives; where Python
    swallows it there (an ``Exception ignored in ...`` context: a fork hook, a finaliser), it is
    raised again when the block ends, so an interrupt is never lost.

    Only in the main thread (elsewhere Python cannot install handlers: a no-op).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    received: list[int] = []
    owner_pid = os.getpid()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        if os.getpid() != owner_pid:  # a worker forked before its initializer reset this
            os._exit(128 + signum)
        # The handler runs between two bytecodes of the main thread, which may hold a pool's
        # own locks (inside submit or shutdown): it takes none, it only signals the workers.
        # The pools are shut down below, once the exception has unwound the planning code.
        received.append(signum)
        _RECEIVED.append(signum)
        _signal_workers()
        if _DEFERRING[0] > 0 and threading.current_thread() is threading.main_thread():
            _PENDING.append(signum)
            return
        raise _interrupt(signum)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
        if received:  # the exception was swallowed where it was raised
            raise _interrupt(received[-1])
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if received:
            _terminate_all()
