"""A roadmap shared by every leg of a site: a pose lattice built once, searched per leg.

One RRT* search per leg (:meth:`OmplCarPlanner.plan`) spends most of its time in OMPL's
nearest-neighbour search; a mission routes hundreds of legs on one site with one vehicle and one
set of limits, so the motions between nearby poses are the same for every leg. The roadmap
prices them once:

- nodes: a square grid of positions ``spacing_m`` apart over the site's bounds, times
  ``headings`` yaws evenly spaced from 0, each kept where the planner's footprint / slope / comms
  check accepts the pose (:func:`planner.routing.kernels.state_valid`);
- edges: from every node to the nodes up to :data:`CONNECT_CELLS` grid steps away whose yaw
  differs by at most one heading step, driving forward (and, Reeds–Shepp only, in reverse) along
  the bearing within :data:`CONE_RAD`; each is the exact shortest Reeds–Shepp (Dubins when
  towing) motion, valid when the whole motion is (:func:`~planner.routing.kernels
  .motion_valid`), priced with the exact objective (:func:`~planner.routing.kernels
  .chain_cost`, already moving); the search's states carry the steering and direction the
  vehicle arrives with, so the cost of each join (a cusp, a steering step) is charged exactly
  and a chain's cost is the exact objective of the leg through its nodes. Directed, so towing
  stays forward-only. An edge is priced and checked only when a search reaches it (lazy A*),
  once per process.

A query connects the start (from rest) and the goal to the lattice nodes within
:data:`CONNECT_CELLS` + 1 grid steps, runs a lazy weighted A* over the lattice (compiled,
:data:`HEURISTIC_WEIGHT`; ties broken by state number), and hands the node chain to a greedy
pruning, the planner's own deterministic shortcutting and smoothing
(:meth:`OmplCarPlanner.simplify`) and a coarse-to-fine pattern search on the waypoints, every
step priced with the exact cost; the direct curve stays a candidate, and the direct-curve rule
of :meth:`OmplCarPlanner.plan` is kept. The query returns None when the graph joins no path (a
passage narrower than the lattice resolves, an end boxed in): the caller falls back to RRT*.

Deterministic: the lattice, the edges and the search depend only on the inputs.
"""

from __future__ import annotations

import itertools
import math
import mmap
import struct
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from planner.routing import kernels as K
from planner.routing import roadmap_cache as RC
from planner.routing import roadmap_kernels as RK
from planner.routing.ompl_planner import DIRECT_TOLERANCE, OmplCarPlanner, PlannerOutput, Pose

__all__ = [
    "CONE_RAD",
    "CONNECT_CELLS",
    "DEFAULT_HEADINGS",
    "HEURISTIC_WEIGHT",
    "MAX_NODES",
    "Roadmap",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

CONNECT_CELLS = 2.3
"""Edges join grid positions up to this many grid steps apart (the 20 nearest offsets)
(assumed: two steps reach past a neighbour's turn; more multiplies the edges for little)."""
CONE_RAD = math.radians(50.0)
"""An edge leaves along the node's yaw (or against it, reversing) within this angle (assumed:
just over one 45° heading step, so diagonal offsets are reachable from both neighbouring
yaws)."""
HEURISTIC_WEIGHT = 2.0
"""Weighted A*: the heuristic counts this many times, so a search finds a chain within this
factor of the lattice's cheapest (assumed: the chain is only the smoothing's starting point;
on the bundled mission's 23 legs and 60 sampled legs it changed the summed routed cost by
+0.9 % and −0.6 %, for 2.2× less search time)."""
DEFAULT_HEADINGS = 8
"""Yaws per grid position (assumed: 45° steps; the smoothing afterwards turns the lattice's
headings into the path's own)."""


MAX_NODES = 150_000
"""Most lattice poses (assumed: the edge memo takes ~540 bytes a node, so at most ~80 MB; a
site larger than ~1.7 km² at 8 yaws gets a coarser grid)."""


def default_spacing_m(radius_m: float, width_m: float, height_m: float, headings: int) -> float:
    """The grid step: the minimum turning radius (assumed: a lattice of one radius resolves
    the turns the vehicle can make, and keeps a 400 m × 300 m site to ~10⁴ nodes), coarser
    where the site would need more than :data:`MAX_NODES` poses."""
    return max(radius_m, math.sqrt(width_m * height_m * headings / MAX_NODES))


@dataclass(frozen=True, eq=False)  # arrays: compared by identity
class Roadmap:
    """The lattice of one planner's site, vehicle and settings, with its edges' memo.

    Attributes:
        nodes: shape (n, 3), valid lattice poses x_m, y_m, yaw_rad.
        cell: shape (n, 3), each node's grid row, column and heading index.
        grid: shape (ny, nx, headings), node number of each lattice pose, −1 where invalid.
        x0_m, y0_m, spacing_m: position of grid cell [0, 0] (row = y, column = x) and the
            grid step, m.
        offsets: shape (m, 2), the (row, column) steps an edge may take.
        allowed: shape (headings, m), the steps each heading takes (along or against its yaw).
        lower_s: shape (headings, m, 3), lower bound of each edge's objective already moving
            (yaw change −1, 0, +1 heading step), s.
        ends: shape (headings, m, 3, 2), the codes of each edge's first and last segments
            (steering and direction; the search charges the joins from them).
        memo_cost_s, memo_valid: per edge slot ``(node·m + step)·3 + yaw change``: its exact
            cost (NaN until needed), s, and its validity (0 unknown, 1 valid, 2 not); filled
            by the queries (an edge is priced and checked only when a search reaches it). In
            memory shared with the processes forked after the build, so what one worker
            prices the others find (each slot only ever goes from unknown to its one value,
            the same in every process, so no lock is needed), and this process sees all of
            it at the end (:mod:`planner.routing.roadmap_cache` keeps it on disk).
        counts: nodes expanded, lattice edges checked, lattice edges priced by the queries
            in this process so far.
        fingerprint, site_arrays: the planner settings and the site's grids the roadmap was
            built for (:meth:`matches`).
        build_s: wall time of the build, s.
        memo_key: content address of the memo on disk
            (:func:`~planner.routing.roadmap_cache.memo_key`; "": none kept).
        memo_loaded: shape (1,), the memo slots known when it was last loaded or saved
            (:mod:`~planner.routing.roadmap_cache`).
    """

    nodes: FloatArray
    cell: IntArray
    grid: IntArray
    x0_m: float
    y0_m: float
    spacing_m: float
    offsets: IntArray
    allowed: NDArray[np.bool_]
    lower_s: FloatArray
    ends: IntArray
    memo_cost_s: FloatArray
    memo_valid: NDArray[np.int8]
    counts: IntArray
    fingerprint: tuple[object, ...]
    site_arrays: tuple[FloatArray, ...]
    build_s: float
    memo_key: str = ""
    memo_loaded: IntArray = field(default_factory=lambda: np.zeros(1, np.int64))

    @property
    def edges_checked(self) -> int:
        """Edges whose validity the queries have checked so far (in this process)."""
        return int(np.count_nonzero(self.memo_valid))

    @staticmethod
    def build(
        planner: OmplCarPlanner,
        spacing_m: float | None = None,
        headings: int = DEFAULT_HEADINGS,
        phase: float = 0.0,
    ) -> Roadmap:
        """Sample and check the lattice of ``planner``'s site (module docstring)."""
        t0 = time.perf_counter()
        minx, miny, maxx, maxy = planner.site.boundary.bounds
        step = (
            default_spacing_m(planner.radius_m, maxx - minx, maxy - miny, headings)
            if spacing_m is None
            else float(spacing_m)
        )
        if not (step > 0.0 and headings >= 4):
            raise ValueError(f"spacing_m = {step}, headings = {headings}: need > 0 and ≥ 4")
        nx = max(1, int((maxx - minx) // step))
        ny = max(1, int((maxy - miny) // step))
        # centre the grid in the bounds
        x0 = minx + 0.5 * ((maxx - minx) - (nx - 1) * step) + phase * step
        y0 = miny + 0.5 * ((maxy - miny) - (ny - 1) * step) + phase * step
        yaw0 = phase * 2.0 * math.pi / headings
        offs = _offsets(CONNECT_CELLS)
        nodes, cell, grid = RK.lattice_nodes(
            x0, y0, step, nx, ny, headings, yaw0, *planner._valid_args
        )
        cp_flat = planner._cp_time.copy()  # no hazard
        cp_flat[K.C_TERRAIN] = 0.0
        allowed, lb, ends = RK.primitives(
            headings,
            yaw0,
            step,
            offs,
            math.cos(CONE_RAD),
            not planner.towing,
            planner.towing,
            cp_flat,
            planner.clearance.hazard_s_per_m,
            planner.terrain.dzdx,
            planner.terrain.dzdy,
        )
        # rounding: the exact cost of a lattice edge is computed away from the origin
        lb = lb * (1.0 - 1e-9)
        slots = nodes.shape[0] * offs.shape[0] * 3
        key = RC.memo_key(
            planner, (nodes, grid, offs, allowed, lb, ends), struct.pack("<3d", x0, y0, step)
        )
        memo_cost = np.frombuffer(_shared(8 * slots), np.float64, count=slots)
        memo_cost[:] = np.nan
        return Roadmap(
            nodes=nodes,
            cell=cell,
            grid=grid,
            x0_m=x0,
            y0_m=y0,
            spacing_m=step,
            offsets=offs,
            allowed=allowed,
            lower_s=lb,
            ends=ends,
            memo_cost_s=memo_cost,
            memo_valid=np.frombuffer(_shared(slots), np.int8, count=slots),
            counts=np.zeros(3, np.int64),
            fingerprint=_fingerprint(planner),
            site_arrays=_site_arrays(planner),
            build_s=time.perf_counter() - t0,
            memo_key=key,
        )

    def matches(self, planner: OmplCarPlanner) -> bool:
        """Whether ``planner`` has the site, vehicle and settings this roadmap was built for
        (the same distance field, hazard and slope grids, and equal packed settings)."""
        return _fingerprint(planner) == self.fingerprint and all(
            a is b for a, b in zip(_site_arrays(planner), self.site_arrays, strict=True)
        )

    def query(self, planner: OmplCarPlanner, start: Pose, goal: Pose) -> PlannerOutput | None:
        """The cheapest route start → goal through the roadmap, shortcut and smoothed and
        priced exactly (module docstring); None when the graph joins no path or an end is
        invalid. ``stopped_by`` is ``"direct"`` when the direct-curve rule applies, else
        ``"roadmap"``.

        Raises:
            ValueError: ``planner`` is not the one the roadmap was built for (:meth:`matches`).
        """
        if not self.matches(planner):
            raise ValueError("the roadmap was built for another site, vehicle or settings")
        t0 = time.perf_counter()
        if not (planner.state_valid(*start) and planner.state_valid(*goal)):
            return None
        best: list[Pose] | None = None
        best_cost = math.inf
        if planner.motion_valid(start, goal):
            best, best_cost = [start, goal], planner.path_cost([start, goal])
            bound = planner.curve(start, goal).length_m / planner.limits.v_max_m_per_s
            if best_cost <= bound * (1.0 + DIRECT_TOLERANCE) + 1e-9:
                return _output(planner, best, best_cost, best_cost, "direct", t0)
        site = (planner.towing, planner._cp, planner.clearance.hazard_s_per_m)
        grids = (planner.terrain.dzdx, planner.terrain.dzdy, *planner._valid_args)
        conn = []
        for pose, outward in ((start, True), (goal, False)):
            conn.append(
                RK.connect(
                    *pose,
                    outward,
                    self.nodes,
                    self.grid,
                    self.x0_m,
                    self.y0_m,
                    self.spacing_m,
                    _NEAR,
                    *site,
                    planner.terrain.dzdx,
                    planner.terrain.dzdy,
                )
            )
        (s_nodes, s_cost, s_code), (g_nodes, g_cost, g_code) = conn
        chain = RK.search(
            self.nodes,
            self.cell,
            self.grid,
            self.offsets,
            self.allowed,
            self.lower_s,
            self.ends,
            self.memo_cost_s,
            self.memo_valid,
            self.counts,
            s_nodes,
            s_cost,
            s_code,
            g_nodes,
            g_cost,
            g_code,
            *start,
            *goal,
            *site,
            *grids,
            HEURISTIC_WEIGHT,
        )
        raw_cost = best_cost
        if len(chain):
            wps: list[Pose] = [start]
            wps.extend((float(p[0]), float(p[1]), float(p[2])) for p in self.nodes[chain])
            wps.append(goal)
            raw_cost = planner.path_cost(wps)
            improved = _refine(planner, planner.simplify(_prune(planner, wps)))
            c = planner.path_cost(improved)
            if c < best_cost - 1e-9:
                best, best_cost = improved, c
        if best is None:
            return None
        return _output(planner, best, best_cost, raw_cost, "roadmap", t0)


def _shared(size: int) -> mmap.mmap:
    """``size`` zeroed bytes of anonymous shared memory (``MAP_SHARED``: a process forked
    later writes to the same pages, not to a copy)."""
    return mmap.mmap(-1, max(size, 1))


def _site_arrays(planner: OmplCarPlanner) -> tuple[FloatArray, ...]:
    return (
        planner.clearance.clear_m,
        planner.clearance.hazard_s_per_m,
        planner.terrain.dzdx,
        planner.terrain.dzdy,
    )


def _fingerprint(planner: OmplCarPlanner) -> tuple[object, ...]:
    # the packed settings every kernel reads, by value (the site's grids: by identity)
    return (
        planner.towing,
        planner._cp.tobytes(),
        planner._vp.tobytes(),
        planner._circ.tobytes(),
        planner._tdist.tobytes(),
        planner._tneed.tobytes(),
        planner._hitch.tobytes(),
    )


def _prune(planner: OmplCarPlanner, wps: list[Pose]) -> list[Pose]:
    """One greedy forward pass: from each kept waypoint jump to the farthest one whose direct
    motion is valid and does not raise the exact cost (a lattice chain has many waypoints; this
    brings the O(n²) shortcutting to a few)."""
    out = [wps[0]]
    i = 0
    n = len(wps)
    while i < n - 1:
        nxt = i + 1
        for j in range(n - 1, i + 1, -1):
            if planner.motion_valid(wps[i], wps[j]):
                trial = [*out, *wps[j:]]
                if planner.path_cost(trial) <= planner.path_cost([*out, *wps[i + 1 :]]) + 1e-9:
                    nxt = j
                    break
        out.append(wps[nxt])
        i = nxt
    return out


_SCALES = ((8.0, 0.4), (4.0, 0.2), (2.0, 0.1), (1.0, 0.05), (0.5, 0.025))
"""(position step m, yaw step rad) of :func:`_refine`'s pattern search, coarse to fine (assumed:
from a lattice step's worth down to the size of :meth:`OmplCarPlanner.simplify`'s nudges)."""
_SWEEPS = 8
"""Most sweeps over the waypoints at one scale (each sweep must lower the cost to go on)."""


def _refine(planner: OmplCarPlanner, wps: list[Pose]) -> list[Pose]:
    """Pattern search on the interior waypoints, coarse to fine (:data:`_SCALES`): a move of
    one waypoint along x, y or yaw is kept when it lowers the exact cost of the whole leg and
    both its motions stay valid. The lattice fixes headings to its steps and positions to its
    grid; this frees them (the smoothing's nudges are too small to leave a lattice detour)."""
    out = list(wps)
    cost = planner.path_cost(out)
    for dxy, dth in _SCALES:
        for _ in range(_SWEEPS):
            improved = False
            for k in range(1, len(out) - 1):
                for dx, dy, dt in (
                    (dxy, 0.0, 0.0),
                    (-dxy, 0.0, 0.0),
                    (0.0, dxy, 0.0),
                    (0.0, -dxy, 0.0),
                    (0.0, 0.0, dth),
                    (0.0, 0.0, -dth),
                ):
                    p = out[k]
                    q = (p[0] + dx, p[1] + dy, math.remainder(p[2] + dt, 2.0 * math.pi))
                    trial = [*out[:k], q, *out[k + 1 :]]
                    c = planner.path_cost(trial)
                    if (
                        c < cost - 1e-6
                        and planner.state_valid(*q)
                        and planner.motion_valid(out[k - 1], q)
                        and planner.motion_valid(q, out[k + 1])
                    ):
                        out, cost, improved = trial, c, True
            if not improved:
                break
    return out


def _output(
    planner: OmplCarPlanner, wps: list[Pose], cost: float, raw_cost: float, stop: str, t0: float
) -> PlannerOutput:
    paths = tuple(planner.curve(a, b) for a, b in itertools.pairwise(wps))
    return PlannerOutput(
        waypoints=tuple(wps),
        paths=paths,
        cost=cost,
        raw_cost=raw_cost,
        first_solution_s=0.0,
        iterations=0,
        stopped_by=stop,
        compute_time_s=time.perf_counter() - t0,
    )


def _offsets(radius_cells: float) -> IntArray:
    """Grid offsets (di, dj) with 0 < di² + dj² ≤ radius², shape (m, 2), in a fixed order."""
    r = math.floor(radius_cells)
    out = [
        (di, dj)
        for di in range(-r, r + 1)
        for dj in range(-r, r + 1)
        if 0 < di * di + dj * dj <= radius_cells * radius_cells
    ]
    return np.asarray(out, np.int64).reshape(-1, 2)


_NEAR = _offsets(CONNECT_CELLS + 1.0)
"""The grid steps around a leg's start or goal to the nodes it connects to."""
