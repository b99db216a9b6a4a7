"""planner.procs: workers die with their parent; signals stop the tracked pools first."""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import sys
import time
from concurrent.futures import ProcessPoolExecutor, wait
from pathlib import Path

import pytest

from planner.procs import die_with_parent, stop_workers_on_signals, terminate_pool, track_pool

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux only")


def _sleep(s: float) -> int:
    time.sleep(s)
    return os.getpid()


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait_dead(pid: int, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if not _alive(pid):
            return True
        time.sleep(0.02)
    return not _alive(pid)


@linux
@pytest.mark.parametrize("watchdog_only", [False, True])
def test_a_grandchild_dies_when_its_parent_is_killed(tmp_path: Path, watchdog_only: bool) -> None:
    """A middle process forks a worker that calls die_with_parent(middle); SIGKILL of the
    middle ends the worker (prctl, or the watchdog alone when the worker's parent is not the
    watched process, as under a fork server)."""
    pid_file = tmp_path / "worker.pid"
    middle = os.fork()
    if middle == 0:  # the middle process
        try:
            me = os.getpid()
            worker = os.fork()
            if worker == 0:
                # watchdog_only: reparent first (double fork) so only the watchdog sees it
                if watchdog_only and os.fork() != 0:
                    os._exit(0)
                die_with_parent(me)
                pid_file.write_text(str(os.getpid()))
                time.sleep(60)
                os._exit(0)
            time.sleep(60)
        finally:
            os._exit(0)
    try:
        deadline = time.monotonic() + 10
        while not pid_file.exists() or not pid_file.read_text():
            assert time.monotonic() < deadline
            time.sleep(0.01)
        worker_pid = int(pid_file.read_text())
        assert _alive(worker_pid)
        os.kill(middle, signal.SIGKILL)
        os.waitpid(middle, 0)
        assert _wait_dead(worker_pid), "the worker outlived its parent"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(middle, signal.SIGKILL)


@linux
def test_sigterm_stops_the_tracked_pool_and_unwinds() -> None:
    pool = track_pool(
        ProcessPoolExecutor(
            max_workers=2,
            mp_context=mp.get_context("fork"),
            initializer=die_with_parent,
            initargs=(os.getpid(),),
        )
    )
    fut = pool.submit(_sleep, 30.0)
    pids = list(pool._processes)  # CPython's registry of the pool's workers
    t0 = time.monotonic()
    with pytest.raises(SystemExit) as e, stop_workers_on_signals():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5.0)  # the handler raises before this ends
    assert e.value.code == 143
    assert time.monotonic() - t0 < 4.0
    assert all(_wait_dead(p) for p in pids)
    # the pool's manager thread marks the future broken once it sees the workers gone
    wait([fut], timeout=10.0)
    assert fut.cancelled() or fut.done()
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # restored


def test_terminate_pool_is_idempotent() -> None:
    pool = ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("fork"))
    assert pool.submit(_sleep, 0.0).result(timeout=30) > 0
    terminate_pool(pool)
    terminate_pool(pool)


def test_background_imports_start_on_request_and_join_before_a_fork() -> None:
    """import_when_forked only registers; start_background_imports imports in a thread;
    join_background_imports waits for it (every fork of ours calls it first); a module that
    cannot be imported is left to the code that needs it."""
    import sys

    from planner import procs

    name = "planner.mission.report"
    procs.import_when_forked(name, "planner._no_such_module")
    procs.import_when_forked(name)
    assert [name, "planner._no_such_module"] == procs._WANTED
    procs.start_background_imports()
    assert procs._WANTED == []
    procs.join_background_imports()
    assert procs._IMPORTER == []
    assert name in sys.modules
    assert "planner._no_such_module" not in sys.modules
    procs.start_background_imports()  # nothing asked for: no thread
    assert procs._IMPORTER == []
