"""The worker processes that plan a mission's distinct arm moves while it routes the legs.

Each move is planned alone from its own inputs, so the plan is the same for any number of
workers; the pool only decides where the work runs.
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import os
from concurrent.futures import ProcessPoolExecutor

from planner.mission.cycle import MoveCache, MoveRequest
from planner.procs import die_with_parent, track_pool

__all__ = ["MAX_DEFAULT_WORKERS", "default_workers", "move_pool"]

MAX_DEFAULT_WORKERS = 4
"""Default cap on the processes of one plan (assumed: beyond 4 the routing, done in this
process, is the longer part of a plan of the bundled size)."""

# Imported before the fork, so the workers inherit them loaded instead of importing again (the
# simulator is what the trajectory stage's verification loads on first use).
_PRELOAD = ("planner.trajectory",)  # loads planner.sim through trajectory.verify

# Below this many moves to plan, starting workers costs more than it saves.
_MIN_NEW_MOVES = 4


def default_workers() -> int:
    """One process per CPU this process may use, at most :data:`MAX_DEFAULT_WORKERS`."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cpus = os.cpu_count() or 1
    return max(1, min(cpus, MAX_DEFAULT_WORKERS))


def move_pool(
    workers: int | None, cache: MoveCache, requests: list[MoveRequest]
) -> ProcessPoolExecutor | None:
    """A pool of forked worker processes for the arm moves, or None to plan them here.

    Args:
        workers: processes planning moves, this one included (None: :func:`default_workers`);
            this one routes meanwhile, so the pool has one fewer.
        cache: the plan's move cache (moves it holds already need no worker).
        requests: every move the plan needs.

    Worth it only for verified moves (each simulation takes 0.05–3 s; unverified moves take
    milliseconds) and where ``fork`` exists (the workers inherit the loaded libraries instead
    of importing them again); never inside a daemon process (a Dask or multiprocessing
    worker), which may not have children.
    """
    n = (default_workers() if workers is None else int(workers)) - 1
    if n < 1 or not cache.verify or len(cache.new_keys(requests)) < _MIN_NEW_MOVES:
        return None
    if "fork" not in mp.get_all_start_methods() or mp.current_process().daemon:
        return None
    for name in _PRELOAD:
        importlib.import_module(name)
    # the workers end with this process, however it ends (killed, SIGTERM, Ctrl-C)
    return track_pool(
        ProcessPoolExecutor(
            max_workers=n,
            mp_context=mp.get_context("fork"),
            initializer=die_with_parent,
            initargs=(os.getpid(),),
        )
    )
