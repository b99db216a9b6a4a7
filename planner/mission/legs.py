"""The drive legs of a mission: travel-time estimates for the scheduler, the stops the router
accepts, and the routing of each leg with its retry policy.

The routing stage is reached through :data:`Router` (``router(prepared, start, goal) ->``
:class:`Route`); the default is :func:`planner.routing.plan_route` with the mission's margins,
comms, search budget and seed (:func:`default_router`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from planner.errors import Violation
from planner.mission.poses import StopSearch
from planner.mission.prepare import Pose, Prepared
from planner.mission.scheduler import TravelEstimator
from planner.routing import (
    LocalPose,
    Roadmap,
    SiteContext,
    plan_route,
    site_roadmap,
    speed_limits,
)
from planner.routing.curves import dubins, reeds_shepp, sample_segments
from planner.routing.ompl_planner import OmplCarPlanner
from planner.routing.speed import speed_profile

__all__ = [
    "LegPlan",
    "Route",
    "Router",
    "calibrate_estimator",
    "default_router",
    "mission_roadmap",
    "routable_stops",
    "route_leg",
    "travel_matrix",
]

FloatArray = NDArray[np.float64]


class Route(Protocol):
    """What the mission stage reads of a routed leg (``planner.routing.RouteResult`` is one).

    Path arrays are the planned path samples in the site's local frame, shape (N,), m | rad.
    """

    @property
    def feasible(self) -> bool: ...
    @property
    def verified(self) -> bool: ...
    @property
    def reason(self) -> str: ...
    @property
    def violations(self) -> Sequence[Violation]: ...
    @property
    def duration_s(self) -> float: ...
    @property
    def length_m(self) -> float: ...
    @property
    def x_m(self) -> FloatArray: ...
    @property
    def y_m(self) -> FloatArray: ...
    @property
    def yaw_rad(self) -> FloatArray: ...
    @property
    def binding(self) -> Sequence[str]:
        """The speed limit that binds at each path sample (may be empty)."""
        ...

    @property
    def stopped_by(self) -> str:
        """What ended the search (``"iterations"``, ``"time_budget"`` ...; "" if unknown)."""
        ...

    def write_csv(self, path: str | Path) -> Path:
        """Write the leg's samples as CSV; returns the path."""
        ...


Router = Callable[[Prepared, Pose, Pose], Route]
"""``router(prepared, start, goal) -> Route``; poses are :data:`~planner.mission.prepare.Pose`."""

# constraints of a route that a retry with another seed cannot change
_COMMS = ("comms", "radio_range", "tether")


@dataclass(frozen=True)
class LegPlan:
    """One drive leg.

    Attributes:
        index: leg number in the mission (0-based); trip: its trip.
        from_id, to_id: point ids, or "base".
        duration_s: routed (or, when no route was found, estimated) time, s.
        feasible: a route was found; verified: and it passed the tracking simulation.
        length_m: driven length, m (NaN when no route was found).
        route: the routing result, None for a leg that does not move.
        path_xy_m: sampled path in the local frame, shape (N, 3): x_m, y_m, yaw_rad.
        reason: why it failed ("" when feasible and verified).
        estimate_s: the scheduler's estimate of its time, s.
    """

    index: int
    trip: int
    from_id: str
    to_id: str
    duration_s: float
    feasible: bool
    verified: bool
    length_m: float
    route: Route | None
    path_xy_m: FloatArray
    reason: str = ""
    estimate_s: float = 0.0

    @property
    def where(self) -> str:
        """The leg for people: ``leg 3 (A1 → A2, trip 0)``."""
        return f"leg {self.index} ({self.from_id} → {self.to_id}, trip {self.trip})"

    def violation(self, verify: bool) -> Violation | None:
        """What is wrong with the leg: no route, or (``verify``) a route that failed its
        tracking simulation; None when it is fine."""
        if not self.feasible:
            route_v = self.route.violations if self.route is not None else ()
            constraint = f"route:{route_v[0].constraint}" if route_v else "route"
            return Violation(constraint, self.where, self.reason or "no route found")
        if verify and not self.verified:
            return Violation(
                "route_verification", self.where, self.reason or "tracking simulation failed"
            )
        return None


def calibrate_estimator(prep: Prepared) -> TravelEstimator:
    """A travel-time estimator calibrated on the routing stage's speed profile.

    Free-space Reeds–Shepp (Dubins when towing) paths between seeded random poses on the site are
    timed with ``planner.routing.speed`` (engine power, lateral acceleration, steering rate,
    throttle/brake and shift times, on level ground); a least-squares fit of time = a + L/v +
    c·cusps over them gives the estimator's constants. Obstacles and slopes are not in it: the
    real routes replace the estimates later.
    """
    v = prep.vehicle
    m = prep.mission
    towing = m.mode == "trailer_ablation"
    radius = v.steering.min_turn_radius_m.v
    lim = speed_limits(v, m.machines.vehicle_payload_kg, towing)
    rng = np.random.default_rng(m.planning.seed)
    minx, miny, maxx, maxy = prep.site.boundary.bounds
    rows, times = [], []
    fn = dubins if towing else reeds_shepp
    for k in range(24):
        # half short hops (as between the points of one site), half long drives
        a = (rng.uniform(minx, maxx), rng.uniform(miny, maxy), rng.uniform(-math.pi, math.pi))
        reach = 15.0 if k % 2 == 0 else 0.5 * (maxx - minx)
        ang = rng.uniform(-math.pi, math.pi)
        b = (
            a[0] + reach * math.cos(ang),
            a[1] + reach * math.sin(ang),
            rng.uniform(-math.pi, math.pi),
        )
        path = fn(a, b, radius)
        smp = sample_segments(a, radius, path.segments, 0.5)
        zeros = np.zeros_like(smp["s"])
        prof = speed_profile(lim, smp["s"], smp["kappa"], smp["direction"], zeros, zeros)
        rows.append([1.0, path.length_m, float(path.cusps)])
        times.append(prof.duration_s)
    coef, *_ = np.linalg.lstsq(np.array(rows), np.array(times), rcond=None)
    a0, per_m, per_cusp = (float(max(c, 0.0)) for c in coef)
    cruise = 1.0 / per_m if per_m > 0 else v.limits.max_speed_m_per_s.v
    # TravelEstimator: L/cruise + cusps·(2·shift + start_stop) + start_stop
    start_stop = a0
    shift = max(0.0, 0.5 * (per_cusp - start_stop))
    return TravelEstimator(radius, cruise, shift, start_stop, towing)


def travel_matrix(prep: Prepared, est: TravelEstimator, spread: int = 4) -> FloatArray:
    """Estimated times between the base and the points, shape (n+1, n+1), s (row and column 0:
    the base; then the points in mission order).

    The stop of a point is chosen later (Viterbi over all its candidates along its trip), so the
    time between two points is the best over ``spread`` candidates of each, spread in heading
    (the caller passes 4 up to 30 points, then 2: the matrix costs n²·spread² Reeds–Shepp calls).
    """
    cands: list[list[Pose]] = [[prep.base_pose]]
    for s in prep.stops:
        c = sorted(s.candidates, key=lambda p: p.yaw_rad % (2 * math.pi))
        step = max(1, len(c) // spread)
        cands.append([p.pose for p in c[::step][:spread]])
    n = len(cands)
    T = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            if i != j:
                T[i, j] = min(est(a, b) for a in cands[i] for b in cands[j])
    return T


def route_leg(
    prep: Prepared,
    index: int,
    trip: int,
    ends: tuple[tuple[str, Pose], tuple[str, Pose]],
    estimate_s: float,
    router: Router,
) -> LegPlan:
    """Route one leg from ``ends[0]`` to ``ends[1]`` (each ``(point id or "base", pose)``).

    A leg whose ends coincide takes no time and needs no route. When no route is found, the
    leg keeps the scheduler's ``estimate_s`` as its duration, so the timeline stays whole.
    """
    (from_id, a), (to_id, b) = ends
    if (
        math.hypot(a[0] - b[0], a[1] - b[1]) < 1e-6
        and abs(math.remainder(a[2] - b[2], 2 * math.pi)) < 1e-6
    ):
        path = np.array([a, b], float)
        return LegPlan(
            index, trip, from_id, to_id, 0.0, True, True, 0.0, None, path, "", estimate_s
        )
    res = router(prep, a, b)
    if len(res.x_m):
        xy = np.column_stack([res.x_m, res.y_m, res.yaw_rad])
    else:
        xy = np.array([a, b], float)
    dur = float(res.duration_s)
    if not math.isfinite(dur):
        dur = estimate_s
    return LegPlan(
        index=index,
        trip=trip,
        from_id=from_id,
        to_id=to_id,
        duration_s=dur,
        feasible=bool(res.feasible),
        verified=bool(res.verified),
        length_m=float(res.length_m),
        route=res,
        path_xy_m=xy,
        reason=str(res.reason),
        estimate_s=estimate_s,
    )


def routable_stops(prep: Prepared, ctx: SiteContext) -> list[StopSearch]:
    """The stop candidates the routing stage accepts as the start or goal of a leg.

    The stop search keeps ``obstacle_margin_m`` between the vehicle's outline and obstacles;
    the router also keeps its tracking allowance and checks its own (circle-cover) footprint,
    the comms range and the slopes. A stop it refuses could be reached by no leg, so it is
    dropped here, with the router's reason counted among the refusals.
    """
    m = prep.mission
    towing = m.mode == "trailer_ablation"
    lim = speed_limits(prep.vehicle, m.machines.vehicle_payload_kg, towing)
    station = ctx.site.station_xy_m
    checker = OmplCarPlanner(
        ctx.site,
        ctx.terrain,
        prep.vehicle,
        lim,
        towing,
        ctx.clearance,
        m.safety.obstacle_margin_m,
        station,
        prep.comms_range_m if station is not None else math.inf,
    )
    out = []
    for search in prep.stops:
        keep, refused = [], dict(search.refused)
        for c in search.candidates:
            why = checker.why_invalid(c.pose)
            if why:
                key = f"router ({why.partition(':')[0]})"
                refused[key] = refused.get(key, 0) + 1
            else:
                keep.append(c)
        out.append(StopSearch(search.point_id, tuple(keep), refused))
    return out


def mission_roadmap(prep: Prepared, ctx: SiteContext) -> Roadmap:
    """The site roadmap of ``ctx`` for the mission's vehicle and settings
    (:func:`planner.routing.site_roadmap`, with the edges earlier plans kept on disk)."""
    m = prep.mission
    return site_roadmap(
        ctx,
        prep.vehicle,
        towing=m.mode == "trailer_ablation",
        comms=m.comms.kind,
        payload_kg=m.machines.vehicle_payload_kg,
        margin_m=m.safety.obstacle_margin_m,
    )


def default_router(prep: Prepared, ctx: SiteContext, roadmap: Roadmap | None = None) -> Router:
    """``planner.routing.plan_route`` over ``ctx`` with the mission's settings on the site's
    roadmap (``roadmap``, else :func:`mission_roadmap`: built before the workers fork, so
    that they share it), and the retry policy below."""
    m = prep.mission
    budget = m.planning.route_time_budget_s  # None: no wall-clock cap
    towing = m.mode == "trailer_ablation"
    if roadmap is None:
        roadmap = mission_roadmap(prep, ctx)

    def route(p: Prepared, a: Pose, b: Pose) -> Route:
        # First the roadmap shared by all legs (RRT* when its graph joins no path). A leg that
        # finds no route, or whose tracking simulation fails, is planned again by RRT* with
        # another seed and twice the search (twice at most): RRT* is randomised, and another
        # draw often finds a path that a pure-pursuit tracker follows better. The first route
        # that is feasible and verified wins; else the first feasible one; else the last.
        tries = []
        for attempt in range(3):
            res = plan_route(
                ctx,
                LocalPose(*a),
                LocalPose(*b),
                p.vehicle,
                towing=towing,
                comms=m.comms.kind,
                payload_kg=m.machines.vehicle_payload_kg,
                margin_m=m.safety.obstacle_margin_m,
                # no wall-clock cap unless the user set one: the iteration cap decides
                time_budget_s=None if budget is None else budget * 2**attempt,
                max_iterations=m.planning.route_max_iterations * 2**attempt,
                seed=m.planning.seed + 1 + 1000 * attempt,
                simulate=m.planning.verify,
                roadmap=roadmap if attempt == 0 else None,
            )
            tries.append(res)
            if res.feasible and (res.verified or not m.planning.verify):
                return res
            if any(v.constraint in _COMMS for v in res.violations):
                break  # a pose out of comms range: another seed will not help
        return next((r for r in tries if r.feasible), tries[-1])

    return route
