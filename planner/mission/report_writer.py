"""The process that writes ``report.html``, forked before the plan is made.

Why: the report draws its figures with matplotlib, whose import costs ~0.5 s of CPU. Imported in
the planning process it competes with the worker processes for the two cores while they route
and plan; imported in a process forked when ``planner plan`` starts, it runs on the core that
is idle while this process imports the planner and prepares the mission (single-threaded).
That process then waits for the plan (sent pickled through a pipe, ~0.1 s for the bundled
mission) and writes the same report the planning process would.

This module imports only the standard library and :mod:`planner.procs`, so the fork happens
before the planner's own imports.
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import os
import pickle
import sys
import threading
from dataclasses import replace
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import TYPE_CHECKING

from planner.procs import die_with_parent

if TYPE_CHECKING:
    from planner.mission.plan import MissionPlan

__all__ = ["ReportWriter", "report_view"]

_PRELOAD = ("planner.mission.report", "planner.mission.plan")
"""What the writer imports while it waits: the report (matplotlib) and the plan's classes,
which unpickling the plan needs."""


def _serve(conn: Connection, ours: Connection, parent_pid: int) -> None:
    """In the forked process: import, wait for ``(plan, path)`` on ``conn``, write the report
    there. Nothing sent (the pipe closed): end without writing. ``ours``: the parent's end,
    closed here."""
    die_with_parent(parent_pid)
    ours.close()
    # the parent owns the terminal; a traceback on failure goes nowhere, the exit status says it
    sys.stdout = sys.stderr = open(os.devnull, "w", encoding="utf-8")  # noqa: SIM115
    for name in _PRELOAD:
        importlib.import_module(name)
    try:
        data = conn.recv_bytes()
    except EOFError:
        return
    plan, path = pickle.loads(data)
    from planner.mission.report import write_report

    # forked again for half the figures: this process's one other thread, the parent
    # watchdog of die_with_parent, waits in select and holds no lock the drawing needs
    write_report(plan, path, forked=True)


def report_view(plan: MissionPlan) -> MissionPlan:
    """``plan`` without what the report does not read: the 1 kHz samples of the arm moves
    that were simulated (the report plots their simulated traces; ~3/4 of the plan's bytes
    on the bundled mission, sent to the writer through a pipe)."""
    moves = {}
    for key, mv in plan.moves.items():
        if mv.simulation is not None:
            tr = mv.result.trajectory
            lean = replace(
                tr,
                time_s=tr.time_s[:0],
                q=tr.q[:0],
                qd=tr.qd[:0],
                qdd=tr.qdd[:0],
                voltage_V=tr.voltage_V[:0],
                current_A=tr.current_A[:0],
            )
            mv = replace(mv, result=replace(mv.result, trajectory=lean))
        moves[key] = mv
    return replace(plan, moves=moves)


class ReportWriter:
    """A forked process that will write the report of one plan (:meth:`start`, :meth:`send`,
    :meth:`stop`)."""

    def __init__(self, proc: BaseProcess, conn: Connection) -> None:
        self.proc = proc
        self._conn = conn

    @classmethod
    def start(cls) -> ReportWriter | None:
        """Fork the writer now, or None where a process cannot be forked (no fork, a daemon
        process, not the main thread)."""
        if (
            "fork" not in mp.get_all_start_methods()
            or mp.current_process().daemon
            or threading.current_thread() is not threading.main_thread()
        ):
            return None
        ctx = mp.get_context("fork")
        theirs, ours = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_serve, args=(theirs, ours, os.getpid()), daemon=True)
        proc.start()
        theirs.close()
        return cls(proc, ours)

    def send(self, plan: MissionPlan, path: Path) -> BaseProcess | None:
        """Have the writer write the report of ``plan`` to ``path``; returns its process (its
        exit status 0: written), or None when it could not be told (it has ended)."""
        try:
            data = pickle.dumps((report_view(plan), path), protocol=pickle.HIGHEST_PROTOCOL)
            self._conn.send_bytes(data)
        except (OSError, pickle.PicklingError):
            return None
        finally:
            self._conn.close()
        return self.proc

    def stop(self) -> None:
        """End the writer (unless it has ended) and wait for it."""
        self._conn.close()
        if self.proc.pid is not None and self.proc.exitcode is None:
            self.proc.kill()
        self.proc.join()
