"""The routing library API: plan one drive leg on a site, time it, verify it by simulation.

Typical use (a mission plans many legs on one site, so the site is prepared once)::

    ctx = prepare_site(load_site("missions/sites/hanford_200w.geojson"),
                       terrain_path="missions/sites/hanford_200w_dem.asc")
    leg = plan_route(ctx, GeoPose(-119.6271, 46.5537, 90.0), LocalPose(80.0, -70.0, 0.0),
                     load_vehicle("guide_vehicle"), towing=False, comms="radio", seed=1)
    leg.feasible, leg.verified, leg.duration_s; leg.to_json(); leg.write_csv("leg1.csv")

Poses are :class:`GeoPose` (lon, lat, heading in degrees clockwise from north) or
:class:`LocalPose` (x, y in the site's local frame, m; yaw anticlockwise from east, rad).
Constraint violations of the asked poses, no path found, or a failed verification give a result
with ``feasible`` / ``verified`` false and ``violations`` saying which constraint, where; bad
input (files, values) raises :class:`planner.errors.InputError`.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import JsonValue

from planner.errors import InputError, Violation
from planner.machines.schema import VehicleModel
from planner.routing.curves import CurvePath, sample_segments
from planner.routing.ompl_planner import (
    ClearanceMap,
    Footprint,
    OmplCarPlanner,
    Pose,
    footprint_for,
)
from planner.routing.roadmap import Roadmap
from planner.routing.roadmap_cache import load_memo
from planner.routing.site import Site
from planner.routing.speed import (
    SpeedLimits,
    SpeedProfile,
    ramped_curvature,
    speed_limits,
    speed_profile,
)
from planner.routing.terrain import Terrain, flat_terrain, load_terrain
from planner.routing.vehicle_sim import (
    SimTrace,
    footprint_polygons,
    min_clearance_m,
    simulate_route,
)

__all__ = [
    "LEG_CSV_COLUMNS",
    "Comms",
    "GeoPose",
    "LocalPose",
    "RouteResult",
    "SiteContext",
    "Violation",
    "plan_route",
    "prepare_site",
    "site_roadmap",
    "write_leg_csv",
]

Comms = Literal["radio", "tether", "none"]

LEG_CSV_COLUMNS = (
    "t_s",
    "s_m",
    "x_m",
    "y_m",
    "yaw_rad",
    "lon_deg",
    "lat_deg",
    "heading_deg",
    "v_m_per_s",
    "kappa_per_m",
    "direction",
    "limit",
)
"""Columns of every drive-leg CSV, one row per path sample: time from the leg's start (s),
driven length (m), site-frame x east and y north (m) and yaw anticlockwise from east (rad),
WGS84 lon/lat (deg), heading clockwise from north (deg), speed magnitude (m/s), steering
curvature (1/m, left > 0), direction (+1 forward, -1 reverse) and the speed limit that binds
(``top_speed``, ``power``, ``reverse``, ``lateral``, ``steering``, ``stop``)."""


def write_leg_csv(
    path: str | Path,
    t_s: NDArray[np.float64],
    s_m: NDArray[np.float64],
    x_m: NDArray[np.float64],
    y_m: NDArray[np.float64],
    yaw_rad: NDArray[np.float64],
    lon_deg: NDArray[np.float64],
    lat_deg: NDArray[np.float64],
    heading_deg: NDArray[np.float64],
    v_m_per_s: NDArray[np.float64],
    kappa_per_m: NDArray[np.float64],
    direction: NDArray[np.float64],
    limit: tuple[str, ...],
) -> Path:
    """Write a drive leg as CSV with the :data:`LEG_CSV_COLUMNS` (arrays of shape (N,) in
    those units, in path order; ``t_s`` from the leg's start). A path whose first sample is
    later than t = 0 (the vehicle stands while the steering is set) gets a first row at t = 0
    at the same pose, standing, steering straight, so every leg CSV starts at t = 0."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with p.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(LEG_CSV_COLUMNS)

        def row(k: int, t: float, s: float, v: float, kappa: float, lim: str) -> None:
            w.writerow(
                [
                    f"{t:.3f}",
                    f"{s:.3f}",
                    f"{x_m[k]:.3f}",
                    f"{y_m[k]:.3f}",
                    f"{yaw_rad[k]:.6f}",
                    f"{lon_deg[k]:.8f}",
                    f"{lat_deg[k]:.8f}",
                    f"{heading_deg[k]:.3f}",
                    f"{v:.4f}",
                    f"{kappa:.6f}",
                    int(direction[k]),
                    lim,
                ]
            )

        if len(t_s) and t_s[0] > 0.0:
            row(0, 0.0, float(s_m[0]), 0.0, 0.0, "stop")
        for k in range(len(t_s)):
            row(k, t_s[k], s_m[k], v_m_per_s[k], kappa_per_m[k], limit[k] if limit else "")
    return p


@dataclass(frozen=True)
class GeoPose:
    """A pose as users give it: WGS84 lon/lat (deg) and heading (deg clockwise from north)."""

    lon_deg: float
    lat_deg: float
    heading_deg: float


@dataclass(frozen=True)
class LocalPose:
    """A pose in the site's local frame: x east, y north (m), yaw anticlockwise from east (rad)."""

    x_m: float
    y_m: float
    yaw_rad: float


@dataclass(frozen=True)
class SiteContext:
    """A site with its terrain and distance field, built once and reused for many legs."""

    site: Site
    terrain: Terrain
    clearance: ClearanceMap


def prepare_site(
    site: Site, terrain: Terrain | None = None, terrain_path: str | Path | None = None
) -> SiteContext:
    """Build the distance field of ``site`` and load its terrain (flat if none given).

    The distance field is kept in the user's cache folder by content address
    (:meth:`ClearanceMap.cached`, :func:`~planner.routing.ompl_planner.clearance_cache_dir`:
    ``$PLANNER_CACHE_DIR``, ``off`` for none), so the next plan on the same site loads it.

    Raises:
        TerrainError: the DEM cannot be read or does not cover the site.
    """
    if terrain is None:
        terrain = (
            load_terrain(terrain_path, site) if terrain_path is not None else flat_terrain(site)
        )
    return SiteContext(site, terrain, ClearanceMap.cached(site))


@dataclass(frozen=True)
class RouteResult:
    """A planned, timed and simulated drive leg.

    Path arrays (``s_m`` … ``t_s``) are the planned path sampled ≤ ``sample_step_m`` apart,
    shape (N,), SI, local frame; ``tracked`` is the forward simulation.
    """

    feasible: bool
    verified: bool
    violations: tuple[Violation, ...]
    towing: bool
    comms: str
    seed: int
    length_m: float
    duration_s: float
    cusps: int
    hazard_length_m: float
    hazard_exposure_s: float
    cost: float
    min_clearance_m: float
    planned_min_clearance_m: float
    max_cross_track_m: float
    max_hitch_angle_rad: float
    final_position_error_m: float
    compute_time_s: float
    first_solution_s: float
    iterations: int
    stopped_by: str
    margin_m: float
    start: LocalPose
    goal: LocalPose
    start_geo: GeoPose
    goal_geo: GeoPose
    segments: tuple[CurvePath, ...] = ()
    s_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    x_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    y_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    yaw_rad: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    kappa_per_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    direction: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    v_m_per_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    t_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    lon_deg: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    lat_deg: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    heading_deg: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    binding: tuple[str, ...] = ()
    tracked: SimTrace | None = None
    tracked_lonlat: tuple[tuple[float, float], ...] = ()

    @property
    def reason(self) -> str:
        """The first violation as one line ("" if none)."""
        if not self.violations:
            return ""
        v = self.violations[0]
        return f"{v.constraint} at {v.where}: {v.message}"

    def path_lonlat(self) -> list[list[float]]:
        """``[[lon, lat, heading_deg], ...]``, first and last exactly the asked poses."""
        if len(self.s_m) == 0:
            return []
        out = [
            [float(a), float(b), float(c)]
            for a, b, c in zip(self.lon_deg, self.lat_deg, self.heading_deg, strict=True)
        ]
        out[0] = [self.start_geo.lon_deg, self.start_geo.lat_deg, self.start_geo.heading_deg]
        out[-1] = [self.goal_geo.lon_deg, self.goal_geo.lat_deg, self.goal_geo.heading_deg]
        return out

    def to_json(self) -> dict[str, JsonValue]:
        """The JSON document of ``planner route --json`` (SI; angles in degrees where named)."""
        return {
            "feasible": self.feasible,
            "verified": self.verified,
            "violations": [
                {"constraint": v.constraint, "where": v.where, "message": v.message}
                for v in self.violations
            ],
            "length_m": self.length_m,
            "duration_s": self.duration_s,
            "cusps": self.cusps,
            "hazard_length_m": self.hazard_length_m,
            "hazard_exposure_s": self.hazard_exposure_s,
            "cost_s": self.cost,
            "min_clearance_m": self.min_clearance_m,
            "planned_min_clearance_m": self.planned_min_clearance_m,
            "margin_m": self.margin_m,
            "max_cross_track_m": self.max_cross_track_m,
            "max_hitch_angle_deg": math.degrees(self.max_hitch_angle_rad),
            "final_position_error_m": self.final_position_error_m,
            "compute_time_s": self.compute_time_s,
            "first_solution_s": self.first_solution_s,
            "iterations": self.iterations,
            "stopped_by": self.stopped_by,
            "deterministic": self.stopped_by in ("iterations", "direct", "roadmap"),
            "seed": self.seed,
            "towing": self.towing,
            "comms": self.comms,
            "segments": [
                [{"kind": k, "length_m": v} for k, v in p.segments] for p in self.segments
            ],
            "path_lonlat": [list(p) for p in self.path_lonlat()],
            "speed_m_per_s": [float(v) for v in self.v_m_per_s],
            "time_s": [float(t) for t in self.t_s],
            "tracked_lonlat": [list(p) for p in self.tracked_lonlat],
        }

    def write_csv(self, path: str | Path) -> Path:
        """One row per path sample with the :data:`LEG_CSV_COLUMNS`, from t = 0 (the leg's
        start; :func:`write_leg_csv`)."""
        return write_leg_csv(
            path,
            self.t_s,
            self.s_m,
            self.x_m,
            self.y_m,
            self.yaw_rad,
            self.lon_deg,
            self.lat_deg,
            self.heading_deg,
            self.v_m_per_s,
            self.kappa_per_m,
            self.direction,
            self.binding,
        )


def _to_local(ctx: SiteContext, pose: GeoPose | LocalPose) -> tuple[LocalPose, GeoPose]:
    fr = ctx.site.frame
    if isinstance(pose, GeoPose):
        vals = (pose.lon_deg, pose.lat_deg, pose.heading_deg)
        if not all(math.isfinite(v) for v in vals) or not (
            -180 <= pose.lon_deg <= 180 and -90 <= pose.lat_deg <= 90
        ):
            raise InputError(f"pose {vals} is not lon/lat/heading in degrees")
        x, y = fr.to_local(pose.lon_deg, pose.lat_deg)
        yaw = fr.yaw_from_heading(pose.lon_deg, pose.lat_deg, pose.heading_deg)
        return LocalPose(float(x), float(y), yaw), pose
    vals = (pose.x_m, pose.y_m, pose.yaw_rad)
    if not all(math.isfinite(v) for v in vals):
        raise InputError(f"pose {vals} has a non-finite value")
    lon, lat = fr.to_lonlat(pose.x_m, pose.y_m)
    hdg = fr.heading_from_yaw(float(lon), float(lat), pose.yaw_rad)
    return pose, GeoPose(float(lon), float(lat), hdg)


def _leg_planner(
    ctx: SiteContext,
    vehicle: VehicleModel,
    towing: bool,
    comms: Comms,
    payload_kg: float,
    margin_m: float,
    tracking_allowance_m: float,
) -> tuple[OmplCarPlanner, SpeedLimits]:
    """The planner of a leg on ``ctx`` with these settings (checked: :func:`plan_route`)."""
    if margin_m < 0 or tracking_allowance_m < 0 or payload_kg < 0:
        raise InputError("margin_m, tracking_allowance_m and payload_kg must be ≥ 0")
    if payload_kg > vehicle.mass.payload_capacity_kg.v + 1e-9:
        raise InputError(
            f"payload {payload_kg:.1f} kg exceeds the vehicle's capacity "
            f"{vehicle.mass.payload_capacity_kg.v:.1f} kg"
        )
    station = ctx.site.station_xy_m
    if comms == "none":
        station, comms_range = None, math.inf
    elif comms in ("radio", "tether"):
        if station is None:
            raise InputError(
                f"comms {comms!r} needs the site's 'base' feature (the operator station)",
                "add a base polygon to the map, or use comms='none'",
            )
        comms_range = (
            vehicle.comms.radio_range_m.v if comms == "radio" else vehicle.comms.tether_length_m.v
        )
    else:
        raise InputError(f"comms {comms!r}", "use 'radio', 'tether' or 'none'")
    lim = speed_limits(vehicle, payload_kg, towing, tracking_allowance_m)
    planner = OmplCarPlanner(
        ctx.site, ctx.terrain, vehicle, lim, towing, ctx.clearance, margin_m, station, comms_range
    )
    return planner, lim


def site_roadmap(
    ctx: SiteContext,
    vehicle: VehicleModel,
    *,
    towing: bool = False,
    comms: Comms = "radio",
    payload_kg: float = 0.0,
    margin_m: float = 0.5,
    tracking_allowance_m: float = 0.25,
) -> Roadmap:
    """The roadmap of ``ctx`` for legs planned with these settings (the keywords of
    :func:`plan_route`); pass it to every :func:`plan_route` of the site. Building it samples
    and checks the lattice (milliseconds); its edges are priced and checked as the legs' searches
    reach them, once for this process and those it forks after (:mod:`planner.routing.roadmap`).
    The edges earlier plans priced on the same site with the same settings are loaded from the
    disk cache (:func:`~planner.routing.roadmap_cache.load_memo`; keep the new ones with
    :func:`~planner.routing.roadmap_cache.save_memo`).

    Raises:
        InputError: the settings are bad (as :func:`plan_route`).
    """
    planner, _ = _leg_planner(
        ctx, vehicle, towing, comms, payload_kg, margin_m, tracking_allowance_m
    )
    roadmap = Roadmap.build(planner)
    load_memo(roadmap)  # the edges earlier plans on this site priced, if kept
    return roadmap


def plan_route(
    site: Site | SiteContext,
    start: GeoPose | LocalPose,
    goal: GeoPose | LocalPose,
    vehicle: VehicleModel,
    *,
    towing: bool = False,
    comms: Comms = "radio",
    terrain: Terrain | None = None,
    payload_kg: float = 0.0,
    margin_m: float = 0.5,
    tracking_allowance_m: float = 0.25,
    time_budget_s: float | None = None,
    max_iterations: int = 1500,
    seed: int = 1,
    sample_step_m: float = 0.25,
    simulate: bool = True,
    roadmap: Roadmap | None = None,
) -> RouteResult:
    """Plan, time and verify one drive leg.

    Args:
        site: a site map, or a :class:`SiteContext` from :func:`prepare_site` (faster for many
            legs; then ``terrain`` is ignored).
        start, goal: poses; the vehicle stands at both.
        vehicle: the guide vehicle's model.
        towing: tow the trailer (forward-only Dubins, trailer footprint, hitch angle).
        comms: "radio" (vehicle within ``comms.radio_range_m`` of the base's centroid),
            "tether" (within ``comms.tether_length_m``) or "none".
        terrain: elevation (flat ground if None).
        payload_kg: load carried on the vehicle, kg (the trailer's mass is added when towing).
        margin_m: clearance the footprint keeps from obstacles and the boundary, m.
        tracking_allowance_m: extra clearance the planner keeps for path-tracking error, m; also
            the offset allowed where the steering ramps across a curvature step.
        time_budget_s: wall-clock cap of the RRT* search, s; None (the default): none, the
            iteration cap alone stops it, so the route never depends on the machine's load.
        max_iterations: RRT* iteration cap; a search that stops on it is deterministic.
        seed: OMPL's random seed (≥ 1).
        sample_step_m: spacing of the output path samples, m (≤ 0.5).
        simulate: run the forward simulation (``verified`` stays False without it).
        roadmap: a roadmap of the site from :func:`site_roadmap` with the same settings (for
            many legs on one site): the leg is searched on it first
            (:meth:`planner.routing.roadmap.Roadmap.query`, ``stopped_by = "roadmap"``), and
            with RRT* only when its graph joins no path. None: RRT* alone.

    Raises:
        InputError: bad values (non-finite poses, step > 0.5 m, negative margin or payload,
            comms needing a base the site does not have, a roadmap built for other settings).
    """
    t0 = time.perf_counter()
    ctx = site if isinstance(site, SiteContext) else prepare_site(site, terrain)
    if not 0 < sample_step_m <= 0.5:
        raise InputError(f"sample_step_m = {sample_step_m}", "use a value in (0, 0.5] m")
    if time_budget_s is None:
        time_budget_s = math.inf
    if not time_budget_s > 0 or max_iterations < 1:
        raise InputError("time_budget_s must be > 0 and max_iterations ≥ 1")
    planner, lim = _leg_planner(
        ctx, vehicle, towing, comms, payload_kg, margin_m, tracking_allowance_m
    )
    if roadmap is not None and not roadmap.matches(planner):
        raise InputError(
            "the roadmap was built for another site, vehicle, towing, comms, payload or margin",
            "build it with site_roadmap() from the same SiteContext and settings as the route",
        )
    a_loc, a_geo = _to_local(ctx, start)
    b_loc, b_geo = _to_local(ctx, goal)
    a: Pose = (a_loc.x_m, a_loc.y_m, a_loc.yaw_rad)
    b: Pose = (b_loc.x_m, b_loc.y_m, b_loc.yaw_rad)

    def fail(violations: list[Violation]) -> RouteResult:
        return RouteResult(
            feasible=False,
            verified=False,
            violations=tuple(violations),
            towing=towing,
            comms=comms,
            seed=seed,
            length_m=math.nan,
            duration_s=math.nan,
            cusps=0,
            hazard_length_m=math.nan,
            hazard_exposure_s=math.nan,
            cost=math.nan,
            min_clearance_m=math.nan,
            planned_min_clearance_m=math.nan,
            max_cross_track_m=math.nan,
            max_hitch_angle_rad=math.nan,
            final_position_error_m=math.nan,
            compute_time_s=time.perf_counter() - t0,
            first_solution_s=math.nan,
            iterations=0,
            stopped_by="",
            margin_m=margin_m,
            start=a_loc,
            goal=b_loc,
            start_geo=a_geo,
            goal_geo=b_geo,
        )

    bad = []
    for label, pose in (("start", a), ("goal", b)):
        why = planner.why_invalid(pose)
        if why:
            constraint, _, msg = why.partition(": ")
            if constraint == "comms":
                constraint = "radio_range" if comms == "radio" else "tether"
            bad.append(Violation(constraint, label, msg))
    if bad:
        return fail(bad)
    fp = footprint_for(vehicle, towing)
    if towing and fp.hitch_max_rad > vehicle.trailer.jackknife_limit_rad.v:
        return fail(
            [
                Violation(
                    "jackknife",
                    "any turn",
                    f"the hitch angle reaches {math.degrees(fp.hitch_max_rad):.1f} "
                    "deg at the minimum turning radius, beyond the limit "
                    f"{math.degrees(vehicle.trailer.jackknife_limit_rad.v):.1f} deg",
                )
            ]
        )
    out = roadmap.query(planner, a, b) if roadmap is not None else None
    if out is None:  # no roadmap, or its graph joins no path: RRT*
        out = planner.plan(a, b, time_budget_s, max_iterations, seed)
    if out is None:
        return fail(
            [
                Violation(
                    "unreachable",
                    "goal",
                    f"no path found within {max_iterations} RRT* iterations"
                    + (f" / {time_budget_s:.1f} s" if math.isfinite(time_budget_s) else "")
                    + ": the goal may be cut off by obstacles, "
                    "steep ground or the comms limit",
                )
            ]
        )

    # sample, speed profile
    segs = tuple(seg for p in out.paths for seg in p.segments)
    smp = sample_segments(a, planner.radius_m, segs, sample_step_m)
    x, y, yaw = smp["x"], smp["y"], smp["yaw"]
    grade, side = ctx.terrain.slopes_rad(x, y, yaw)
    prof: SpeedProfile = speed_profile(lim, smp["s"], smp["kappa"], smp["direction"], grade, side)
    hz = planner._hazard_at(x, y)
    ds = np.diff(smp["s"])
    mid_h = 0.5 * (hz[1:] + hz[:-1])
    hazard_len = float(ds[mid_h > 0].sum())
    hazard_exposure = float((mid_h * ds).sum())
    cusps = int(np.count_nonzero(np.diff(smp["direction"]) != 0))
    # independent footprint check of the planned path (shapely)
    trailer_yaw = _trailer_yaw(x, y, yaw, smp["direction"], fp) if towing else None
    planned_clear, _ = min_clearance_m(ctx.site, footprint_polygons(fp, x, y, yaw, trailer_yaw))
    hitch_plan = float(np.max(np.abs(yaw - trailer_yaw))) if trailer_yaw is not None else 0.0
    lon, lat = ctx.site.frame.to_lonlat(x, y)
    hdg = ctx.site.frame.headings_from_yaws(lon, lat, yaw)
    violations: list[Violation] = []
    tracked: SimTrace | None = None
    clear, xt_max, final_err, hitch_max = math.nan, math.nan, math.nan, hitch_plan
    tracked_ll: tuple[tuple[float, float], ...] = ()
    if towing and np.any(smp["direction"] < 0):
        violations.append(Violation("reversing", "path", "the towing route reverses"))
    if simulate:
        kff = ramped_curvature(lim, smp["s"], smp["kappa"], smp["direction"])
        tracked = simulate_route(
            x,
            y,
            yaw,
            smp["kappa"],
            smp["direction"],
            smp["s"],
            prof.v_m_per_s,
            kff,
            prof.stops,
            prof.dwell_s,
            vehicle.geometry.wheelbase_m.v,
            vehicle.steering.max_steer_rad.v,
            vehicle.actuators["steering"].full_stroke_s,
            fp,
            t_ref=prof.t_s,
        )
        keep = _thin(tracked.x_m, tracked.y_m, 0.2)
        polys = footprint_polygons(
            fp,
            tracked.x_m[keep],
            tracked.y_m[keep],
            tracked.yaw_rad[keep],
            tracked.trailer_yaw_rad[keep] if towing else None,
        )
        clear, k = min_clearance_m(ctx.site, polys)
        xt_max = float(np.max(tracked.cross_track_m))
        final_err = float(math.hypot(tracked.x_m[-1] - b[0], tracked.y_m[-1] - b[1]))
        if towing:
            hitch_max = max(hitch_plan, float(np.max(np.abs(tracked.hitch_rad))))
        tlon, tlat = ctx.site.frame.to_lonlat(tracked.x_m[keep], tracked.y_m[keep])
        tracked_ll = tuple((float(p), float(q)) for p, q in zip(tlon, tlat, strict=True))
        if tracked.diverged_at_s is not None:
            violations.append(
                Violation(
                    "tracking",
                    f"t = {tracked.t_s[-1]:.1f} s (x {tracked.x_m[-1]:.1f} m, "
                    f"y {tracked.y_m[-1]:.1f} m)",
                    f"the path tracker lost the planned path ({tracked.diverged_why}); the "
                    "simulation stopped there",
                )
            )
        if clear < margin_m - 1e-9:
            kk = int(keep[k % len(keep)])
            violations.append(
                Violation(
                    "clearance",
                    f"t = {tracked.t_s[kk]:.1f} s (x {tracked.x_m[kk]:.1f} m, "
                    f"y {tracked.y_m[kk]:.1f} m)",
                    f"the simulated footprint comes within {clear:.2f} m of an obstacle or the "
                    f"boundary, less than the margin {margin_m:.2f} m",
                )
            )
        if final_err > 0.5 and tracked.diverged_at_s is None:
            violations.append(
                Violation(
                    "goal",
                    "end",
                    f"the simulation ends {final_err:.2f} m from the goal (tolerance 0.5 m)",
                )
            )
    else:
        violations.append(Violation("not_simulated", "route", "simulate=False"))
    if towing and hitch_max > vehicle.trailer.jackknife_limit_rad.v:
        violations.append(
            Violation(
                "jackknife",
                "path",
                f"hitch angle {math.degrees(hitch_max):.1f} deg beyond the limit",
            )
        )
    verified = simulate and not violations
    res = RouteResult(
        feasible=True,
        verified=verified,
        violations=tuple(violations),
        towing=towing,
        comms=comms,
        seed=seed,
        length_m=float(smp["s"][-1]),
        duration_s=prof.duration_s,
        cusps=cusps,
        hazard_length_m=hazard_len,
        hazard_exposure_s=hazard_exposure,
        cost=out.cost,
        min_clearance_m=clear,
        planned_min_clearance_m=planned_clear,
        max_cross_track_m=xt_max,
        max_hitch_angle_rad=hitch_max,
        final_position_error_m=final_err,
        compute_time_s=time.perf_counter() - t0,
        first_solution_s=out.first_solution_s,
        iterations=out.iterations,
        stopped_by=out.stopped_by,
        margin_m=margin_m,
        start=a_loc,
        goal=b_loc,
        start_geo=a_geo,
        goal_geo=b_geo,
        segments=out.paths,
        s_m=smp["s"],
        x_m=x,
        y_m=y,
        yaw_rad=yaw,
        kappa_per_m=smp["kappa"],
        direction=smp["direction"],
        v_m_per_s=prof.v_m_per_s,
        t_s=prof.t_s,
        lon_deg=lon,
        lat_deg=lat,
        heading_deg=hdg,
        binding=prof.binding,
        tracked=tracked,
        tracked_lonlat=tracked_ll,
    )
    return res


def _thin(x: NDArray[np.float64], y: NDArray[np.float64], step_m: float) -> NDArray[np.intp]:
    """Indices of states at least ``step_m`` apart (first and last kept)."""
    keep = [0]
    lx, ly = x[0], y[0]
    for i in range(1, len(x)):
        if (x[i] - lx) ** 2 + (y[i] - ly) ** 2 >= step_m * step_m:
            keep.append(i)
            lx, ly = x[i], y[i]
    if keep[-1] != len(x) - 1:
        keep.append(len(x) - 1)
    return np.asarray(keep, dtype=np.intp)


def _trailer_yaw(
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    yaw: NDArray[np.float64],
    direction: NDArray[np.float64],
    fp: Footprint,
) -> NDArray[np.float64]:
    """Trailer heading along a sampled path (arrays (N,)), starting aligned with the vehicle."""
    out = np.empty_like(yaw)
    th_t = float(yaw[0])
    out[0] = th_t
    for i in range(1, len(x)):
        # hitch point moves; the trailer axle follows it at distance L (exact tractrix step)
        hx0, hy0 = (
            x[i - 1] - fp.hitch_m * math.cos(yaw[i - 1]),
            y[i - 1] - fp.hitch_m * math.sin(yaw[i - 1]),
        )
        hx1, hy1 = x[i] - fp.hitch_m * math.cos(yaw[i]), y[i] - fp.hitch_m * math.sin(yaw[i])
        ax, ay = (
            hx0 - fp.trailer_length_m * math.cos(th_t),
            hy0 - fp.trailer_length_m * math.sin(th_t),
        )
        # move the axle toward the new hitch so the drawbar keeps its length
        dx, dy = hx1 - ax, hy1 - ay
        th_t = math.atan2(dy, dx)
        out[i] = th_t
    return np.unwrap(out)
