"""Warm worker processes: a pool for the synchronous requests and one process per mission job.

Both fork from one fork server that has imported :mod:`planner.batch.warm` (the batch pool's
warm-up: the planning stack imported, the compiled kernels loaded), so no request pays the
imports or a numba load. A mission job runs in a process of its own, so cancelling it is
killing that process and a crash takes nothing else down; with ``--scheduler`` mission jobs go
to a Dask cluster instead (``dask worker --preload planner.batch.warm``) and come back packed.
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
import multiprocessing.connection
import os
import shutil
import threading
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing.context import BaseContext
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import TYPE_CHECKING, Generic, Literal, TypeVar, TypeVarTuple

from pydantic import JsonValue

from planner.errors import PlannerError
from planner.service import planning
from planner.service.jobs import JobStore, set_progress

if TYPE_CHECKING:
    from distributed import Client, Future

__all__ = [
    "Busy",
    "JobRunner",
    "SyncPool",
    "WorkerDied",
    "WorkerError",
    "WorkerFailed",
    "WorkerOk",
    "call_safely",
    "job_main",
    "wait_until",
    "warm_context",
]

_log = logging.getLogger("planner.service")
T = TypeVar("T")
Ts = TypeVarTuple("Ts")
Packed = tuple[dict[str, JsonValue], dict[str, bytes]]
"""A mission job's answer from a Dask worker: (outcome, {path in out/: bytes})."""

_PRELOAD = ["planner.service.planning", "planner.service.workers", "planner.batch.warm"]


def warm_context() -> BaseContext:
    """The multiprocessing context whose fork server holds the warm planning stack (Linux);
    elsewhere ``spawn`` (each worker then warms up itself on its first request)."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(_PRELOAD)
        return ctx
    return multiprocessing.get_context("spawn")


class Busy(PlannerError):
    """More synchronous requests are waiting than the server accepts (HTTP 429)."""


class WorkerError(PlannerError):
    """The worker answered with an error: ``kind`` is ``input`` (bad input: the CLI's message),
    ``infeasible`` or ``internal`` (a bug, named without a traceback)."""

    def __init__(self, kind: str, message: str) -> None:
        self.kind = kind
        super().__init__(message)


class WorkerDied(PlannerError):
    """The worker process died while answering (HTTP 500); the pool is rebuilt."""

    exit_code = 3


def _pool_init(server_pid: int, cwd: str) -> None:
    planning.die_with_parent(server_pid)
    # the model loader also tries a name as a path relative to the working directory: make
    # that an empty folder of ours
    os.makedirs(cwd, exist_ok=True)
    os.chdir(cwd)
    planning.warm()


class SyncPool:
    """Warm processes for the synchronous endpoints, with a bounded number waiting."""

    def __init__(self, ctx: BaseContext, workers: int, max_pending: int, cwd: Path) -> None:
        self.ctx = ctx
        self.cwd = cwd
        self.workers = max(1, workers)
        self.max_pending = max_pending
        self.pending = 0
        self._lock = threading.Lock()
        self._pool = self._new()

    def _new(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=self.ctx,
            initializer=_pool_init,
            initargs=(os.getpid(), str(self.cwd)),
        )

    def start(self) -> None:
        """Start every worker now (each warms up before its first request)."""
        futs = [self._pool.submit(os.getpid) for _ in range(self.workers)]
        for f in futs:
            f.result()

    async def run(self, fn: Callable[[*Ts], T], *args: *Ts) -> T:
        """``fn(*args)`` in a worker."""
        value, _ = await self.run_timed(fn, *args)
        return value

    async def run_timed(self, fn: Callable[[*Ts], T], *args: *Ts) -> tuple[T, float]:
        """``(fn(*args), seconds it took in the worker)``.

        Raises:
            Busy: ``max_pending`` requests are already waiting or running.
            WorkerDied: the worker died (the pool is rebuilt for the next request).
        """
        with self._lock:
            if self.pending >= self.max_pending:
                raise Busy(
                    f"{self.pending} requests are already waiting for a worker",
                    "retry later (see Retry-After), or raise --max-pending",
                )
            self.pending += 1
            pool = self._pool
        try:
            loop = asyncio.get_running_loop()
            ans = await loop.run_in_executor(pool, call_safely, fn, *args)
        except BrokenProcessPool:
            with self._lock:
                if self._pool is pool:
                    pool.shutdown(wait=False, cancel_futures=True)
                    self._pool = self._new()
            raise WorkerDied(
                "the worker process died while answering this request (a crash in a compiled "
                "library, or killed); the workers were restarted",
                "retry; if it happens again for the same request, report it as a bug",
            ) from None
        finally:
            with self._lock:
                self.pending -= 1
        if isinstance(ans, WorkerFailed):
            raise WorkerError(ans.kind, ans.message)
        return ans.value, ans.spent_s

    def close(self) -> None:
        """Stop the workers."""
        self._pool.shutdown(wait=True, cancel_futures=True)


# --------------------------------------------------------------------------- mission jobs


def job_main(
    input_dir: str, attempt_dir: str, db_path: str, job_id: str, attempt: int, server_pid: int
) -> None:
    """A mission job's process: plan, write the attempt folder, record progress."""
    planning.die_with_parent(server_pid)

    def progress(fraction: float, stage: str) -> None:
        try:
            set_progress(Path(db_path), job_id, attempt, fraction, stage)
        except Exception as exc:  # progress is advisory; the plan is what counts
            _log.warning("job %s: progress not recorded: %s", job_id, exc)

    planning.run_mission(Path(input_dir), Path(attempt_dir), progress)


@dataclass
class _Running:
    job_id: str
    attempt: int
    handle: BaseProcess | Future[Packed]
    """The job's process (local) or its Dask task."""


class JobRunner:
    """Runs the queued jobs of a :class:`JobStore`, at most ``workers`` at once (locally) or on
    a Dask cluster (``scheduler``); a thread of the server process."""

    def __init__(
        self,
        store: JobStore,
        ctx: BaseContext,
        workers: int,
        scheduler: str | None = None,
        poll_s: float = 0.2,
    ) -> None:
        self.store = store
        self.ctx = ctx
        self.workers = max(1, workers)
        self.scheduler = scheduler
        self.poll_s = poll_s
        self.running: dict[str, _Running] = {}
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._thread: threading.Thread | None = None
        self._client: Client | None = None

    # ------------------------------------------------------------------ control

    def start(self) -> None:
        """Connect to Dask (if asked) and start the dispatcher thread."""
        if self.scheduler is not None:
            self._client = _dask_client(self.scheduler)
            self.workers = max(self.workers, sum(self._client.nthreads().values()) or 1)
        self._thread = threading.Thread(target=self._loop, name="planner-jobs", daemon=True)
        self._thread.start()

    def wake(self) -> None:
        """A job was queued or cancelled: look now."""
        self._wake.set()

    def stop(self) -> None:
        """Stop dispatching and end the running jobs' processes (they stay ``running`` in the
        table and are re-run at the next start)."""
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
        for r in list(self.running.values()):
            self._kill(r)
        if self._client is not None:
            self._client.close()

    def cancel(self, job_id: str) -> None:
        """The job was cancelled in the table: the dispatcher ends its process (within
        ``poll_s``; only the dispatcher thread touches the processes)."""
        self.wake()

    # ------------------------------------------------------------------ loop

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                self._reap()
                self._fill()
            except Exception:  # keep dispatching; the failing job is marked by _reap/_fill
                _log.exception("job dispatcher")
            sentinels = [
                r.handle.sentinel
                for r in self.running.values()
                if isinstance(r.handle, BaseProcess)
            ]
            if sentinels:
                multiprocessing.connection.wait(sentinels, timeout=self.poll_s)
            else:
                self._wake.wait(self.poll_s)
            self._wake.clear()

    def _fill(self) -> None:
        while len(self.running) < self.workers and not self._stop.is_set():
            job = self.store.claim()
            if job is None:
                return
            attempt_dir = self.store.attempt_dir(job.id, job.attempts)
            shutil.rmtree(attempt_dir, ignore_errors=True)
            handle: BaseProcess | Future[Packed]
            try:
                if self._client is not None:
                    files = _read_tree(self.store.input_dir(job.id))
                    future: Future[Packed] = self._client.submit(
                        planning.run_packed_mission,
                        files,
                        pure=False,
                        key=f"job-{job.id}-{job.attempts}",
                    )
                    handle = future
                    self.store.set_worker(job.id, f"dask:{future.key}")
                else:
                    proc: BaseProcess = self.ctx.Process(  # type: ignore[attr-defined]
                        target=job_main,
                        args=(
                            str(self.store.input_dir(job.id)),
                            str(attempt_dir),
                            str(self.store.db_path),
                            job.id,
                            job.attempts,
                            os.getpid(),
                        ),
                        name=f"planner-job-{job.id[:8]}",
                    )
                    handle = proc
                    proc.start()
                    self.store.set_worker(job.id, f"pid:{proc.pid}")
            except Exception as exc:
                self.store.fail(job.id, f"could not start the job: {exc}", job.attempts)
                continue
            self.running[job.id] = _Running(job.id, job.attempts, handle)

    def _reap(self) -> None:
        for job_id, r in list(self.running.items()):
            job = self.store.get(job_id)
            if job is None or job.state != "running" or job.attempts != r.attempt:
                self._kill(r)  # cancelled (or gone): end it
                del self.running[job_id]
                continue
            if isinstance(r.handle, BaseProcess):
                proc = r.handle
                if proc.exitcode is None:
                    continue
                code = proc.exitcode
                proc.close()
                reason = (
                    f"the job's worker process died (exit code {code}"
                    + (f", signal {-code}" if code is not None and code < 0 else "")
                    + ") before writing a result"
                )
            else:
                if not r.handle.done():
                    continue
                reason = self._collect_dask(r, r.handle)
            del self.running[job_id]
            if self.store.commit_attempt(job_id, r.attempt) is None:
                self.store.fail(job_id, reason, r.attempt)

    def _collect_dask(self, r: _Running, fut: Future[Packed]) -> str:
        from planner.service.jobs import OUTCOME

        if fut.status != "finished":
            err = fut.exception() if fut.status == "error" else fut.status
            return f"the Dask task failed: {type(err).__name__}: {err}"
        outcome, packed = fut.result()
        fut.release()
        folder = self.store.attempt_dir(r.job_id, r.attempt)
        tmp = folder.with_name(folder.name + ".part")
        shutil.rmtree(tmp, ignore_errors=True)
        from planner.service.staging import write_staged

        write_staged(packed, tmp / "out")
        import json

        (tmp / OUTCOME).write_text(json.dumps(outcome), encoding="utf-8")
        shutil.rmtree(folder, ignore_errors=True)
        tmp.rename(folder)
        return "the Dask task returned no result"

    def _kill(self, r: _Running) -> None:
        if isinstance(r.handle, BaseProcess):
            if r.handle.exitcode is None:
                r.handle.kill()
                r.handle.join(timeout=5)
        else:
            r.handle.cancel()


def _read_tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def _dask_client(scheduler: str) -> Client:
    try:
        from distributed import Client
    except ImportError as exc:
        raise PlannerError(
            "--scheduler needs Dask distributed, which is not installed",
            "pip install 'planner[distributed]'",
        ) from exc
    try:
        return Client(scheduler, timeout=10, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise PlannerError(
            f"cannot reach the Dask scheduler at {scheduler}: {exc}",
            "start one with `dask scheduler` and workers with "
            "`dask worker tcp://HOST:8786 --preload planner.batch.warm`",
        ) from exc


def wait_until(pred: Callable[[], bool], timeout_s: float, step_s: float = 0.05) -> bool:
    """Poll ``pred`` until true or ``timeout_s`` passes (bounded)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step_s)
    return pred()


@dataclass(frozen=True)
class WorkerOk(Generic[T]):
    """:func:`call_safely`'s answer when ``fn`` returned: its ``value`` and the wall-clock time
    it took in the worker, ``spent_s``, s."""

    value: T
    spent_s: float


@dataclass(frozen=True)
class WorkerFailed:
    """:func:`call_safely`'s answer when ``fn`` raised.

    Attributes:
        kind: ``input`` (bad input: the CLI's message), ``infeasible`` or ``internal`` (a bug,
            named without a traceback).
        message: the error's message.
        spent_s: wall-clock time in the worker, s.
    """

    kind: Literal["input", "infeasible", "internal"]
    message: str
    spent_s: float


def call_safely(fn: Callable[[*Ts], T], *args: *Ts) -> WorkerOk[T] | WorkerFailed:
    """Run ``fn(*args)`` in a worker and never raise: the value, or the error's kind and
    message. Our exceptions carry data in their constructors and do not survive pickling back;
    a message does."""
    from planner.errors import InfeasibleError

    t0 = time.perf_counter()
    try:
        value = fn(*args)
    except InfeasibleError as exc:
        return WorkerFailed("infeasible", str(exc), time.perf_counter() - t0)
    except PlannerError as exc:
        return WorkerFailed("input", str(exc), time.perf_counter() - t0)
    except Exception as exc:  # a bug: logged here with its traceback, named in the answer
        _log.exception("internal error in %s", getattr(fn, "__name__", fn))
        msg = f"internal error: {type(exc).__name__}: {exc}"[:500]
        return WorkerFailed("internal", msg, time.perf_counter() - t0)
    return WorkerOk(value, time.perf_counter() - t0)
