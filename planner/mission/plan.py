"""Planning a mission end to end.

Stages, data flowing one way: prepare (:mod:`~planner.mission.prepare`: site, terrain,
machines, arm mounting, every point in the local frame, stop candidates) → schedule
(:mod:`~planner.mission.scheduler`: trips and order on estimated travel times, then the stop of
each point by a Viterbi pass over its candidates) → route the schedule's legs
(:mod:`~planner.mission.legs`) and schedule again on the routed times until the schedule keeps
to routed legs (:mod:`~planner.mission.rounds`) → list the arm moves of every cycle of the final
schedule (:mod:`~planner.mission.jobs`) and plan the distinct ones
(``planner.trajectory.plan_move``, cached) → assemble the cycles and the timeline, attribute the
binding constraint (:mod:`~planner.mission.assembly`) → verdict. Legs and arm moves are planned
in worker processes (:mod:`~planner.mission.pool`) when there are enough of them.

A plan is ``feasible`` when every leg has a route and every cycle could be planned;
``verified`` when in addition every route and every arm move passed its forward simulation.
Infeasibility is an answer, not an exception: :attr:`MissionPlan.violations` says which point,
leg or move failed and why.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from pydantic import JsonValue

from planner.errors import InfeasibleError, InputError, Violation
from planner.machines import ArmModel, load_arm
from planner.mission.assembly import VERIFY_ONLY, Assembly, assemble_timeline, binding_of
from planner.mission.cycle import (
    CycleResult,
    MoveCache,
    MoveRequest,
    MoveStore,
    PendingMoves,
    PlannedMove,
    auger_geometry,
    plan_auger_cycle_moves,
)
from planner.mission.jobs import CycleJob, assemble_job, cycle_job, move_violations
from planner.mission.legs import (
    LegPlan,
    Router,
    calibrate_estimator,
    default_router,
    mission_roadmap,
    routable_stops,
    travel_matrix,
)
from planner.mission.merit import figures_of_merit_of
from planner.mission.moves import MoveKeeper
from planner.mission.pool import mission_pool
from planner.mission.poses import StopPose, load_mount
from planner.mission.prepare import Prepared, prepare_mission
from planner.mission.reach import keep_points, no_stop_cause
from planner.mission.results import (
    ActivityRecord,
    BindingRecord,
    LegRecord,
    MeritRecord,
    MoveRecord,
    PlanDocument,
    SampleRecord,
    ScheduleCheckRecord,
    StopRecord,
    TripRecord,
)
from planner.mission.rounds import route_rounds, schedule_check
from planner.mission.scheduler import Schedule, TravelEstimator, choose_stops, schedule_trips
from planner.mission.schema import Mission
from planner.mission.timeline import Activity, Timeline
from planner.routing import prepare_site
from planner.routing.roadmap_cache import save_memo

__all__ = [
    "MissionPlan",
    "MoveStore",
    "Progress",
    "ProgressCallback",
    "plan_arm_move",
    "plan_auger_cycle",
    "plan_mission",
]

FloatArray = NDArray[np.float64]


class Progress(Protocol):
    """``progress(stage, done, total)``: ``stage`` starts (counts None), or ``done`` of
    ``total`` items of it are finished (``"routing"``: legs routed; ``"arm moves"``: distinct
    moves planned). ``planner.cli.progress.StageProgress`` is one."""

    def __call__(self, stage: str, done: int | None = None, total: int | None = None) -> None: ...


ProgressCallback = Progress | Callable[[str], None]
"""What ``plan_mission(progress=)`` takes: a :class:`Progress`, or a callback of the stage name
alone (called once per stage, as before the counts existed)."""


def _progress_of(progress: ProgressCallback | None) -> Progress:
    """``progress`` as a :class:`Progress`; a one-argument callback hears each stage once."""
    if progress is None:
        return _silent
    try:
        inspect.signature(progress).bind("stage", 0, 0)
    except (TypeError, ValueError):  # takes the stage name alone (or hides its signature)
        heard: set[str] = set()
        by_name: Callable[[str], None] = progress

        def stages(stage: str, done: int | None = None, total: int | None = None) -> None:
            if stage not in heard:
                heard.add(stage)
                by_name(stage)

        return stages
    counting: Progress = progress  # type: ignore[assignment]
    return counting


def _silent(stage: str, done: int | None = None, total: int | None = None) -> None:
    pass


@dataclass
class MissionPlan:
    """The plan of a mission (:meth:`to_json` is plan.json, see :mod:`~planner.mission.results`).

    Attributes:
        mission: the mission planned.
        feasible: every leg routed and every cycle planned.
        verified: feasible, and every route and arm move verified by forward simulation.
        total_duration_s: end of the last activity, s.
        trips, samples: a record per trip and per sample, in mission time order.
        timeline: every activity, back to back.
        legs: every drive leg, in order.
        moves: the distinct arm moves, by cache key.
        violations: everything that failed.
        binding_constraint: infeasible: the constraint that failed first; feasible: the limit
            that binds over the largest share of the planned motion time (``"arm:<limit>"``
            from the trajectory stage, ``"drive:<speed limit>"`` from the routing stage's speed
            profile, e.g. ``"drive:steering"``); fixed service times are not limits and are left
            out. ``binding_where`` says where and the share of the mission time.
        schedule: the trips as scheduled, after the re-scheduling on routed times (None when
            planning stopped before scheduling).
        stage_time_s: wall time per stage (``prepare``, ``schedule``, ``routing`` (its rounds
            of re-scheduling included), ``timeline``; ``total``), s, and ``<stage>_cpu`` the
            CPU time of this process in it; ``arm_moves`` / ``arm_moves_cpu`` sum the wall /
            CPU time of planning each distinct arm move in whichever process planned it,
            ``arm_moves_wait`` the wall time after they were submitted until every move was
            planned and assembled.
        cache: ``hits`` and ``misses`` of the arm-move cache, ``estimator_calls`` of the
            travel-time estimator.
        stops: the vehicle stop of each point, by point id.
        schedule_check: the schedule's estimated cost against its routed legs (None when
            planning stopped before routing).
        prepared: the prepared mission (site, machines) the plan was made from.
    """

    mission: Mission
    feasible: bool
    verified: bool
    total_duration_s: float
    trips: list[TripRecord]
    samples: list[SampleRecord]
    timeline: Timeline
    legs: list[LegPlan]
    moves: dict[str, PlannedMove]
    violations: list[Violation]
    binding_constraint: str | None
    binding_where: str
    schedule: Schedule | None
    stage_time_s: dict[str, float]
    cache: dict[str, int]
    stops: dict[str, StopRecord]
    schedule_check: ScheduleCheckRecord | None = None
    prepared: Prepared | None = field(default=None, repr=False)

    @property
    def activities(self) -> list[Activity]:
        """The timeline's activities."""
        return self.timeline.activities

    @property
    def samples_per_hour(self) -> float:
        """Samples taken per hour of mission time (0 when nothing is planned), 1/h."""
        return figures_of_merit_of(self).samples_per_hour

    def figures_of_merit(self) -> MeritRecord:
        """Samples per hour and the time by activity kind (:mod:`~planner.mission.merit`)."""
        fom = figures_of_merit_of(self)
        return MeritRecord(
            samples=fom.samples,
            duration_s=fom.duration_s,
            samples_per_hour=fom.samples_per_hour,
            time_by_kind_s=fom.time_by_kind_s,
            share_by_kind=fom.share_by_kind,
        )

    def document(self) -> PlanDocument:
        """plan.json as a typed document."""
        m = self.mission
        return PlanDocument(
            mission=m.name,
            mode=m.mode,
            feasible=self.feasible,
            verified=self.verified,
            total_duration_s=self.total_duration_s,
            binding_constraint=self.binding_constraint,
            binding_where=self.binding_where,
            schedule_method=None if self.schedule is None else self.schedule.method,
            estimated_cost_s=None if self.schedule is None else self.schedule.cost_s,
            schedule_check=self.schedule_check,
            figures_of_merit=self.figures_of_merit(),
            trips=self.trips,
            samples=self.samples,
            legs=[_leg_record(leg) for leg in self.legs],
            stops=self.stops,
            activities=[
                ActivityRecord(
                    kind=a.kind,
                    start_s=a.start_s,
                    end_s=a.end_s,
                    trip=a.trip,
                    sample_id=a.sample_id,
                    verified=a.verified,
                    label=a.label,
                    trajectory=a.ref or None,
                    detail=a.detail or None,
                )
                for a in self.timeline.activities
            ],
            moves={key: _move_record(key, mv) for key, mv in self.moves.items()},
            violations=self.violations,
            stage_time_s=self.stage_time_s,
            cache=self.cache,
        )

    def to_json(self) -> dict[str, JsonValue]:
        """plan.json: feasible, total_duration_s, trips, samples, activities, violations ..."""
        return self.document().to_json()


def _leg_record(leg: LegPlan) -> LegRecord:
    return LegRecord(
        index=leg.index,
        trip=leg.trip,
        from_=leg.from_id,
        to=leg.to_id,
        duration_s=leg.duration_s,
        estimate_s=leg.estimate_s,
        length_m=leg.length_m,
        feasible=leg.feasible,
        verified=leg.verified,
        reason=leg.reason,
        search_stopped_by=None if leg.route is None else leg.route.stopped_by,
        trajectory=f"trajectories/leg_{leg.index:03d}.csv",
    )


def _move_record(key: str, mv: PlannedMove) -> MoveRecord:
    res = mv.result
    return MoveRecord(
        kind=mv.kind,
        label=mv.label,
        duration_s=mv.duration_s,
        verified=mv.verified,
        max_voltage_V=[float(v) for v in res.max_voltage_V],
        max_current_A=[float(v) for v in res.max_current_A],
        binding=None
        if res.binding is None
        else BindingRecord(
            constraint=res.binding.constraint,
            joint=res.binding.joint,
            time_s=res.binding.time_s,
            until_s=res.binding.until_s,
            share=res.binding.share,
        ),
        trajectory=f"trajectories/move_{key}.csv",
        contact={k: v for k, v in mv.contact.items()} if mv.contact else None,
    )


# --------------------------------------------------------------------------- one move, one cycle


def plan_arm_move(
    arm: ArmModel | str,
    q_from: FloatArray,
    q_to: FloatArray,
    payload_kg: float = 0.0,
    method: str = "toppra",
    verify: bool = True,
    cache: MoveCache | None = None,
    headroom: float = 0.1,
) -> PlannedMove:
    """Plan one arm move (for controllers): time-optimal, verified, cached when ``cache`` given.

    Args:
        arm: an arm model or a bundled name / path.
        q_from, q_to: joint positions, shape (n,), m|rad.
        payload_kg: payload at the tool, kg.
        method: the trajectory method (``planner.trajectory.METHODS``).
        verify: check the move by forward simulation.
        cache: a move cache to reuse (its own arm, method and settings then apply).
        headroom: share of the voltage and current limits kept in reserve.
    """
    model = load_arm(arm) if isinstance(arm, str) else arm
    c = cache or MoveCache(model, method, verify, headroom)
    return c.plan(
        "arm_move", "move", np.asarray(q_from, float), np.asarray(q_to, float), payload_kg
    )


def plan_auger_cycle(
    mission: Mission,
    point_id: str | None = None,
    slot: int = 0,
    cache: MoveCache | None = None,
) -> CycleResult:
    """Plan the auger cycle of one point of an auger mission alone (tool ``slot``, 0-based).

    Raises:
        InputError: not an auger mission, unknown point, depth beyond the arm.
        InfeasibleError: soil beyond the auger's motors.
    """
    if mission.mode != "onboard_auger":
        raise InputError("plan_auger_cycle needs an onboard_auger mission")
    pt = (
        mission.points[0]
        if point_id is None
        else next((p for p in mission.points if p.id == point_id), None)
    )
    if pt is None:
        raise InputError(
            f"no point {point_id!r}", f"points are {', '.join(p.id for p in mission.points)}"
        )
    arm = load_arm(mission.machines.arm or "auger_arm", mission.machines.arm_overrides or None)
    mount = load_mount(arm, mission.mount, mission.auger.drill_position_m)
    geom = auger_geometry(arm, mission.auger, mission.safety, float(mount.origin_m[2]))
    torque, thrust = pt.soil_loads()
    c = cache or MoveCache(
        arm, mission.planning.trajectory_method, mission.planning.verify, mission.planning.headroom
    )
    return plan_auger_cycle_moves(
        c, geom, slot, pt.depth_m, torque, thrust, mission.auger, where=f"point {pt.id}"
    )


# --------------------------------------------------------------------------- the mission


class _Stages:
    """Wall and CPU time of the planning stages (``MissionPlan.stage_time_s``)."""

    def __init__(self) -> None:
        self.times: dict[str, float] = {}
        self.t0 = time.perf_counter()

    def start(self) -> tuple[float, float]:
        return time.perf_counter(), time.process_time()

    def stop(self, name: str, started: tuple[float, float], cpu: bool = True) -> None:
        self.times[name] = time.perf_counter() - started[0]
        if cpu:
            self.times[f"{name}_cpu"] = time.process_time() - started[1]


def _no_stop_violations(prep: Prepared) -> list[Violation]:
    out = []
    for s in prep.stops:
        if not s.candidates:
            constraint, message = no_stop_cause(prep, s)  # e.g. beyond the radio range
            out.append(Violation(constraint, f"point {s.point_id}", message))
    return out


def _trip_service_s(mission: Mission) -> float:
    """Fixed service time of every trip (unload; auger: and the tool and liner change), s."""
    if mission.mode == "onboard_auger":
        return mission.service.unload_s + mission.service.tool_liner_change_s
    return mission.service.unload_s


def _schedule(prep: Prepared) -> tuple[Schedule, dict[int, StopPose], TravelEstimator]:
    """The trips, the chosen stop of each point index, and the travel-time estimator."""
    mission = prep.mission
    est = calibrate_estimator(prep)
    T = travel_matrix(prep, est, 4 if len(mission.points) <= 30 else 2)
    overhead = _trip_service_s(mission)
    sched = schedule_trips(T, mission.samples_per_trip, overhead, mission.planning.exact_max_points)
    chosen: dict[int, StopPose] = {}
    for trip in sched.trips:
        picks, _ = choose_stops(
            prep.base_pose, [[c.pose for c in prep.stops[i].candidates] for i in trip], est
        )
        for i, k in zip(trip, picks, strict=True):
            chosen[i] = prep.stops[i].candidates[k]
    return sched, chosen, est


def _job_violation(exc: InputError | InfeasibleError, pid: str) -> Violation:
    if isinstance(exc, InfeasibleError):
        return Violation(exc.constraint, f"point {pid}", exc.message)
    return Violation("arm_reach", f"point {pid}", str(exc))


def plan_mission(
    mission: Mission,
    router: Router | None = None,
    progress: ProgressCallback | None = None,
    workers: int | None = None,
    move_store: MoveStore | None = None,
    keeper: MoveKeeper | None = None,
) -> MissionPlan:
    """Plan a mission end to end (see the module docstring).

    Args:
        mission: a validated mission (:func:`~planner.mission.load_mission`).
        router: ``router(prepared, start_pose, goal_pose) -> Route`` (poses (x_m, y_m,
            yaw_rad) in the site frame); default: ``planner.routing.plan_route`` with the
            mission's margins, comms, budget and seed, retried with other seeds
            (:func:`~planner.mission.legs.default_router`).
        progress: ``progress(stage)`` as each stage starts (``"scheduling"``, ``"arm moves"``,
            ``"routing"``) and ``progress(stage, done, total)`` as legs are routed and
            distinct arm moves finish (:class:`Progress`); a callback that takes the stage
            name alone is called once per stage.
        workers: worker processes that route the legs and plan the distinct arm moves
            (None: one per CPU, at most 4; 1: everything in this process, which otherwise
            mostly waits). Each leg and each move is planned alone from its own inputs, so the
            plan is the same for any number.
        move_store: a mapping to keep the planned arm moves in; pass the same one to several
            plans (a batch, a re-plan) to reuse identical moves (keys name the arm model,
            the settings, start, goal, payload and load).
        keeper: arm moves kept on disk (:class:`~planner.mission.kept_moves.KeptMoves`; None:
            none): a move kept there is loaded instead of planned, and every move planned is
            kept there. The plan is the same with or without.

    Raises:
        InputError: bad input found while preparing (see :func:`prepare_mission`).
    """
    say = _progress_of(progress)
    st = _Stages()
    t = st.start()
    prep = prepare_mission(mission)
    roadmap = None
    if router is None:  # keep only the stops the router accepts as a start or a goal
        site_ctx = prepare_site(prep.site, prep.terrain)
        prep.stops = routable_stops(prep, site_ctx)
        roadmap = mission_roadmap(prep, site_ctx)
        router = default_router(prep, site_ctx, roadmap)
    st.stop("prepare", t)
    violations = _no_stop_violations(prep)
    keep = [i for i, s in enumerate(prep.stops) if s.candidates]
    if not keep:
        st.times["total"] = time.perf_counter() - st.t0
        return _infeasible(prep, violations, st.times)
    if violations:  # plan the points that have a stop; the others stay listed as violations
        prep = keep_points(prep, keep)
        mission = prep.mission

    say("scheduling")
    t = st.start()
    sched, chosen, est = _schedule(prep)
    st.stop("schedule", t)

    # Route the schedule's legs and re-schedule on the routed times (planner.mission.rounds),
    # then the arm cycles of the final schedule; the pool's workers route each round's legs
    # and plan the distinct arm moves, each job from its own inputs.
    say("routing")
    t = st.start()
    cache = MoveCache(
        prep.arm,
        mission.planning.trajectory_method,
        mission.planning.verify,
        mission.planning.headroom,
        store={} if move_store is None else move_store,
        keeper=keeper,
    )
    service_s = _trip_service_s(mission)
    # with kept moves, the workers import the trajectory planner only if a move is not kept
    legs_n = len(mission.points) + len(sched.trips)
    pool = mission_pool(workers, cache, legs_n, prep, router, preload=keeper is None)
    early: list[PendingMoves] = []

    def queue_moves() -> None:
        # The arm moves of the first schedule go to the pool behind the first round's legs,
        # so the workers plan them while this process re-schedules (a move depends on the
        # point and its tool slot, not on the route); the final schedule's jobs, below, add
        # the moves a re-scheduling changed and report the points that cannot be served.
        reqs: list[MoveRequest] = []
        for trip in sched.trips:
            for slot, i in enumerate(trip):
                try:
                    reqs.extend(cycle_job(prep, cache, i, slot, chosen[i]).requests)
                except (InfeasibleError, InputError):
                    continue
        early.append(cache.submit(reqs, pool))

    try:
        outcome = route_rounds(
            prep,
            sched,
            chosen,
            est,
            router,
            service_s,
            pool,
            lambda k, n: say("routing", k, n),
            queued=queue_moves if pool is not None else None,
        )
        sched, legs = outcome.schedule, outcome.legs
        violations.extend(v for leg in legs if (v := leg.violation(mission.planning.verify)))
        st.stop("routing", t)

        say("arm moves")
        t_moves = st.start()
        ids = [p.id for p in mission.points]
        jobs: dict[int, CycleJob] = {}
        for trip in sched.trips:
            for slot, i in enumerate(trip):
                try:
                    jobs[i] = cycle_job(prep, cache, i, slot, chosen[i])
                except (InfeasibleError, InputError) as exc:
                    violations.append(_job_violation(exc, ids[i]))
        requests = [r for job in jobs.values() for r in job.requests]
        pending = cache.submit(
            requests, pool, lambda k, n: say("arm moves", k, n), early[0] if early else None
        )
        st.stop("arm_moves_submit", t_moves, cpu=False)
        t_wait = time.perf_counter()
        if pending.futures:
            say("arm moves", 0, len(pending.futures))
        cache.collect(pending, lambda k, n: say("arm moves", k, n))
        wait_s = time.perf_counter() - t_wait
    finally:
        if pool is not None:  # (on an error: drop the jobs not started yet)
            pool.shutdown(cancel_futures=True)
    if roadmap is not None:  # the edges the legs priced (the workers' too: shared memory)
        save_memo(roadmap)
    t_assemble = time.perf_counter()
    cycles: dict[int, CycleResult] = {}
    for i, job in jobs.items():
        try:
            cycles[i] = assemble_job(prep, cache, job)
        except (InfeasibleError, InputError) as exc:
            violations.append(_job_violation(exc, ids[i]))
    for i, cyc in cycles.items():
        for mv in cyc.moves:
            if (mv.result.simulated and not mv.verified) or mv.contact.get("violated"):
                violations.extend(move_violations(mv, ids[i]))
    st.times["arm_moves"] = cache.plan_time_s
    st.times["arm_moves_cpu"] = cache.cpu_time_s
    st.times["arm_moves_wait"] = wait_s + (time.perf_counter() - t_assemble)

    t = st.start()
    asm = assemble_timeline(prep, sched, legs, cycles)
    st.stop("timeline", t, cpu=False)
    st.times["total"] = time.perf_counter() - st.t0
    plan = _verdict(prep, sched, chosen, legs, cycles, asm, violations, st.times, cache, est.calls)
    plan.schedule_check = schedule_check(outcome, service_s)
    return plan


def _verdict(
    prep: Prepared,
    sched: Schedule,
    chosen: dict[int, StopPose],
    legs: list[LegPlan],
    cycles: dict[int, CycleResult],
    asm: Assembly,
    violations: list[Violation],
    stage_time_s: dict[str, float],
    cache: MoveCache,
    estimator_calls: int,
) -> MissionPlan:
    feasible = not any(v.constraint not in VERIFY_ONLY for v in violations)
    verified = (
        feasible
        and not violations
        and all(leg.verified for leg in legs)
        and all(c.verified for c in cycles.values())
    )
    binding, where = binding_of(violations, asm)
    ids = [p.id for p in prep.mission.points]
    return MissionPlan(
        mission=prep.mission,
        feasible=feasible,
        verified=verified,
        total_duration_s=asm.timeline.now_s,
        trips=asm.trips,
        samples=asm.samples,
        timeline=asm.timeline,
        legs=legs,
        moves=asm.moves,
        violations=violations,
        binding_constraint=binding,
        binding_where=where,
        schedule=sched,
        stage_time_s=stage_time_s,
        cache={"hits": cache.hits, "misses": cache.misses, "estimator_calls": estimator_calls},
        stops={ids[i]: _stop_record(prep, chosen[i]) for i in chosen},
        prepared=prep,
    )


def _stop_record(prep: Prepared, stop: StopPose) -> StopRecord:
    lon, lat = prep.site.frame.to_lonlat(stop.x_m, stop.y_m)
    lon_f, lat_f = float(lon), float(lat)
    return StopRecord(
        lon_deg=lon_f,
        lat_deg=lat_f,
        heading_deg=prep.site.frame.heading_from_yaw(lon_f, lat_f, stop.yaw_rad),
        x_m=stop.x_m,
        y_m=stop.y_m,
        clearance_points_m=stop.clearance_points_m,
        clearance_obstacles_m=stop.clearance_obstacles_m,
    )


def _infeasible(
    prep: Prepared, violations: list[Violation], stage_time_s: dict[str, float]
) -> MissionPlan:
    """The plan of a mission that stopped before scheduling."""
    return MissionPlan(
        mission=prep.mission,
        feasible=False,
        verified=False,
        total_duration_s=0.0,
        trips=[],
        samples=[],
        timeline=Timeline(),
        legs=[],
        moves={},
        violations=violations,
        binding_constraint=violations[0].constraint,
        binding_where=violations[0].where,
        schedule=None,
        stage_time_s=stage_time_s,
        cache={},
        stops={},
        prepared=prep,
    )
