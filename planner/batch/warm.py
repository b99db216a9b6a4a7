"""What every batch worker needs before its first case, done once in the pool's fork server.

:mod:`planner.batch.runner` starts its workers from a fork server that imports this module
(and ``dask worker --preload planner.batch.warm`` does the same for a Dask worker); each local
worker is a fork of that process, so it starts with the planning stack imported (toppra
alone pulls in matplotlib and scipy: about 2 s) and the compiled kernels loaded from numba's
cache (about 1 s), instead of paying both in its first case. Importing it runs
:func:`tune_malloc` and :func:`warm_up`; a failure there only costs the workers that time.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import sys

import numpy as np

import planner.mission
import planner.routing
import planner.sim
import planner.trajectory

__all__ = ["tune_malloc", "warm_up"]

_log = logging.getLogger(__name__)


def warm_up() -> None:
    """Load the compiled kernels a mission case calls: a short verified arm move (the arm
    simulator's compiled engine and the toppra path dynamics) and a leg over the bundled
    example site on its roadmap (the routing kernels)."""
    from planner.data import missions_dir
    from planner.machines.loader import load_arm, load_vehicle

    arm = load_arm("auger_arm")
    q0 = np.array([0.0 if j.continuous else 0.5 * (j.lower.v + j.upper.v) for j in arm.joints])
    q1 = q0 + np.array([0.01, 0.01, 0.1])
    planner.trajectory.plan_move(arm, q0, q1, method="toppra", verify=True)
    sites = missions_dir() / "sites"
    ctx = planner.routing.prepare_site(
        planner.routing.load_site(sites / "hanford_200w.geojson"),
        terrain_path=sites / "hanford_200w_dem.asc",
    )
    # a leg across the site, routed on its roadmap (the lattice search, the smoothing and the
    # tracking simulation's kernels: what a mission case's legs call)
    vehicle = load_vehicle("guide_vehicle")
    start = planner.routing.LocalPose(-150.0, -100.0, 0.0)
    goal = planner.routing.LocalPose(120.0, 90.0, 1.57)
    roadmap = planner.routing.site_roadmap(ctx, vehicle)
    leg = planner.routing.plan_route(
        ctx, start, goal, vehicle, max_iterations=20, time_budget_s=1.0, roadmap=roadmap
    )
    if not (leg.feasible and leg.stopped_by == "roadmap"):  # else its kernels stayed cold
        raise RuntimeError(f"the warm-up leg was not routed on the roadmap: {leg.reason}")


# glibc's mallopt parameters (malloc.h): M_TRIM_THRESHOLD, M_MMAP_THRESHOLD
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3


def tune_malloc(mmap_threshold_bytes: int = 16 << 20, trim_threshold_bytes: int = 64 << 20) -> bool:
    """Let glibc's malloc keep freed arrays of up to ``mmap_threshold_bytes`` in the heap.

    Why: a case makes and frees many arrays of 0.1–10 MB (1 kHz simulation records, toppra
    grids). Dask's nanny starts its workers with ``MALLOC_TRIM_THRESHOLD_=65536``, which fixes
    glibc's otherwise adaptive thresholds, so every such array becomes a fresh ``mmap`` that is
    faulted in and zeroed again: measured 10–20 % slower cases. The cost is up to
    ``trim_threshold_bytes`` of freed heap kept per worker. Returns whether it applied (only
    on glibc).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        return bool(
            libc.mallopt(_M_MMAP_THRESHOLD, int(mmap_threshold_bytes))
            and libc.mallopt(_M_TRIM_THRESHOLD, int(trim_threshold_bytes))
        )
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False


tune_malloc()
try:
    warm_up()
except Exception as exc:  # never break the pool: the workers then warm up in their first case
    _log.warning("batch warm-up skipped (workers will warm up in their first case): %s", exc)
