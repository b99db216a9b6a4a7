"""Running a study's cases: in this process, in a local process pool, or on a Dask cluster.

Every backend sends *chunks* of cases to its workers (so per-case overhead stays small for
fast cases) with a bounded number in flight (so an interruption loses little); the chunk size
adapts to the measured case time, aiming at about half a second of work per chunk. Finished
rows go to the :class:`~planner.batch.store.ResultStore` as they arrive.

Failures: a case that raises is a row with its ``error`` (an ``InfeasibleError`` is an
infeasible case, not an error). A worker that dies (killed, out of memory, a crash in a C
library) breaks the local pool: the pool is rebuilt, the cases that were in flight are rerun
one at a time, and one that kills its worker again is recorded with that error. Dask retries
lost tasks itself and reports ``KilledWorker`` for a case that kills workers repeatedly.
Ctrl-C stops the study after writing every finished row; rerun the same command to continue.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import signal
import sys
import time
from collections import deque
from collections.abc import Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from planner.batch.study import (
    Case,
    CaseFunction,
    CaseResult,
    RatedResult,
    Study,
    expand_cases,
    resolve_case_function,
    study_hash,
)
from planner.errors import InfeasibleError, InputError, PlannerError

if TYPE_CHECKING:
    import pandas as pd
    from distributed import Client

    from planner.batch.store import ResultStore

__all__ = [
    "StudyInterrupted",
    "StudyRun",
    "default_workers",
    "evaluate_case",
    "outcome_of",
    "run_cases_inline",
    "run_chunk",
    "run_study",
]

WORKER_DIED = (
    "the worker process died while computing this case, twice (killed, out of memory, or a "
    "crash in a compiled library)"
)
TARGET_CHUNK_S = 0.5  # work per chunk: small against a kill, large against per-task overhead
MAX_CHUNK = 256


class StudyInterrupted(PlannerError):
    """Ctrl-C during a study: every finished case is written; rerunning continues it."""

    exit_code = 130


@dataclass(frozen=True)
class StudyRun:
    """What one run of a study did.

    Attributes:
        out_dir: the results folder.
        n_cases: cases in the study.
        n_skipped: cases already recorded by an earlier run (not computed again).
        n_computed: cases computed by this run.
        n_errors: cases of the table with an error.
        n_feasible: feasible cases of the table.
        elapsed_s: wall time of this run, s.
        backend: "inline", "pool:<workers>" or "dask:<address>".
        table: the compacted results table.
    """

    out_dir: Path
    n_cases: int
    n_skipped: int
    n_computed: int
    n_errors: int
    n_feasible: int
    elapsed_s: float
    backend: str
    table: pd.DataFrame


def default_workers() -> int:
    """Cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


# --------------------------------------------------------------------------- one case

_FUNCS: dict[str, CaseFunction] = {}


def _func(spec: str) -> CaseFunction:
    f = _FUNCS.get(spec)
    if f is None:
        f = _FUNCS[spec] = resolve_case_function(spec)
    return f


def outcome_of(result: object) -> dict[str, object]:
    """The outcome columns of what a case function returned: a
    :class:`~planner.batch.study.CaseResult` (``MissionPlan``,
    :class:`~planner.batch.cases.CaseOutcome`) or a mapping with its keys.

    Raises:
        TypeError: it has no ``feasible``, or a duration that is not a number.
    """
    if isinstance(result, Mapping):
        feasible, dur, binding = (
            result.get(k) for k in ("feasible", "total_duration_s", "binding_constraint")
        )
    elif isinstance(result, CaseResult):
        feasible, dur, binding = (
            result.feasible,
            result.total_duration_s,
            result.binding_constraint,
        )
    else:
        feasible = dur = binding = None
    if feasible is None:
        raise TypeError(f"the case function returned {type(result).__name__} without 'feasible'")
    if dur is not None and not isinstance(dur, int | float):
        raise TypeError(f"the case function returned total_duration_s = {dur!r}, not a number")
    rate: object = (
        result.get("samples_per_hour")
        if isinstance(result, Mapping)
        else (result.samples_per_hour if isinstance(result, RatedResult) else None)
    )
    return {
        "feasible": bool(feasible),
        "total_duration_s": float(dur) if dur is not None else math.nan,
        "binding_constraint": str(binding) if binding else None,
        "samples_per_hour": float(rate) if isinstance(rate, int | float) else math.nan,
        "error": None,
    }


def evaluate_case(func_spec: str, case: Case) -> dict[str, object]:
    """Run one case; never raises for an ``Exception`` (it becomes the row's ``error``).

    ``KeyboardInterrupt`` and ``SystemExit`` pass through: an interrupted case is not a result.
    """
    t0 = time.perf_counter()
    try:
        out = outcome_of(_func(func_spec)(case))
    except InfeasibleError as exc:
        out = {
            "feasible": False,
            "total_duration_s": math.nan,
            "binding_constraint": exc.constraint,
            "error": None,
        }
    except Exception as exc:
        out = {
            "feasible": None,
            "total_duration_s": math.nan,
            "binding_constraint": None,
            "error": f"{type(exc).__name__}: {exc}"[:2000],
        }
    out["compute_time_s"] = time.perf_counter() - t0
    return out


def run_chunk(func_spec: str, cases: Sequence[Case]) -> list[tuple[str, dict[str, object]]]:
    """Run a chunk of cases in a worker: ``[(case_id, outcome columns), ...]``."""
    return [(c.case_id, evaluate_case(func_spec, c)) for c in cases]


def _worker_init(func_spec: str, parent_pid: int | None = None) -> None:
    # Only the parent handles Ctrl-C (it writes what is finished, then stops the workers).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent_pid is not None:  # killed or not, the parent takes its workers with it
        from planner.procs import die_with_parent

        die_with_parent(parent_pid)
    _func(func_spec)  # import the case function (and its stack) once per worker


def run_cases_inline(func_spec: str, cases: Sequence[Case]) -> list[dict[str, object]]:
    """Outcome columns of every case, computed in this process (the in-process baseline)."""
    return [evaluate_case(func_spec, c) for c in cases]


# --------------------------------------------------------------------------- progress


class _Progress:
    """Rich progress bar on stderr: done/total, failures, rate (cases/min), time left."""

    def __init__(self, total: int, done: int, enabled: bool) -> None:
        self.enabled = enabled
        self.failed = 0
        self._start = time.monotonic()
        self._done0 = done
        self._done = done
        self._total = total
        if not enabled:
            return
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self._bar = Progress(
            TextColumn("[bold]cases"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("[red]{task.fields[failed]} failed"),
            TextColumn("{task.fields[rate]}"),
            TimeElapsedColumn(),
            TextColumn("left"),
            TimeRemainingColumn(),
            console=Console(stderr=True),
            transient=False,
        )
        self._task = self._bar.add_task("cases", total=total, completed=done, failed=0, rate="")
        self._bar.start()

    def advance(self, n: int, failed: int) -> None:
        self._done += n
        self.failed += failed
        if not self.enabled:
            return
        dt = time.monotonic() - self._start
        rate = (self._done - self._done0) / dt * 60.0 if dt > 0 else 0.0
        self._bar.update(self._task, advance=n, failed=self.failed, rate=f"{rate:,.0f} cases/min")

    def close(self) -> None:
        if self.enabled:
            self._bar.stop()


# --------------------------------------------------------------------------- collector


class _Collector:
    """Records finished rows, tracks the mean case time for the chunk size."""

    def __init__(self, store: ResultStore, cases: Mapping[str, Case], progress: _Progress) -> None:
        self.store = store
        self.cases = cases
        self.progress = progress
        self.n = 0
        self._time_sum = 0.0

    def take(self, rows: Sequence[tuple[str, Mapping[str, object]]]) -> None:
        failed = 0
        for cid, out in rows:
            self.store.add(self.cases[cid], out)
            t = out.get("compute_time_s")
            self._time_sum += float(t) if isinstance(t, int | float) else 0.0
            failed += out.get("error") is not None
        self.n += len(rows)
        self.progress.advance(len(rows), failed)

    def chunk_size(self, remaining: int, workers: int) -> int:
        if self.n == 0:
            return 1
        mean = max(self._time_sum / self.n, 1e-6)
        size = max(1, min(MAX_CHUNK, round(TARGET_CHUNK_S / mean)))
        # Keep every worker busy to the end: no chunk larger than its share of what is left.
        return max(1, min(size, math.ceil(remaining / (2 * workers))))


def _died(case: Case, elapsed_s: float) -> list[tuple[str, dict[str, object]]]:
    return [
        (
            case.case_id,
            {
                "feasible": None,
                "total_duration_s": math.nan,
                "binding_constraint": None,
                "error": WORKER_DIED,
                "compute_time_s": elapsed_s,
            },
        )
    ]


# --------------------------------------------------------------------------- backends


def _take(queue: deque[Case], n: int) -> list[Case]:
    return [queue.popleft() for _ in range(min(n, len(queue)))]


def _mp_context(func_spec: str) -> multiprocessing.context.BaseContext:
    # fork is unsafe with threads (BLAS, casadi); the fork server imports the stack and loads
    # the compiled kernels once (planner.batch.warm; it starts with the first pool, so the
    # first study's case function is preloaded) and every worker forks from it warm.
    if sys.platform.startswith("linux"):
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(
            ["planner.batch.runner", "planner.batch.warm", func_spec.partition(":")[0]]
        )
        return ctx
    return multiprocessing.get_context("spawn")


def _kill_pool(ex: ProcessPoolExecutor) -> None:
    procs = list(getattr(ex, "_processes", {}).values())
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=5)


def _run_pool(func_spec: str, todo: list[Case], workers: int, collect: _Collector) -> None:
    queue: deque[Case] = deque(todo)
    suspects: deque[Case] = deque()
    suspect_ids: set[str] = set()
    ctx = _mp_context(func_spec)

    def new_pool() -> ProcessPoolExecutor:
        from planner.procs import track_pool

        return track_pool(
            ProcessPoolExecutor(
                max_workers=workers,
                mp_context=ctx,
                initializer=_worker_init,
                initargs=(func_spec, os.getpid()),
            )
        )

    ex = new_pool()
    inflight: dict[Future[list[tuple[str, dict[str, object]]]], tuple[list[Case], float]] = {}

    def submit(chunk: list[Case]) -> bool:
        try:
            inflight[ex.submit(run_chunk, func_spec, chunk)] = (chunk, time.monotonic())
        except BrokenProcessPool:  # broke since the last wait: the chunk never ran
            for c in reversed(chunk):
                (suspects if c.case_id in suspect_ids else queue).appendleft(c)
            return False
        return True

    try:
        while queue or suspects or inflight:
            broken = False
            if suspects:
                # Isolation: one suspect at a time, so a case that kills its worker is found.
                if not inflight:
                    broken = not submit([suspects.popleft()])
            else:
                while queue and len(inflight) < 2 * workers and not broken:
                    broken = not submit(_take(queue, collect.chunk_size(len(queue), workers)))
            done, _ = wait(list(inflight), return_when=FIRST_COMPLETED) if inflight else ([], [])
            for fut in done:
                chunk, t_sub = inflight.pop(fut)
                exc = fut.exception()
                if exc is None:
                    collect.take(fut.result())
                elif isinstance(exc, BrokenProcessPool):
                    broken = True
                    if len(chunk) == 1 and chunk[0].case_id in suspect_ids:
                        collect.take(_died(chunk[0], time.monotonic() - t_sub))
                    else:
                        suspects.extend(chunk)
                elif isinstance(exc, KeyboardInterrupt):
                    raise KeyboardInterrupt
                else:  # run_chunk catches every Exception; this is pickling or the like
                    collect.take(
                        [(c.case_id, {**_died(c, 0.0)[0][1], "error": f"{exc!r}"}) for c in chunk]
                    )
            if broken:
                for fut, (chunk, _) in inflight.items():
                    fut.cancel()
                    suspects.extend(chunk)
                inflight.clear()
                suspect_ids.update(c.case_id for c in suspects)
                _kill_pool(ex)
                ex = new_pool()
    except BaseException:
        _kill_pool(ex)
        raise
    ex.shutdown(wait=True)


def _run_inline(func_spec: str, todo: list[Case], collect: _Collector) -> None:
    for c in todo:
        collect.take(run_chunk(func_spec, [c]))


def _dask_client(scheduler: str | Client) -> tuple[Client, bool]:
    try:
        from distributed import Client
    except ImportError as exc:
        raise InputError(
            "--scheduler needs Dask distributed, which is not installed",
            "pip install 'planner[distributed]' (or pip install 'dask[distributed]')",
        ) from exc
    if not isinstance(scheduler, str):
        return scheduler, False  # a Client given by the caller
    try:
        return Client(scheduler, timeout=10, set_as_default=False), True
    except (OSError, TimeoutError) as exc:
        raise InputError(
            f"cannot reach the Dask scheduler at {scheduler}: {exc}",
            "start one with `dask scheduler` and workers with `dask worker tcp://HOST:8786`",
        ) from exc


def _run_dask(
    func_spec: str, todo: list[Case], scheduler: str | Client, collect: _Collector
) -> str:
    from distributed import as_completed

    client, owned = _dask_client(scheduler)
    try:
        address = str(client.scheduler.address) if client.scheduler is not None else "?"
        workers = max(1, sum(client.nthreads().values()))
        queue: deque[Case] = deque(todo)
        singles: deque[Case] = deque()
        chunks: dict[object, list[Case]] = {}
        stream = as_completed(loop=client.loop, with_results=False)

        def submit(chunk: list[Case]) -> None:
            fut = client.submit(run_chunk, func_spec, chunk, pure=False)
            chunks[fut.key] = chunk
            stream.add(fut)

        while (queue or singles) and len(chunks) < 2 * workers:
            submit(_take(queue, collect.chunk_size(len(queue), workers)))
        for fut in stream:
            chunk = chunks.pop(fut.key)
            if fut.status == "finished":
                collect.take(fut.result())
            elif len(chunk) > 1:
                singles.extend(chunk)  # rerun alone: find which one fails
            else:
                err = fut.exception()
                collect.take(
                    [
                        (
                            chunk[0].case_id,
                            {**_died(chunk[0], 0.0)[0][1], "error": f"{type(err).__name__}: {err}"},
                        )
                    ]
                )
            fut.release()
            while (queue or singles) and len(chunks) < 2 * workers:
                submit(
                    [singles.popleft()]
                    if singles
                    else _take(queue, collect.chunk_size(len(queue), workers))
                )
        return address
    finally:
        if owned:
            client.close()


# --------------------------------------------------------------------------- the study


def run_study(
    study: Study,
    study_path: Path,
    out_dir: Path,
    workers: int | None = None,
    scheduler: str | Client | None = None,
    force: bool = False,
    progress: bool = True,
    summary: bool = True,
    cases: list[Case] | None = None,
) -> StudyRun:
    """Run every case of ``study`` not yet recorded in ``out_dir``; compact; write the summary.

    Args:
        study, study_path: from :func:`~planner.batch.study.load_study`.
        out_dir: the results folder (created; an earlier run's folder is continued).
        workers: local processes (default: every core); 0 runs the cases in this process.
        scheduler: a Dask scheduler address (``tcp://host:8786``) or a ``distributed.Client``;
            when given, ``workers`` is ignored.
        force: continue a folder started by a different version of the study (its rows whose
            case parameters are unchanged are kept).
        progress: show the progress bar (stderr).
        summary: write ``summary.html``.
        cases: the study's cases if already expanded.

    Raises:
        StudyChangedError: the folder belongs to another version of the study (and not force).
        StudyInterrupted: Ctrl-C; every finished case is recorded.
        InputError: an unusable folder, Dask missing or unreachable, bad workers.
    """
    from planner.batch.store import ResultStore

    t0 = time.monotonic()
    if workers is not None and workers < 0:
        raise InputError(f"--workers {workers}", "give 0 (in this process) or more")
    all_cases = cases if cases is not None else expand_cases(study, study_path)
    store = ResultStore(out_dir, [a.column for a in study.axes])
    store.open(study_hash(study, study_path), study.model_dump(mode="json"), len(all_cases), force)
    done = store.done_ids()
    todo = [c for c in all_cases if c.case_id not in done]
    n_skipped = len(all_cases) - len(todo)
    bar = _Progress(len(all_cases), n_skipped, progress)
    collect = _Collector(store, {c.case_id: c for c in todo}, bar)
    n_workers = default_workers() if workers is None else workers
    backend = "inline" if n_workers == 0 else f"pool:{n_workers}"
    try:
        if scheduler is not None:
            backend = "dask:" + _run_dask(study.case_function, todo, scheduler, collect)
        elif n_workers == 0:
            _run_inline(study.case_function, todo, collect)
        elif todo:
            _run_pool(study.case_function, todo, n_workers, collect)
    except KeyboardInterrupt:
        store.flush()
        bar.close()
        raise StudyInterrupted(
            f"interrupted: {n_skipped + collect.n} of {len(all_cases)} cases are recorded in "
            f"{out_dir}",
            "run the same command again to compute the rest",
        ) from None
    finally:
        store.flush()
        bar.close()
    table = store.compact(all_cases)
    if summary:
        from planner.batch.summary import write_summary

        write_summary(study, table, out_dir / "summary.html")
    return StudyRun(
        out_dir=out_dir,
        n_cases=len(all_cases),
        n_skipped=n_skipped,
        n_computed=collect.n,
        n_errors=int(table["error"].notna().sum()),
        n_feasible=int(table["feasible"].fillna(False).astype(bool).sum()),
        elapsed_s=time.monotonic() - t0,
        backend=backend,
        table=table,
    )
