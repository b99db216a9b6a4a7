"""Mission planning: load a mission file, plan it end to end, write the outputs.

Stages, data flowing one way: load and validate the file → prepare (site, terrain, machines,
arm mounting, every point in the local frame, stop candidates) → schedule (trips and order on
estimated travel times, then the stop of each point by a Viterbi pass over its candidates) →
route the schedule's legs (``planner.routing.plan_route``) and schedule again on the routed
times until the schedule keeps to routed legs (at most ``ROUTE_ROUNDS`` rounds; the schedule of
least routed cost is kept) → list the arm moves of every cycle and plan the distinct ones
(``planner.trajectory.plan_move``, cached) → assemble the cycles and the timeline → verdict.
Legs and arm moves are planned in worker processes when there are enough of them.

A plan is ``feasible`` when every leg has a route and every cycle could be planned;
``verified`` when in addition every route and every arm move passed its forward simulation.
Infeasibility is an answer, not an exception: :attr:`MissionPlan.violations` says which point,
leg or move failed and why.
"""

from __future__ import annotations

import copy
import importlib
import itertools
import math
import multiprocessing as mp
import os
import shutil
import threading
import time
from collections.abc import Callable, Mapping
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ValidationError

from planner.errors import InfeasibleError, InputError
from planner.machines import ArmModel, VehicleModel, load_arm, load_vehicle, read_yaml
from planner.machines.paths import PathError, resolve_parent
from planner.mission.cycle import (
    AblationGeometry,
    AugerGeometry,
    CycleResult,
    DrillSteady,
    MoveCache,
    MoveRequest,
    PlannedMove,
    ablation_cycle_requests,
    assemble_cycle,
    auger_cycle_requests,
    auger_geometry,
    check_auger_motor,
    check_auger_point,
    plan_ablation_cycle_moves,
    plan_auger_cycle_moves,
    solve_ik,
)
from planner.mission.poses import (
    ArmMount,
    StopPose,
    StopSearch,
    check_point_on_site,
    load_mount,
    stop_candidates,
)
from planner.mission.scheduler import Schedule, TravelEstimator, choose_stops, schedule_trips
from planner.mission.schema import Mission
from planner.mission.timeline import Timeline
from planner.routing.site import Site, load_site
from planner.routing.terrain import Terrain, flat_terrain, load_terrain

__all__ = [
    "LegPlan",
    "MissionError",
    "MissionPlan",
    "Prepared",
    "load_mission",
    "plan_arm_move",
    "plan_auger_cycle",
    "plan_mission",
    "prepare_mission",
    "write_outputs",
]

FloatArray = NDArray[np.float64]
Pose = tuple[float, float, float]


class MissionError(InputError):
    """A mission file that cannot be used.

    Attributes:
        file: the mission file.
        field: dotted path of the failing field ("" for the whole file).
    """

    def __init__(self, file: str, field: str, message: str, hint: str = "") -> None:
        self.file = file
        self.field = field
        where = f"{file}: {field}" if field else file
        super().__init__(f"{where}: {message}", hint)


# --------------------------------------------------------------------------- loading


def _set_path(data: dict[str, Any], dotted: str, value: Any, origin: str) -> None:
    # Missing keys are created: the schema then says whether the field exists.
    try:
        node, key = resolve_parent(data, dotted, create=True, item_keys=("id",))
    except PathError as exc:
        raise MissionError(origin, dotted, exc.message, exc.hint) from exc
    if isinstance(node, list):
        node[int(key)] = value
    else:
        node[str(key)] = value


def _model_at(loc: tuple[Any, ...]) -> type[BaseModel] | None:
    model: Any = Mission
    for part in loc:
        if isinstance(part, int):
            continue
        if not (isinstance(model, type) and issubclass(model, BaseModel)):
            return None
        f = model.model_fields.get(str(part))
        if f is None:
            return None
        model = _inner_model(f.annotation)
    return model if isinstance(model, type) and issubclass(model, BaseModel) else None


def _inner_model(annotation: Any) -> Any:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()) or ():
        inner = _inner_model(arg)
        if inner is not None:
            return inner
    return None


def format_mission_errors(exc: ValidationError) -> tuple[str, str]:
    """(first failing field path, one line per problem with allowed keys/values)."""
    lines = []
    first = ""
    for err in exc.errors():
        loc = tuple(err["loc"])
        # drop pydantic's union-branch names (e.g. "ExplicitSoil", "literal['dry_normal'...]")
        clean = tuple(p for p in loc if not (isinstance(p, str) and ("[" in p or p[:1].isupper())))
        path = ".".join(str(p) for p in clean) or "(top level)"
        first = first or path
        msg = str(err["msg"]).removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            parent = _model_at(clean[:-1])
            allowed = sorted(parent.model_fields) if parent is not None else []
            msg = f"unknown field; allowed here: {', '.join(allowed)}"
        elif err["type"] == "missing":
            parent = _model_at(clean[:-1])
            f = parent.model_fields.get(str(clean[-1])) if parent is not None else None
            desc = f" ({f.description})" if f is not None and f.description else ""
            msg = f"required field missing{desc}"
        lines.append(f"{path}: {msg}")
    return first, "; ".join(dict.fromkeys(lines))


def load_mission(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Mission:
    """Read and validate a mission file.

    Relative paths in it (``site.map``, ``site.terrain``, machine files) are resolved against
    the file's folder. ``overrides`` maps dotted paths to values (``{"planning.seed": 3,
    "points.P1.depth_m": 0.12}``; list items by ``id`` or index).

    Raises:
        MissionError: missing file, YAML syntax error (line and column), unknown or missing
            fields (with their path and the allowed keys/values), invalid values.
    """
    p = Path(path)
    try:
        data = read_yaml(p)
    except InputError as exc:
        raise MissionError(str(p), "", exc.message.split(": ", 1)[-1], exc.hint) from exc
    if not isinstance(data, dict):
        raise MissionError(str(p), "", "a mission file must be a mapping at the top level")
    data = copy.deepcopy(data)
    for key, value in (overrides or {}).items():
        _set_path(data, str(key), value, str(p))
    site = data.get("site")
    if isinstance(site, dict):
        for k in ("map", "terrain"):
            v = site.get(k)
            if isinstance(v, str) and not Path(v).is_absolute():
                site[k] = str((p.parent / v).resolve())
    machines = data.get("machines")
    if isinstance(machines, dict):
        for k in ("vehicle", "arm"):
            v = machines.get(k)
            if isinstance(v, str) and (p.parent / v).is_file():
                machines[k] = str((p.parent / v).resolve())
    try:
        return Mission.model_validate(data)
    except ValidationError as exc:
        field_path, text = format_mission_errors(exc)
        raise MissionError(str(p), field_path, text) from exc


# --------------------------------------------------------------------------- preparation


@dataclass
class Prepared:
    """Everything the planner derives from a mission before planning (also for ``check``)."""

    mission: Mission
    site: Site
    terrain: Terrain
    vehicle: VehicleModel
    arm: ArmModel
    mount: ArmMount
    points_xy_m: FloatArray
    base_pose: Pose
    stops: list[StopSearch]
    auger: AugerGeometry | None
    p_work_in_arm_m: FloatArray
    comms_range_m: float


def prepare_mission(mission: Mission) -> Prepared:
    """Load site, terrain and machines; check points; find stop candidates.

    Raises:
        InputError: unreadable site/terrain/model, a point outside the site or on an obstacle,
            a depth beyond the arm, a base outside the site.
    """
    site = load_site(mission.site.map)
    terrain = (
        load_terrain(mission.site.terrain, site) if mission.site.terrain else flat_terrain(site)
    )
    v_over = dict(mission.machines.vehicle_overrides)
    if mission.comms.range_m is not None:
        key = "comms.radio_range_m" if mission.comms.kind == "radio" else "comms.tether_length_m"
        v_over[key] = {"value": mission.comms.range_m, "source": "mission file: comms.range_m"}
    vehicle = load_vehicle(mission.machines.vehicle, v_over or None)
    arm_name = mission.machines.arm or (
        "auger_arm" if mission.mode == "onboard_auger" else "trailer_arm"
    )
    arm = load_arm(arm_name, mission.machines.arm_overrides or None)
    mount = load_mount(arm, mission.mount, mission.auger.drill_position_m)
    lon = np.array([p.lon_deg for p in mission.points])
    lat = np.array([p.lat_deg for p in mission.points])
    x, y = site.frame.to_local(lon, lat)
    pts = np.column_stack([x, y])
    check_point_on_site(site, mission, pts)
    bx, by = site.frame.to_local(mission.base.lon_deg, mission.base.lat_deg)
    bx_f, by_f = float(bx), float(by)
    where = site.where(bx_f, by_f)
    if where.startswith("outside") or where.startswith("inside obstacle"):
        raise InputError(
            f"base at lon {mission.base.lon_deg}, lat {mission.base.lat_deg} is {where}",
            "put the base on open ground inside the site (the staging area)",
        )
    yaw = site.frame.yaw_from_heading(
        mission.base.lon_deg, mission.base.lat_deg, mission.base.heading_deg
    )
    geom: AugerGeometry | None = None
    if mission.mode == "onboard_auger":
        geom = auger_geometry(arm, mission.auger, mission.safety, float(mount.origin_m[2]))
        for i, pt in enumerate(mission.points):
            if pt.depth_m > geom.max_depth_m + 1e-9:
                raise InputError(
                    f"points[{i}] (id {pt.id!r}): depth_m = {pt.depth_m} m is beyond the arm's "
                    f"reach of {geom.max_depth_m:.3f} m below the ground",
                    "sample at most 0.140 m deep (seed 8.1) or change the mounting",
                )
        body_q = np.array([geom.drill_m, geom.surface_q2_m, 0.0])
        from planner.dynamics import RigidBody

        p_work = RigidBody(arm, payload_kg=0.0).p_tool_in_base_m(body_q)
    else:
        # the spot at the nominal reach along x0, on the ground (z0 up, frame {0} at mount z)
        p_work = np.array([mount.work_reach_m, 0.0, -float(mount.origin_m[2])])
    stops = stop_candidates(mission, site, terrain, vehicle, mount, p_work, pts)
    kind = mission.comms.kind
    default_range = (
        vehicle.comms.radio_range_m.v if kind == "radio" else vehicle.comms.tether_length_m.v
    )
    comms_range = mission.comms.range_m or default_range
    return Prepared(
        mission,
        site,
        terrain,
        vehicle,
        arm,
        mount,
        pts,
        (bx_f, by_f, yaw),
        stops,
        geom,
        np.asarray(p_work, float),
        comms_range,
    )


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class LegPlan:
    """One drive leg.

    Attributes:
        index: leg number in the mission (0-based); trip: its trip.
        from_id, to_id: point ids, or "base".
        duration_s: routed (or, when no route was found, estimated) time, s.
        feasible: a route was found; verified: and it passed the tracking simulation.
        length_m: driven length, m (estimate: the Reeds–Shepp/Dubins length).
        route: the routing result (``RouteResult``) or None.
        path_xy_m: sampled path in the local frame, shape (N, 3): x, y, yaw.
        reason: why it failed ("" when feasible).
    """

    index: int
    trip: int
    from_id: str
    to_id: str
    duration_s: float
    feasible: bool
    verified: bool
    length_m: float
    route: Any
    path_xy_m: FloatArray
    reason: str = ""
    estimate_s: float = 0.0


@dataclass
class MissionPlan:
    """The plan of a mission (see :meth:`to_json` for plan.json).

    Attributes:
        feasible: every leg routed and every cycle planned.
        verified: feasible, and every route and arm move verified by forward simulation.
        total_duration_s: end of the last activity, s.
        binding_constraint: infeasible: the constraint that failed first; feasible: the limit
            that binds over the largest share of the planned motion time (``"arm:<limit>"``
            from the trajectory stage, ``"drive:<speed limit>"`` from the routing stage's speed
            profile, e.g. ``"drive:steering"``); fixed service times are not limits and are left
            out. ``binding_where`` says where and the share of the mission time.
        violations: ``{constraint, where, message}`` of everything that failed.
        stage_time_s: wall time per stage (``prepare``, ``schedule``, ``routing``,
            ``timeline``; ``total``), s, and ``<stage>_cpu`` the CPU time of this process in
            it; ``arm_moves`` / ``arm_moves_cpu`` sum the wall / CPU time of planning each
            distinct arm move in whichever process planned it (they overlap the routing when
            worker processes plan them), ``arm_moves_wait`` the wall time after the routing
            until every move was planned and assembled.
    """

    mission: Mission
    feasible: bool
    verified: bool
    total_duration_s: float
    trips: list[dict[str, Any]]
    samples: list[dict[str, Any]]
    timeline: Timeline
    legs: list[LegPlan]
    moves: dict[str, PlannedMove]
    violations: list[dict[str, Any]]
    binding_constraint: str | None
    binding_where: str
    schedule: Schedule | None
    stage_time_s: dict[str, float]
    cache: dict[str, int]
    stops: dict[str, dict[str, float]]
    prepared: Prepared | None = field(default=None, repr=False)

    @property
    def activities(self) -> list[Any]:
        """The timeline's activities."""
        return self.timeline.activities

    def schedule_check(self) -> dict[str, Any] | None:
        """How far the schedule's estimated travel was from the routed, verified legs.

        ``first_estimated_cost_s`` is what the first schedule minimised (travel + per-trip
        service, on estimated times); ``estimated_cost_s`` what the final one minimised, after
        ``rounds`` rounds of re-scheduling on the routed times of the legs routed so far;
        ``estimated_legs_cost_s`` the estimates of the final schedule's legs (chosen stops);
        ``verified_cost_s`` the schedule's legs as routed and simulated + the same service;
        ``gap_s`` = verified − estimated; ``leg_error`` the median and largest relative error
        |routed / estimated − 1| over the legs. None without a schedule or legs.
        """
        if self.schedule is None or not self.legs:
            return None
        m = self.mission
        service = m.service.unload_s + (
            m.service.tool_liner_change_s if m.mode == "onboard_auger" else 0.0
        )
        trips = len(self.schedule.trips)
        est = sum(leg.estimate_s for leg in self.legs) + trips * service
        ver = sum(leg.duration_s for leg in self.legs) + trips * service
        errs = [
            abs(leg.duration_s / leg.estimate_s - 1.0) for leg in self.legs if leg.estimate_s > 0.0
        ]
        return {
            "first_estimated_cost_s": self.stage_time_s.get(
                "first_schedule_cost_s", self.schedule.cost_s
            ),
            "rounds": int(self.stage_time_s.get("schedule_rounds", 1)),
            "estimated_cost_s": self.schedule.cost_s,
            "estimated_legs_cost_s": est,
            "verified_cost_s": ver,
            "gap_s": ver - self.schedule.cost_s,
            "gap_fraction": (ver - self.schedule.cost_s) / self.schedule.cost_s
            if self.schedule.cost_s > 0.0
            else 0.0,
            "leg_error": {
                "median": float(np.median(errs)) if errs else 0.0,
                "max": float(np.max(errs)) if errs else 0.0,
            },
        }

    def to_json(self) -> dict[str, Any]:
        """plan.json: feasible, total_duration_s, trips, samples, activities, violations ..."""
        m = self.mission
        return {
            "mission": m.name,
            "mode": m.mode,
            "feasible": self.feasible,
            "verified": self.verified,
            "total_duration_s": self.total_duration_s,
            "binding_constraint": self.binding_constraint,
            "binding_where": self.binding_where,
            "schedule_method": None if self.schedule is None else self.schedule.method,
            "estimated_cost_s": None if self.schedule is None else self.schedule.cost_s,
            "schedule_check": self.schedule_check(),
            "trips": self.trips,
            "samples": self.samples,
            "legs": [
                {
                    "index": leg.index,
                    "trip": leg.trip,
                    "from": leg.from_id,
                    "to": leg.to_id,
                    "duration_s": leg.duration_s,
                    "estimate_s": leg.estimate_s,
                    "length_m": leg.length_m,
                    "feasible": leg.feasible,
                    "verified": leg.verified,
                    "reason": leg.reason,
                    # "time_budget": the search stopped on wall time, so this leg may differ
                    # from run to run; raise planning.route_time_budget_s to make it repeatable
                    "search_stopped_by": getattr(leg.route, "stopped_by", None),
                    "trajectory": f"trajectories/leg_{leg.index:03d}.csv",
                }
                for leg in self.legs
            ],
            "stops": self.stops,
            "activities": self.timeline.to_json(),
            "moves": {
                key: {
                    "kind": mv.kind,
                    "label": mv.label,
                    "duration_s": mv.duration_s,
                    "verified": mv.verified,
                    "max_voltage_V": [float(v) for v in mv.result.max_voltage_V],
                    "max_current_A": [float(v) for v in mv.result.max_current_A],
                    "binding": None if mv.result.binding is None else mv.result.binding.to_json(),
                    "trajectory": f"trajectories/move_{key}.csv",
                    **({"contact": mv.contact} if mv.contact else {}),
                }
                for key, mv in self.moves.items()
            },
            "violations": self.violations,
            "stage_time_s": self.stage_time_s,
            "cache": self.cache,
        }


# --------------------------------------------------------------------------- routing adapter


def _estimator(prep: Prepared) -> TravelEstimator:
    """A travel-time estimator calibrated on the routing stage's speed profile.

    Free-space Reeds–Shepp (Dubins when towing) paths between seeded random poses on the site are
    timed with ``planner.routing.speed`` (engine power, lateral acceleration, steering rate,
    throttle/brake and shift times, on level ground); a least-squares fit of time = a + L/v +
    c·cusps over them gives the estimator's constants. Obstacles and slopes are not in it: the
    real routes replace the estimates later.
    """
    from planner.routing.curves import dubins, reeds_shepp, sample_segments
    from planner.routing.speed import speed_limits, speed_profile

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


def _travel_matrix(prep: Prepared, est: TravelEstimator, spread: int = 4) -> FloatArray:
    """Estimated times between the base and the points, shape (n+1, n+1), s.

    The stop of a point is chosen later (Viterbi over all its candidates along its trip), so the
    time between two points is the best over ``spread`` candidates of each, spread in heading
    (4 up to 30 points, then 2: the matrix costs n²·spread² Reeds–Shepp calls).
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


def _route_leg(
    prep: Prepared,
    a: Pose,
    b: Pose,
    estimate_s: float,
    router: Callable[[Prepared, Pose, Pose], Any],
) -> tuple[float, bool, bool, float, Any, FloatArray, str, str]:
    """(duration, feasible, verified, length, route, path (N,3), reason, constraint) of a leg."""
    if (
        math.hypot(a[0] - b[0], a[1] - b[1]) < 1e-6
        and abs(math.remainder(a[2] - b[2], 2 * math.pi)) < 1e-6
    ):
        return 0.0, True, True, 0.0, None, np.array([a, b], float), "", ""
    res = router(prep, a, b)
    feasible = bool(res.feasible)
    verified = bool(res.verified)
    reason = str(res.reason)
    constraint = f"route:{res.violations[0].constraint}" if res.violations else ""
    if len(res.x_m):
        xy = np.column_stack([res.x_m, res.y_m, res.yaw_rad])
    else:
        xy = np.array([a, b], float)
    dur = float(res.duration_s)
    if not math.isfinite(dur):
        dur = estimate_s
    return dur, feasible, verified, float(res.length_m), res, xy, reason, constraint


def _routable_stops(prep: Prepared, ctx: Any) -> list[StopSearch]:
    """The stop candidates the routing stage accepts as the start or goal of a leg.

    The stop search keeps ``obstacle_margin_m`` between the vehicle's outline and obstacles;
    the router also keeps its tracking allowance and checks its own (circle-cover) footprint,
    the comms range and the slopes. A stop it refuses could be reached by no leg, so it is
    dropped here, with the router's reason counted among the refusals.
    """
    from planner.routing.ompl_planner import OmplCarPlanner
    from planner.routing.speed import speed_limits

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


def _default_router(prep: Prepared, ctx: Any = None) -> Callable[[Prepared, Pose, Pose], Any]:
    from planner.routing import LocalPose, plan_route, prepare_site

    ctx = ctx if ctx is not None else prepare_site(prep.site, prep.terrain)
    m = prep.mission

    def route(p: Prepared, a: Pose, b: Pose) -> Any:
        # A leg that finds no route, or whose tracking simulation fails, is planned again with
        # another seed and twice the search (twice at most): RRT* is randomised, and a second
        # draw often finds a path that a pure-pursuit tracker follows better. The first route
        # that is feasible and verified wins; else the first feasible one; else the last.
        tries = []
        for attempt in range(3):
            res = plan_route(
                ctx,
                LocalPose(*a),
                LocalPose(*b),
                p.vehicle,
                towing=m.mode == "trailer_ablation",
                comms=m.comms.kind,
                payload_kg=m.machines.vehicle_payload_kg,
                margin_m=m.safety.obstacle_margin_m,
                time_budget_s=m.planning.route_time_budget_s * 2**attempt,
                max_iterations=m.planning.route_max_iterations * 2**attempt,
                seed=m.planning.seed + 1 + 1000 * attempt,
                simulate=m.planning.verify,
            )
            tries.append(res)
            if res.feasible and (res.verified or not m.planning.verify):
                return res
            if any(v.constraint in ("comms", "radio_range", "tether") for v in res.violations):
                break  # a pose out of comms range: another seed will not help
        return next((r for r in tries if r.feasible), tries[-1])

    return route


# --------------------------------------------------------------------------- planning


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


def _violation(constraint: str, where: str, message: str) -> dict[str, Any]:
    return {"constraint": constraint, "where": where, "message": message}


def plan_mission(
    mission: Mission,
    router: Callable[..., Any] | None = None,
    progress: Callable[[str], None] | None = None,
    workers: int | None = None,
    move_store: dict[str, Any] | None = None,
) -> MissionPlan:
    """Plan a mission end to end (see the module docstring).

    Args:
        mission: a validated mission (:func:`load_mission`).
        router: ``router(prepared, start_pose, goal_pose) -> RouteResult`` (poses (x_m, y_m,
            yaw_rad) in the site frame); default: ``planner.routing.plan_route`` with the
            mission's margins, comms, budget and seed.
        progress: called with a short message at each stage.
        workers: worker processes that route the legs and plan the distinct arm moves
            (None: one per CPU, at most 4; 1: everything in this process, which otherwise
            only waits). Each leg and each move is planned alone from its own inputs, so the
            plan is the same for any number.
        move_store: a dict to keep the planned arm moves in; pass the same one to several
            plans (a batch, a re-plan) to reuse identical moves (keys name the arm model,
            the settings, start, goal, payload and load).

    Raises:
        InputError: bad input found while preparing (see :func:`prepare_mission`).
    """
    say = progress or (lambda _msg: None)
    stage: dict[str, float] = {}
    t0, c0 = time.perf_counter(), time.process_time()
    prep = prepare_mission(mission)
    site_ctx = None
    if router is None:  # keep only the stops the router accepts as a start or a goal
        from planner.routing import prepare_site

        site_ctx = prepare_site(prep.site, prep.terrain)
        prep.stops = _routable_stops(prep, site_ctx)
    stage["prepare"] = time.perf_counter() - t0
    stage["prepare_cpu"] = time.process_time() - c0
    violations: list[dict[str, Any]] = []
    ids = [p.id for p in mission.points]
    for s in prep.stops:
        if not s.candidates:
            why = ", ".join(f"{k}: {v}" for k, v in s.refused.items() if v)
            violations.append(
                _violation(
                    "stop_pose",
                    f"point {s.point_id}",
                    f"no vehicle stop puts the point in the arm's reach without hitting the site "
                    f"limits or another point (headings refused by {why}); move the point or "
                    f"other points, or lower safety margins",
                )
            )
    if violations:
        return _infeasible(mission, prep, violations, stage)

    # schedule on estimated times between the best candidate stop of each point
    say("scheduling")
    t1, c1 = time.perf_counter(), time.process_time()
    est = _estimator(prep)
    T = _travel_matrix(prep, est, 4 if len(mission.points) <= 30 else 2)
    overhead = (
        mission.service.unload_s + mission.service.tool_liner_change_s
        if mission.mode == "onboard_auger"
        else mission.service.unload_s
    )
    sched = schedule_trips(T, mission.samples_per_trip, overhead, mission.planning.exact_max_points)
    chosen: dict[int, StopPose] = {}
    for trip in sched.trips:
        picks, _ = choose_stops(
            prep.base_pose, [[c.pose for c in prep.stops[i].candidates] for i in trip], est
        )
        for i, k in zip(trip, picks, strict=True):
            chosen[i] = prep.stops[i].candidates[k]
    stage["schedule"] = time.perf_counter() - t1
    stage["schedule_cpu"] = time.process_time() - c1

    # Routing, with the schedule re-optimised on routed times: route the schedule's legs, put
    # their routed times into the matrix (the stops stay), schedule again, and repeat until
    # the schedule keeps to routed legs (at most ROUTE_ROUNDS rounds). Then the arm cycles of
    # the final schedule. The pool's worker processes route each round's legs and plan the
    # distinct arm moves, each job from its own inputs, so the plan is the same for any number.
    say("routing")
    t2, c2 = time.perf_counter(), time.process_time()
    cache = MoveCache(
        prep.arm,
        mission.planning.trajectory_method,
        mission.planning.verify,
        mission.planning.headroom,
        store={} if move_store is None else move_store,
    )
    route_fn = router or _default_router(prep, site_ctx)
    first_cost_s = sched.cost_s
    n_pts = len(mission.points)
    poses = [prep.base_pose] + [chosen[i].pose for i in range(n_pts)]
    routed: dict[tuple[Pose, Pose], tuple[float, bool, bool, float, Any, FloatArray, str, str]]
    routed = {}
    rounds = 0
    tried: list[tuple[float, int, Schedule]] = []  # (routed cost, round, schedule)
    # The workers are forked with what they route the legs with (a router need not pickle):
    # set it, fork them all (the first job does), clear it; one plan at a time per process.
    global _FORKED_ROUTER
    with _FORK_LOCK:
        _FORKED_ROUTER = (prep, route_fn)
        try:
            pool = _worker_pool(workers, cache, [], n_pts + len(sched.trips))
            if pool is not None:
                pool.submit(int).result()
        finally:
            _FORKED_ROUTER = None
    try:
        while True:
            rounds += 1
            need = [
                (pa, pb)
                for _ti, _fa, pa, _fb, pb in _schedule_legs(prep, sched, chosen, ids)
                if (pa, pb) not in routed
            ]
            need = list(dict.fromkeys(need))
            if pool is not None and len(need) > 1:
                futures = [pool.submit(_route_leg_job, a, b, est(a, b)) for a, b in need]
                for key, fut in zip(need, futures, strict=True):
                    routed[key] = fut.result()
            else:
                for a, b in need:
                    routed[(a, b)] = _route_leg(prep, a, b, est(a, b), route_fn)
            legs_now = _schedule_legs(prep, sched, chosen, ids)
            cost = sum(
                routed[(pa, pb)][0] if routed[(pa, pb)][1] else UNROUTABLE_S
                for _ti, _fa, pa, _fb, pb in legs_now
            )
            tried.append((cost + overhead * len(sched.trips), rounds, sched))
            if rounds >= ROUTE_ROUNDS or not need:
                break
            # Legs not routed yet: their estimate scaled by the median routed/estimated ratio
            # of the legs routed so far (the estimator knows no obstacles nor slopes).
            ratios = [r[0] / est(a, b) for (a, b), r in routed.items() if r[1] and est(a, b) > 0]
            scale = float(np.median(ratios)) if ratios else 1.0
            Tv = np.zeros((n_pts + 1, n_pts + 1))
            for i in range(n_pts + 1):
                for j in range(n_pts + 1):
                    if i != j:
                        hit = routed.get((poses[i], poses[j]))
                        Tv[i, j] = (
                            scale * est(poses[i], poses[j])
                            if hit is None
                            else (hit[0] if hit[1] else UNROUTABLE_S)
                        )
            again = schedule_trips(
                Tv, mission.samples_per_trip, overhead, mission.planning.exact_max_points
            )
            same = again.trips == sched.trips
            sched = again
            if same:
                break
        # the schedule of least routed cost among those routed (the first one on a tie)
        best_cost, _r, best = min(tried, key=lambda x: (x[0], x[1]))
        if best.trips != sched.trips or not math.isclose(best_cost, sched.cost_s):
            sched = Schedule(best.trips, best_cost, best.method)
        stage["routing"] = time.perf_counter() - t2
        stage["routing_cpu"] = time.process_time() - c2
        stage["schedule_rounds"] = float(rounds)
        stage["first_schedule_cost_s"] = first_cost_s

        # arm cycles of the final schedule: list the moves of every cycle, then plan the
        # distinct ones (in the worker processes when there are enough of them)
        say("arm moves")
        t3 = time.perf_counter()
        jobs: dict[int, _CycleJob] = {}
        for trip in sched.trips:
            for slot, i in enumerate(trip):
                pt = mission.points[i]
                try:
                    jobs[i] = _cycle_job(prep, cache, i, slot, chosen[i])
                except InfeasibleError as exc:
                    violations.append(_violation(exc.constraint, f"point {pt.id}", exc.message))
                except InputError as exc:
                    violations.append(_violation("arm_reach", f"point {pt.id}", str(exc)))
        requests = [r for job in jobs.values() for r in job.requests]
        pending = cache.submit(requests, pool)
        stage["arm_moves_submit"] = time.perf_counter() - t3

        m_verify = mission.planning.verify
        legs: list[LegPlan] = []
        for ti, fa, pa, fb, pb in _schedule_legs(prep, sched, chosen, ids):
            e = est(pa, pb)
            dur, ok, ver, length, res, xy, reason, constraint = routed[(pa, pb)]
            leg = LegPlan(len(legs), ti, fa, fb, dur, ok, ver, length, res, xy, reason, e)
            legs.append(leg)
            where = f"leg {leg.index} ({fa} → {fb}, trip {ti})"
            if not ok:
                violations.append(
                    _violation(constraint or "route", where, reason or "no route found")
                )
            elif m_verify and not ver:
                violations.append(
                    _violation("route_verification", where, reason or "tracking simulation failed")
                )
        t4w = time.perf_counter()
        cache.collect(pending)
        wait_s = time.perf_counter() - t4w
    finally:
        if pool is not None:  # (on an error: drop the moves not started yet)
            pool.shutdown(cancel_futures=True)
    t5 = time.perf_counter()
    cycles: dict[int, CycleResult] = {}
    for i, job in jobs.items():
        try:
            cycles[i] = _assemble(prep, cache, job)
        except InfeasibleError as exc:
            violations.append(_violation(exc.constraint, f"point {ids[i]}", exc.message))
        except InputError as exc:
            violations.append(_violation("arm_reach", f"point {ids[i]}", str(exc)))
    for i, cyc in cycles.items():
        for mv in cyc.moves:
            simulated = bool(getattr(mv.result, "simulated", False))
            if (simulated and not mv.verified) or mv.contact.get("violated"):
                violations.extend(_move_violations(mv, ids[i]))
    stage["arm_moves"] = cache.plan_time_s
    stage["arm_moves_cpu"] = cache.cpu_time_s
    stage["arm_moves_wait"] = wait_s + (time.perf_counter() - t5)

    # timeline
    t6 = time.perf_counter()
    tl = Timeline()
    trips_out: list[dict[str, Any]] = []
    samples_out: list[dict[str, Any]] = []
    moves: dict[str, PlannedMove] = {}
    leg_iter = iter(legs)
    settle = mission.service.settle_s
    for ti, trip in enumerate(sched.trips):
        t_start = tl.now_s
        for i in trip:
            leg = next(leg_iter)
            _add_leg(tl, leg, ti, None)
            pid = ids[i]
            s_start = tl.now_s
            if settle > 0:
                tl.add("wait", settle, ti, pid, True, "vehicle settles at the stop")
            cy = cycles.get(i)
            ok = cy is not None and cy.verified
            if cy is not None:
                for mv in cy.moves:
                    moves.setdefault(mv.cache_key, mv)
                    detail: dict[str, Any] = {"cache_hit": mv.cache_hit}
                    if mv.result.binding is not None:
                        detail["binding"] = mv.result.binding.to_json()
                    if mv.contact:
                        detail["contact"] = mv.contact
                    tl.add(
                        mv.kind,
                        mv.duration_s,
                        ti,
                        pid,
                        mv.verified,
                        mv.label,
                        f"trajectories/move_{mv.cache_key}.csv",
                        detail,
                    )
                    if mv.kind == "ablation":
                        moves.setdefault(mv.cache_key, mv)
            samples_out.append(
                {
                    "id": pid,
                    "trip": ti,
                    "start_s": s_start,
                    "end_s": tl.now_s,
                    "depth_m": mission.points[i].depth_m
                    if mission.mode == "onboard_auger"
                    else 0.0,
                    "verified": ok,
                    "tool_slot": trip.index(i) if mission.mode == "onboard_auger" else None,
                    **({"drill": _drill_json(mission, i, cy)} if cy and cy.drill else {}),
                }
            )
        _add_leg(tl, next(leg_iter), ti, None)
        if mission.mode == "onboard_auger":
            tl.add("unload", mission.service.unload_s, ti, None, True, "unload the samples")
            tl.add(
                "unload",
                mission.service.tool_liner_change_s,
                ti,
                None,
                True,
                "fit clean tools and empty liners",
            )
        elif mission.service.unload_s > 0:
            tl.add("unload", mission.service.unload_s, ti, None, True, "secure the trailer")
        trips_out.append(
            {
                "index": ti,
                "start_s": t_start,
                "end_s": tl.now_s,
                "sample_ids": [ids[i] for i in trip],
            }
        )
    tl.check()
    stage["timeline"] = time.perf_counter() - t6
    stage["total"] = time.perf_counter() - t0

    feasible = not any(v["constraint"] not in _VERIFY_ONLY for v in violations)
    verified = (
        feasible
        and not violations
        and all(leg.verified for leg in legs)
        and all(c.verified for c in cycles.values())
    )
    binding, where = _binding(violations, legs, moves, tl)
    stops_out = {ids[i]: _stop_json(prep, chosen[i]) for i in chosen}
    return MissionPlan(
        mission,
        feasible,
        verified,
        tl.now_s,
        trips_out,
        samples_out,
        tl,
        legs,
        moves,
        violations,
        binding,
        where,
        sched,
        stage,
        {"hits": cache.hits, "misses": cache.misses, "estimator_calls": est.calls},
        stops_out,
        prep,
    )


# constraints that make a plan unverified but not infeasible (the motion exists)
_VERIFY_ONLY = frozenset({"tracking", "route_verification"})


def _move_violations(mv: PlannedMove, pid: str) -> list[dict[str, Any]]:
    out = []
    for v in getattr(mv.result, "violations", []) or []:
        out.append(
            _violation(
                v.constraint if v.constraint == "tracking" else f"arm:{v.constraint}",
                f"point {pid}, move '{mv.label}' ({mv.cache_key}), joint {v.joint or '-'}",
                v.message,
            )
        )
    if mv.contact.get("violated"):
        out.append(
            _violation(
                "contact_force",
                f"point {pid}, {mv.label}",
                f"contact force peak {mv.contact['peak_force_N']:.1f} N (bound "
                f"{mv.contact['max_force_N']:g} N), lowest in dwell "
                f"{mv.contact['min_dwell_force_N']:.1f} N",
            )
        )
    if not out and not mv.verified:
        out.append(_violation("arm:unverified", f"point {pid}, move '{mv.label}'", "not verified"))
    return out


def _add_leg(tl: Timeline, leg: LegPlan, trip: int, pid: str | None) -> None:
    tl.add(
        "drive",
        leg.duration_s,
        trip,
        pid,
        leg.verified,
        f"drive {leg.from_id} → {leg.to_id}",
        f"trajectories/leg_{leg.index:03d}.csv",
        {"leg": leg.index, "length_m": leg.length_m, "routed": leg.route is not None},
    )


@dataclass(frozen=True)
class _CycleJob:
    """The moves one point's cycle needs (planned later, together with every other cycle's)."""

    requests: list[MoveRequest]
    drill: DrillSteady | None = None
    ablation: AblationGeometry | None = None


def _cycle_job(prep: Prepared, cache: MoveCache, i: int, slot: int, stop: StopPose) -> _CycleJob:
    m = prep.mission
    pt = m.points[i]
    if m.mode == "onboard_auger":
        assert prep.auger is not None  # set by prepare_mission in auger mode
        torque, thrust = pt.soil_loads()
        where = f"point {pt.id}"
        check_auger_point(prep.auger, slot, pt.depth_m, where)
        drill = check_auger_motor(
            prep.arm, prep.auger, m.auger, torque, thrust, cache.headroom, where
        )
        reqs = auger_cycle_requests(prep.auger, slot, pt.depth_m, torque, thrust, m.auger)
        return _CycleJob(reqs, drill=drill)
    geom = _ablation_geometry(prep, i, stop)
    return _CycleJob(ablation_cycle_requests(geom), ablation=geom)


def _assemble(prep: Prepared, cache: MoveCache, job: _CycleJob) -> CycleResult:
    if job.ablation is None:
        return assemble_cycle(cache, job.requests, drill=job.drill)
    m = prep.mission
    return plan_ablation_cycle_moves(cache, job.ablation, m.service.ablation_dwell_s, m.safety)


def _drill_json(mission: Mission, i: int, cycle: CycleResult) -> dict[str, Any]:
    """The drilling figures of a sample: soil loads, steady speed in the soil and what limits
    it (closed form), the drill move's planned duration."""
    d = cycle.drill
    assert d is not None  # only called for auger cycles
    torque, thrust = mission.points[i].soil_loads()
    drill = next((mv for mv in cycle.moves if mv.kind == "auger"), None)
    return {
        "torque_Nm": torque,
        "thrust_N": thrust,
        "spindle_speed_rad_per_s": d.spindle_speed_rad_per_s,
        "feed_m_per_s": d.feed_m_per_s,
        "binding": d.binding,
        "binding_joint": d.binding_joint,
        "spindle_current_A": d.spindle_current_A,
        "max_torque_Nm": d.max_torque_Nm,
        "duration_s": None if drill is None else drill.duration_s,
    }


ROUTE_ROUNDS = 4
"""Most rounds of routing the schedule's legs and re-scheduling on the routed times."""
UNROUTABLE_S = 1e6
"""Travel time the re-scheduling gives a leg that found no route (so it avoids it), s."""


def _schedule_legs(
    prep: Prepared, sched: Schedule, chosen: Mapping[int, StopPose], ids: list[str]
) -> list[tuple[int, str, Pose, str, Pose]]:
    """(trip, from id, from pose, to id, to pose) of every leg of ``sched``, in order."""
    out = []
    for ti, trip in enumerate(sched.trips):
        seq = [("base", prep.base_pose)] + [(ids[i], chosen[i].pose) for i in trip]
        seq.append(("base", prep.base_pose))
        for (fa, pa), (fb, pb) in itertools.pairwise(seq):
            out.append((ti, fa, pa, fb, pb))
    return out


_FORKED_ROUTER: tuple[Prepared, Callable[[Prepared, Pose, Pose], Any]] | None = None
"""What forked workers route legs with (set while the pool forks them, under _FORK_LOCK)."""
_FORK_LOCK = threading.Lock()


def _route_leg_job(
    a: Pose, b: Pose, estimate_s: float
) -> tuple[float, bool, bool, float, Any, FloatArray, str, str]:
    """:func:`_route_leg` in a forked worker, with the router it inherited."""
    if _FORKED_ROUTER is None:
        raise RuntimeError("a leg job ran outside a worker forked by plan_mission")
    prep, route_fn = _FORKED_ROUTER
    return _route_leg(prep, a, b, estimate_s, route_fn)


def _worker_pool(
    workers: int | None, cache: MoveCache, requests: list[MoveRequest], legs: int = 0
) -> Any:
    """A pool of forked worker processes for the arm moves and the legs, or None to plan
    everything here.

    Worth it when there are at least four jobs of some weight (verified moves: each simulation
    takes 0.05–3 s, unverified ones milliseconds; legs: 0.1–1 s each) and where ``fork``
    exists (the workers inherit the loaded libraries instead of importing them again); never
    inside a daemon process (a Dask or multiprocessing worker), which may not have children.
    This process only waits, so the pool has ``workers`` processes.
    """
    n = _default_workers() if workers is None else int(workers)
    heavy = (len(cache.new_keys(requests)) if cache.verify else 0) + legs
    if n < 2 or heavy < 4:
        return None
    if "fork" not in mp.get_all_start_methods() or mp.current_process().daemon:
        return None
    # loaded before the fork: the workers inherit them instead of importing them again
    for name in ("planner.sim", "planner.trajectory"):
        importlib.import_module(name)

    return ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("fork"))


def _default_workers() -> int:
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cpus = os.cpu_count() or 1
    return max(1, min(cpus, 4))


def _ablation_geometry(prep: Prepared, i: int, stop: StopPose) -> AblationGeometry:
    arm = prep.arm
    # the spot in the arm frame: from the stop (trailer straight behind the vehicle)
    from planner.mission.poses import carrier_offset_m

    px, py = prep.points_xy_m[i]
    c, s = math.cos(stop.yaw_rad), math.sin(stop.yaw_rad)
    dx, dy = px - stop.x_m, py - stop.y_m
    p_vehicle = np.array([c * dx + s * dy, -s * dx + c * dy, 0.0])
    p_carrier = p_vehicle - np.array([carrier_offset_m(prep.mission, prep.vehicle), 0.0, 0.0])
    p_arm = prep.mount.to_arm(p_carrier)
    lo = np.array([j.lower.v for j in arm.joints])
    hi = np.array([j.upper.v for j in arm.joints])
    q_mid = 0.5 * (lo + hi)
    approach = 0.10
    q_contact = solve_ik(arm, p_arm, q_mid)
    q_above = solve_ik(arm, p_arm + np.array([0.0, 0.0, approach]), q_contact)
    q_stow = np.array([min(hi[0], q_above[0] + 0.15), 0.0, 0.0])
    q_stow = np.clip(q_stow, lo, hi)
    return AblationGeometry(q_stow, q_above, q_contact, approach)


def _binding(
    violations: list[dict[str, Any]],
    legs: list[LegPlan],
    moves: dict[str, PlannedMove],
    tl: Timeline,
) -> tuple[str | None, str]:
    if violations:
        hard = [v for v in violations if v["constraint"] not in _VERIFY_ONLY] or violations
        return str(hard[0]["constraint"]), str(hard[0]["where"])
    share: dict[str, float] = {}
    where: dict[str, str] = {}
    by_leg = {leg.index: leg for leg in legs}
    for a in tl.activities:
        if a.kind == "drive":
            leg = by_leg.get(int(a.detail.get("leg", -1)))
            labels = tuple(getattr(leg.route, "binding", ()) or ()) if leg is not None else ()
            if labels:
                # the routing stage names the speed limit that binds at each path sample
                for lab in set(labels):
                    key = f"drive:{lab}"
                    frac = labels.count(lab) / len(labels)
                    share[key] = share.get(key, 0.0) + a.duration_s * frac
                    where.setdefault(key, "drive legs")
            else:
                share["drive:travel_time"] = share.get("drive:travel_time", 0.0) + a.duration_s
                where.setdefault("drive:travel_time", "drive legs")
        elif "binding" in a.detail:
            b = a.detail["binding"]
            key = f"arm:{b['constraint']}"
            share[key] = share.get(key, 0.0) + a.duration_s * float(b.get("share", 1.0))
            where.setdefault(key, f"joint {b['joint']}")
        # fixed service times (unload, settle, ablation dwell) are not limits: left out
    if not share:
        return None, ""
    key = max(share, key=lambda k: share[k])
    total = tl.now_s or 1.0
    return key, f"{where[key]} ({100.0 * share[key] / total:.0f} % of the mission time)"


def _stop_json(prep: Prepared, stop: StopPose) -> dict[str, float]:
    lon, lat = prep.site.frame.to_lonlat(stop.x_m, stop.y_m)
    lon_f, lat_f = float(lon), float(lat)
    return {
        "lon_deg": lon_f,
        "lat_deg": lat_f,
        "heading_deg": prep.site.frame.heading_from_yaw(lon_f, lat_f, stop.yaw_rad),
        "x_m": stop.x_m,
        "y_m": stop.y_m,
        "clearance_points_m": stop.clearance_points_m,
        "clearance_obstacles_m": stop.clearance_obstacles_m,
    }


def _infeasible(
    mission: Mission, prep: Prepared, violations: list[dict[str, Any]], stage: dict[str, float]
) -> MissionPlan:
    return MissionPlan(
        mission,
        False,
        False,
        0.0,
        [],
        [],
        Timeline(),
        [],
        {},
        violations,
        str(violations[0]["constraint"]),
        str(violations[0]["where"]),
        None,
        stage,
        {},
        {},
        prep,
    )


# --------------------------------------------------------------------------- outputs


def write_outputs(
    plan: MissionPlan,
    out_dir: Path,
    report: bool = True,
    _fail_after: Callable[[str], None] | None = None,
) -> Path:
    """Write ``plan.json``, ``trajectories/`` and ``report.html`` to ``out_dir``.

    Everything goes to a temporary folder beside ``out_dir`` first, which then replaces
    ``out_dir`` in two renames; an earlier output is never left half overwritten (if writing
    fails, the old folder is untouched and the temporary one removed).
    """
    from planner.cli.common import write_json
    from planner.mission.report import write_report

    out_dir = Path(out_dir)
    parent = out_dir.resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = parent / f".{out_dir.name}.tmp-{time.time_ns()}"
    old = parent / f".{out_dir.name}.old-{time.time_ns()}"
    try:
        tmp.mkdir()
        tdir = tmp / "trajectories"
        tdir.mkdir()
        for key, mv in plan.moves.items():
            mv.result.write_csv(tdir / f"move_{key}.csv")
            if _fail_after is not None:
                _fail_after("move")
        for leg in plan.legs:
            _write_leg_csv(plan, leg, tdir / f"leg_{leg.index:03d}.csv")
        write_json(plan.to_json(), tmp / "plan.json")
        if report:
            write_report(plan, tmp / "report.html")
        if _fail_after is not None:
            _fail_after("report")
        if out_dir.exists():
            out_dir.rename(old)
        tmp.rename(out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old.exists() and not out_dir.exists():
            old.rename(out_dir)
        raise
    shutil.rmtree(old, ignore_errors=True)
    return out_dir


def _write_leg_csv(plan: MissionPlan, leg: LegPlan, path: Path) -> None:
    route = leg.route
    if route is not None and hasattr(route, "write_csv"):
        route.write_csv(path)
        return
    prep = plan.prepared
    xy = leg.path_xy_m
    lines = ["x_m,y_m,yaw_rad,lon_deg,lat_deg"]
    if prep is not None and len(xy):
        lon, lat = prep.site.frame.to_lonlat(xy[:, 0], xy[:, 1])
        for (x, y, yaw), lo, la in zip(xy, np.atleast_1d(lon), np.atleast_1d(lat), strict=True):
            lines.append(f"{x:.3f},{y:.3f},{yaw:.6f},{lo:.8f},{la:.8f}")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
