"""The worker processes that route a mission's legs and plan its distinct arm moves.

Each leg and each move is planned alone from its own inputs, so the plan is the same for any
number of workers; the pool only decides where the work runs.
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import os
import threading
from concurrent.futures import ProcessPoolExecutor

from planner.mission.cycle import MoveCache, MoveRequest
from planner.mission.legs import LegPlan, Router, route_leg
from planner.mission.prepare import Pose, Prepared
from planner.procs import (
    die_with_parent,
    join_background_imports,
    start_background_imports,
    track_pool,
)

__all__ = ["MAX_DEFAULT_WORKERS", "default_workers", "mission_pool", "move_pool", "route_job"]

MAX_DEFAULT_WORKERS = 4
"""Default cap on the processes of one plan (assumed: beyond 4 the routing, done in this
process, is the longer part of a plan of the bundled size)."""

# Imported before the fork, so the workers inherit them loaded instead of each importing them
# again on its first arm move (toppra, which pulls scipy.interpolate and matplotlib.pyplot,
# CasADi, ruckig and the simulator through trajectory.verify: 1–2 s a process). This process
# imports them anyway (the drilling check and the report).
_PRELOAD = ("planner.trajectory.api",)

# Below this many jobs (moves to plan, legs to route), starting workers costs more than it saves.
_MIN_NEW_MOVES = 4


def default_workers() -> int:
    """One process per CPU this process may use, at most :data:`MAX_DEFAULT_WORKERS`."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cpus = os.cpu_count() or 1
    return max(1, min(cpus, MAX_DEFAULT_WORKERS))


def move_pool(
    workers: int | None,
    cache: MoveCache,
    requests: list[MoveRequest],
    legs: int = 0,
    preload: bool = True,
) -> ProcessPoolExecutor | None:
    """A pool of forked worker processes for the arm moves and the legs, or None to plan
    everything here.

    Args:
        workers: worker processes (None: :func:`default_workers`; 1: none, everything here);
            this process only waits on them.
        cache: the plan's move cache (moves it holds already need no worker).
        requests: the moves the plan needs (known so far).
        legs: the legs the workers will route (:func:`route_job`; see :func:`mission_pool`).
        preload: import the trajectory planner here before forking, for the workers to
            inherit (else a worker imports it on its first arm move: when the moves are
            likely kept on disk, :mod:`~planner.mission.kept_moves`, and none may be planned).

    Worth it when there are at least four jobs of some weight (verified moves: each simulation
    takes 0.05–3 s, unverified ones milliseconds; legs: 0.1–1 s each) and where ``fork``
    exists (the workers inherit the loaded libraries instead of importing them again); never
    inside a daemon process (a Dask or multiprocessing worker), which may not have children.
    """
    n = default_workers() if workers is None else int(workers)
    heavy = (len(cache.new_keys(requests)) if cache.verify else 0) + legs
    if n < 2 or heavy < _MIN_NEW_MOVES:
        return None
    if "fork" not in mp.get_all_start_methods() or mp.current_process().daemon:
        return None
    for name in _PRELOAD if preload else ():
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


_FORKED: tuple[Prepared, Router] | None = None
"""What forked workers route legs with (set while :func:`mission_pool` forks them, under
``_FORK_LOCK``: a router need not pickle, a forked worker inherits it)."""
_FORK_LOCK = threading.Lock()


def mission_pool(
    workers: int | None,
    cache: MoveCache,
    legs: int,
    prep: Prepared,
    router: Router,
    preload: bool = True,
) -> ProcessPoolExecutor | None:
    """:func:`move_pool` (``preload`` as there) whose workers also route legs of ``prep``
    with ``router`` (:func:`route_job`), or None to do everything here.

    The workers are forked at once, while ``prep`` and ``router`` are set for them to inherit;
    one plan at a time per process forks (threads planning at once wait here briefly).
    """
    global _FORKED
    with _FORK_LOCK:
        _FORKED = (prep, router)
        try:
            join_background_imports()  # no fork while another thread imports
            pool = move_pool(workers, cache, [], legs, preload)
            if pool is not None:  # a fork pool starts all its processes on its first job
                try:
                    pool.submit(int).result()
                except BaseException:
                    pool.shutdown(cancel_futures=True)
                    raise
        finally:
            _FORKED = None
    if pool is not None:
        start_background_imports()  # while this process waits on the workers
    return pool


def route_job(a: Pose, b: Pose, estimate_s: float) -> LegPlan:
    """:func:`~planner.mission.legs.route_leg` of ``a`` → ``b`` in a worker of
    :func:`mission_pool` (index, trip and ids are the caller's to set)."""
    if _FORKED is None:
        raise RuntimeError("a leg job ran outside a worker forked by mission_pool")
    prep, router = _FORKED
    return route_leg(prep, 0, 0, (("", a), ("", b)), estimate_s, router)
