"""Routing rounds: the schedule re-optimised on routed travel times.

The scheduler orders trips on estimated travel times (free-space curves timed on level ground,
:func:`~planner.mission.legs.calibrate_estimator`); obstacles and slopes make the routed legs
slower, and not alike, so a schedule optimal on estimates need not be on routes. Policy:

1. route the legs of the schedule (:func:`~planner.mission.legs.route_leg`; the pool's workers
   route them when there is a pool);
2. schedule again on a matrix that holds the routed time of every pair routed so far (a leg
   that found no route costs :data:`UNROUTABLE_S`) and, for the pairs not routed yet, their
   estimate scaled by the median routed / estimated ratio so far; the vehicle stops stay;
3. repeat until the schedule is unchanged or needs no leg not routed yet, at most
   :data:`ROUTE_ROUNDS` rounds;
4. keep, of the schedules whose legs were all routed, the one of least routed cost (the first
   one on a tie). Its ``cost_s`` is then its routed cost.

Each leg is routed alone from its own inputs, so the outcome does not depend on how many
processes route them.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping
from concurrent.futures import Executor
from dataclasses import dataclass, replace

import numpy as np

from planner.mission.legs import LegPlan, Router, route_leg
from planner.mission.pool import route_job
from planner.mission.poses import StopPose
from planner.mission.prepare import Pose, Prepared
from planner.mission.results import LegErrorRecord, ScheduleCheckRecord
from planner.mission.scheduler import Schedule, schedule_trips

__all__ = [
    "ROUTE_ROUNDS",
    "UNROUTABLE_S",
    "RoutedSchedule",
    "route_rounds",
    "schedule_check",
    "schedule_legs",
]

ROUTE_ROUNDS = 4
"""Most rounds of routing the schedule's legs and re-scheduling on the routed times (assumed:
on the bundled missions the schedule settles in 2–3 rounds; each round routes only new legs)."""
UNROUTABLE_S = 1e6
"""Travel time the re-scheduling gives a leg that found no route (so it avoids it), s."""

LegEnds = tuple[tuple[str, Pose], tuple[str, Pose]]
"""(point id or "base", pose) of a leg's start and of its end."""


@dataclass(frozen=True)
class RoutedSchedule:
    """The outcome of the routing rounds.

    Attributes:
        schedule: the schedule kept; ``cost_s`` is its routed cost (travel + per-trip service).
        legs: its legs, in order, routed.
        rounds: rounds run (1: the first schedule was routed only).
        first_cost_s: the estimated cost of the first schedule (on estimated times), s.
    """

    schedule: Schedule
    legs: list[LegPlan]
    rounds: int
    first_cost_s: float


def schedule_legs(
    prep: Prepared, sched: Schedule, chosen: Mapping[int, StopPose]
) -> list[tuple[int, LegEnds]]:
    """(trip, ends) of every leg of ``sched``, in order: base → the trip's points → base."""
    ids = [p.id for p in prep.mission.points]
    out: list[tuple[int, LegEnds]] = []
    for ti, trip in enumerate(sched.trips):
        seq = [("base", prep.base_pose), *((ids[i], chosen[i].pose) for i in trip)]
        seq.append(("base", prep.base_pose))
        out.extend((ti, (a, b)) for a, b in itertools.pairwise(seq))
    return out


def route_rounds(
    prep: Prepared,
    sched: Schedule,
    chosen: Mapping[int, StopPose],
    est: Callable[[Pose, Pose], float],
    router: Router,
    overhead_s: float,
    pool: Executor | None = None,
    progress: Callable[[int, int], None] | None = None,
    queued: Callable[[], object] | None = None,
) -> RoutedSchedule:
    """Route ``sched`` and re-schedule on routed times (module docstring).

    Args:
        sched: the first schedule (on estimated times); chosen: the stop of each point index.
        est: the scheduler's travel-time estimator, s.
        router: routes a leg in this process.
        overhead_s: the per-trip service time of the schedule's cost, s.
        pool: a pool from :func:`~planner.mission.pool.mission_pool` (its workers route with
            the router they inherited), or None to route here.
        progress: ``progress(done, total)`` as the legs of a round are routed.
        queued: called once, when the first round's legs are queued in ``pool`` (the caller
            queues other work behind them, so the workers never wait for this process), or
            before the first round is routed here.
    """
    tell = progress or (lambda _done, _total: None)
    mission = prep.mission
    n_pts = len(mission.points)
    poses = [prep.base_pose] + [chosen[i].pose for i in range(n_pts)]
    routed: dict[tuple[Pose, Pose], LegPlan] = {}
    tried: list[tuple[float, int, Schedule]] = []  # (routed cost, round, schedule)
    first_cost_s = sched.cost_s
    rounds = 0
    while True:
        rounds += 1
        ends = [(a[1], b[1]) for _ti, (a, b) in schedule_legs(prep, sched, chosen)]
        need = [ab for ab in dict.fromkeys(ends) if ab not in routed]
        if need:
            tell(0, len(need))
        if pool is not None and len(need) > 1:
            futures = [pool.submit(route_job, a, b, est(a, b)) for a, b in need]
            if queued is not None and rounds == 1:
                queued()
            for k, (key, fut) in enumerate(zip(need, futures, strict=True)):
                routed[key] = fut.result()
                tell(k + 1, len(need))
        else:
            if queued is not None and rounds == 1:
                queued()
            for k, (a, b) in enumerate(need):
                routed[(a, b)] = route_leg(prep, 0, 0, (("", a), ("", b)), est(a, b), router)
                tell(k + 1, len(need))
        cost = sum(_routed_s(routed[ab]) for ab in ends)
        tried.append((cost + overhead_s * len(sched.trips), rounds, sched))
        if rounds >= ROUTE_ROUNDS or not need:
            break
        # Pairs not routed yet: their estimate scaled by the median routed / estimated ratio of
        # the legs routed so far (the estimator knows neither obstacles nor slopes).
        ratios = [
            leg.duration_s / leg.estimate_s
            for leg in routed.values()
            if leg.feasible and leg.estimate_s > 0.0
        ]
        scale = float(np.median(ratios)) if ratios else 1.0
        T = np.zeros((n_pts + 1, n_pts + 1))
        for i, j in itertools.permutations(range(n_pts + 1), 2):
            hit = routed.get((poses[i], poses[j]))
            T[i, j] = scale * est(poses[i], poses[j]) if hit is None else _routed_s(hit)
        again = schedule_trips(
            T, mission.samples_per_trip, overhead_s, mission.planning.exact_max_points
        )
        same = again.trips == sched.trips
        sched = again
        if same:
            break
    best_cost, _r, best = min(tried, key=lambda x: (x[0], x[1]))
    if best.trips != sched.trips or not math.isclose(best_cost, sched.cost_s):
        sched = Schedule(best.trips, best_cost, best.method)
    legs = [
        replace(routed[(a[1], b[1])], index=k, trip=ti, from_id=a[0], to_id=b[0])
        for k, (ti, (a, b)) in enumerate(schedule_legs(prep, sched, chosen))
    ]
    return RoutedSchedule(sched, legs, rounds, first_cost_s)


def _routed_s(leg: LegPlan) -> float:
    """The leg's time for the re-scheduling: routed, or :data:`UNROUTABLE_S` without a route."""
    return leg.duration_s if leg.feasible else UNROUTABLE_S


def schedule_check(outcome: RoutedSchedule, overhead_s: float) -> ScheduleCheckRecord | None:
    """The schedule's estimate against its routed, verified legs (None without legs)."""
    legs = outcome.legs
    if not legs:
        return None
    sched = outcome.schedule
    service = len(sched.trips) * overhead_s
    estimated = sum(leg.estimate_s for leg in legs) + service
    verified = sum(leg.duration_s for leg in legs) + service
    errs = [abs(leg.duration_s / leg.estimate_s - 1.0) for leg in legs if leg.estimate_s > 0.0]
    gap = verified - sched.cost_s
    return ScheduleCheckRecord(
        first_estimated_cost_s=outcome.first_cost_s,
        rounds=outcome.rounds,
        estimated_cost_s=sched.cost_s,
        estimated_legs_cost_s=estimated,
        verified_cost_s=verified,
        gap_s=gap,
        gap_fraction=gap / sched.cost_s if sched.cost_s > 0.0 else 0.0,
        leg_error=LegErrorRecord(
            median=float(np.median(errs)) if errs else 0.0,
            max=float(np.max(errs)) if errs else 0.0,
        ),
    )
