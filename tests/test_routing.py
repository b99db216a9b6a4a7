"""Routing: exact RS/Dubins lengths, footprint clearance (shapely, independent of the planner),
field-test speeds, towing rules, comms limits, determinism, bad input."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from doubles import walled_site_geojson
from shapely.geometry import LineString
from typer.testing import CliRunner

from planner.cli.main import app
from planner.machines import load_vehicle
from planner.machines.loader import repo_root
from planner.machines.schema import VehicleModel
from planner.routing import (
    LocalPose,
    SiteContext,
    SiteError,
    TerrainError,
    calibrate_drivetrain,
    dubins,
    load_site,
    load_terrain,
    plan_route,
    prepare_site,
    reeds_shepp,
    site_from_geojson,
    steady_speed_m_per_s,
)
from planner.routing.ompl_planner import footprint_for, steady_hitch_angle_rad
from planner.routing.vehicle_sim import footprint_polygons

SITES = repo_root() / "missions" / "sites"
GEOJSON = SITES / "hanford_200w.geojson"
DEM = SITES / "hanford_200w_dem.asc"
MPH = 0.44704
LB = 0.45359
BASE = LocalPose(-167.0, -125.0, 0.0)  # inside the staging base


@pytest.fixture(scope="module")
def vehicle() -> VehicleModel:
    return load_vehicle("guide_vehicle")


@pytest.fixture(scope="module")
def ctx() -> SiteContext:
    return prepare_site(load_site(GEOJSON), terrain_path=DEM)


@pytest.fixture(scope="module")
def open_site() -> SiteContext:
    """A 600 m × 600 m site with no obstacles (free space) and a base at its centre."""
    lon0, lat0, d = -119.6, 46.5, 0.004

    def square(cx: float, cy: float, h: float) -> list[list[list[float]]]:
        return [
            [
                [cx - h, cy - h],
                [cx + h, cy - h],
                [cx + h, cy + h],
                [cx - h, cy + h],
                [cx - h, cy - h],
            ]
        ]

    geo = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {"kind": "boundary"},
                "geometry": {"type": "Polygon", "coordinates": square(lon0, lat0, d)},
            },
            {
                "type": "Feature",
                "properties": {"kind": "base"},
                "geometry": {"type": "Polygon", "coordinates": square(lon0, lat0, 0.0001)},
            },
        ],
    }
    return prepare_site(site_from_geojson(geo))


# ------------------------------------------------------------------ geometry vs OMPL


def test_curves_match_ompl_lengths_and_end_poses() -> None:
    from ompl import base as ob

    rs, du = ob.ReedsSheppStateSpace(9.75), ob.DubinsStateSpace(9.75)
    a, b = rs.allocState(), rs.allocState()
    rng = np.random.default_rng(7)
    for _ in range(300):
        p = (*rng.uniform(-50, 50, 2), rng.uniform(-math.pi, math.pi))
        q = (*rng.uniform(-50, 50, 2), rng.uniform(-math.pi, math.pi))
        a.setX(p[0]), a.setY(p[1]), a.setYaw(p[2])
        b.setX(q[0]), b.setY(q[1]), b.setYaw(q[2])
        for path, space in ((reeds_shepp(p, q, 9.75), rs), (dubins(p, q, 9.75), du)):
            assert path.length_m == pytest.approx(space.distance(a, b), abs=1e-9)
            e = path.end()
            assert math.hypot(e[0] - q[0], e[1] - q[1]) < 1e-9
            assert abs(math.remainder(e[2] - q[2], 2 * math.pi)) < 1e-9
        assert all(length > 0 for _, length in dubins(p, q, 9.75).segments)


@pytest.mark.parametrize("towing", [False, True])
def test_free_space_route_is_the_exact_shortest_curve(
    open_site: SiteContext, vehicle: VehicleModel, towing: bool
) -> None:
    from ompl import base as ob

    start, goal = LocalPose(-60.0, -20.0, 0.2), LocalPose(70.0, 25.0, 0.5)
    r = plan_route(open_site, start, goal, vehicle, towing=towing, max_iterations=50, seed=3)
    assert r.feasible and r.verified, r.reason
    radius = vehicle.steering.min_turn_radius_m.v  # 32 ft = 9.7536 m
    space = ob.DubinsStateSpace(radius) if towing else ob.ReedsSheppStateSpace(radius)
    a, b = space.allocState(), space.allocState()
    a.setX(start.x_m), a.setY(start.y_m), a.setYaw(start.yaw_rad)
    b.setX(goal.x_m), b.setY(goal.y_m), b.setYaw(goal.yaw_rad)
    assert r.length_m == pytest.approx(space.distance(a, b), abs=1e-6)
    assert r.cusps == 0


# ------------------------------------------------------------------ on the example site


@pytest.fixture(scope="module")
def alone(ctx: SiteContext, vehicle: VehicleModel):  # type: ignore[no-untyped-def]
    return plan_route(
        ctx,
        BASE,
        LocalPose(140.0, 80.0, math.pi / 2),
        vehicle,
        max_iterations=300,
        time_budget_s=20.0,
        seed=5,
    )


@pytest.fixture(scope="module")
def towed(ctx: SiteContext, vehicle: VehicleModel):  # type: ignore[no-untyped-def]
    return plan_route(
        ctx,
        BASE,
        LocalPose(90.0, -65.0, 0.0),
        vehicle,
        towing=True,
        max_iterations=300,
        time_budget_s=20.0,
        seed=5,
    )


def _independent_clearance(site: object, r: object, vehicle: VehicleModel, towing: bool) -> float:
    """Shapely footprints on the *output path* (and trailer by its own tractrix) vs the map."""
    fp = footprint_for(vehicle, towing)
    x, y, yaw = r.x_m, r.y_m, r.yaw_rad  # type: ignore[attr-defined]
    trailer = None
    if towing:
        # trailer axle dragged behind the hitch point (independent of the package's helper)
        hx, hy = x - fp.hitch_m * np.cos(yaw), y - fp.hitch_m * np.sin(yaw)
        ax, ay = (
            hx[0] - fp.trailer_length_m * math.cos(yaw[0]),
            hy[0] - fp.trailer_length_m * math.sin(yaw[0]),
        )
        trailer = np.empty_like(yaw)
        for i in range(len(x)):
            th = math.atan2(hy[i] - ay, hx[i] - ax)
            ax, ay = (
                hx[i] - fp.trailer_length_m * math.cos(th),
                hy[i] - fp.trailer_length_m * math.sin(th),
            )
            trailer[i] = th
    polys = footprint_polygons(fp, x, y, yaw, trailer)
    obst = shapely.union_all([z.polygon for z in site.obstacles])  # type: ignore[attr-defined]
    assert not np.any(shapely.intersects(obst, polys))
    assert np.all(shapely.within(polys, site.boundary))  # type: ignore[attr-defined]
    return float(
        min(
            shapely.distance(obst, polys).min(),
            shapely.distance(site.boundary.exterior, polys).min(),
        )
    )  # type: ignore


def test_route_alone_is_collision_free_and_verified(alone, ctx, vehicle) -> None:  # type: ignore[no-untyped-def]
    assert alone.feasible and alone.verified, alone.reason
    clear = _independent_clearance(ctx.site, alone, vehicle, towing=False)
    assert clear >= alone.margin_m  # planner keeps margin + tracking allowance
    assert alone.min_clearance_m >= alone.margin_m  # the simulated footprint too
    assert alone.max_cross_track_m < 0.75
    assert alone.final_position_error_m < 0.5
    # path samples ≤ 0.5 m apart, ends = asked poses
    ll = alone.path_lonlat()
    assert np.max(np.diff(alone.s_m)) <= 0.5 + 1e-9
    lon, lat = ctx.site.frame.to_lonlat(BASE.x_m, BASE.y_m)
    assert ll[0][:2] == pytest.approx([float(lon), float(lat)], abs=1e-12)
    assert math.hypot(alone.x_m[-1] - 140.0, alone.y_m[-1] - 80.0) < 1e-6


def test_towing_never_reverses_and_hitch_stays_within_limits(towed, ctx, vehicle) -> None:  # type: ignore[no-untyped-def]
    assert towed.feasible and towed.verified, towed.reason
    assert np.all(towed.direction > 0) and towed.cusps == 0
    assert all(length > 0 for p in towed.segments for _, length in p.segments)
    bound = steady_hitch_angle_rad(
        9.75, vehicle.trailer.hitch_offset_m.v, vehicle.trailer.length_m.v
    )
    assert math.degrees(bound) == pytest.approx(14.75, abs=0.05)
    # the simulated trailer never exceeds the steady-turn bound (+1° for discretisation) and so
    # stays far inside the jackknife limit
    assert towed.tracked is not None
    assert np.max(np.abs(towed.tracked.hitch_rad)) <= bound + math.radians(1.0)
    assert towed.max_hitch_angle_rad < vehicle.trailer.jackknife_limit_rad.v
    _independent_clearance(ctx.site, towed, vehicle, towing=True)


def test_same_seed_same_route(ctx: SiteContext, vehicle: VehicleModel) -> None:
    kw = dict(max_iterations=120, time_budget_s=30.0, simulate=False)
    goal = LocalPose(-60.0, 60.0, 0.0)
    r1 = plan_route(ctx, BASE, goal, vehicle, seed=11, **kw)  # type: ignore[arg-type]
    r2 = plan_route(ctx, BASE, goal, vehicle, seed=11, **kw)  # type: ignore[arg-type]
    assert r1.stopped_by == "iterations"
    assert r1.segments == r2.segments and np.array_equal(r1.x_m, r2.x_m)


# ------------------------------------------------------------------ speeds


def test_field_test_speeds_reproduced(vehicle: VehicleModel) -> None:
    # tolerance 0.5 %: the yaml's efficiency is the calibrated one rounded to 4 digits
    assert vehicle.engine.drivetrain_efficiency.v == pytest.approx(
        calibrate_drivetrain(vehicle), rel=1e-4
    )
    level = steady_speed_m_per_s(vehicle, 0.0, 700 * LB)
    climb = steady_speed_m_per_s(vehicle, math.radians(22.0), 500 * LB)
    req = steady_speed_m_per_s(vehicle, math.atan(0.20), 500 * LB)
    assert level == pytest.approx(15 * MPH, rel=5e-3)
    assert climb == pytest.approx(6 * MPH, rel=5e-3)
    assert req >= 5 * MPH
    # heavier is slower on a climb; the trailer slows it further
    assert steady_speed_m_per_s(vehicle, math.radians(22.0), 700 * LB) < climb
    assert steady_speed_m_per_s(
        vehicle, math.radians(10.0), 0.0, towing=True
    ) < steady_speed_m_per_s(vehicle, math.radians(10.0), 0.0)


def test_speed_profile_on_a_22_degree_climb_reaches_6_mph(vehicle: VehicleModel) -> None:
    from planner.routing.speed import speed_limits, speed_profile

    s = np.linspace(0.0, 120.0, 481)
    lim = speed_limits(vehicle, 500 * LB)
    z = np.zeros_like(s)
    prof = speed_profile(lim, s, z, np.ones_like(s), np.full_like(s, math.radians(22.0)), z)
    assert prof.v_m_per_s.max() == pytest.approx(6 * MPH, rel=5e-3)
    assert prof.v_m_per_s[0] == 0.0 and prof.v_m_per_s[-1] == 0.0
    # the steering ramp keeps v·|dκ/ds| ≤ κ̇_max on the route
    assert "power" in prof.binding


def test_steering_rate_respected_along_route(alone, vehicle) -> None:  # type: ignore[no-untyped-def]
    from planner.routing.speed import ramped_curvature, speed_limits

    lim = speed_limits(vehicle, 0.0)
    k = ramped_curvature(lim, alone.s_m, alone.kappa_per_m, alone.direction)
    dk = np.abs(np.diff(k)) / np.maximum(np.diff(alone.s_m), 1e-9)
    v = np.minimum(alone.v_m_per_s[1:], alone.v_m_per_s[:-1])
    assert np.all(v * dk <= lim.kappa_rate_per_m_s * 1.001)
    lock_s = vehicle.actuators["steering"].full_stroke_s
    assert lock_s == pytest.approx(24.1, abs=0.1)
    assert alone.tracked is not None
    rate = np.abs(np.diff(alone.tracked.steer_rad)) / np.maximum(np.diff(alone.tracked.t_s), 1e-9)
    assert rate.max() <= 2 * vehicle.steering.max_steer_rad.v / lock_s * 1.001


# ------------------------------------------------------------------ limits reported


def test_tether_and_radio_violations_reported(ctx: SiteContext, vehicle: VehicleModel) -> None:
    r = plan_route(
        ctx, BASE, LocalPose(140.0, 80.0, 0.0), vehicle, comms="tether", max_iterations=10
    )
    assert not r.feasible
    assert r.violations[0].constraint == "tether" and r.violations[0].where == "goal"
    far = plan_route(
        ctx,
        BASE,
        LocalPose(140.0, 80.0, 0.0),
        load_vehicle("guide_vehicle", {"comms.radio_range_m": 200.0}),
        max_iterations=10,
    )
    assert not far.feasible and far.violations[0].constraint == "radio_range"


@pytest.mark.parametrize(
    ("goal", "constraint", "words"),
    [
        (LocalPose(-80.0, -20.0, 0.0), "footprint", "tank vault"),  # inside an obstacle
        (LocalPose(260.0, 0.0, 0.0), "footprint", "outside the site boundary"),
        (LocalPose(60.0, 51.0, math.pi / 2), "grade", "deg"),  # on the spoil heap's flank
    ],
)
def test_bad_poses_are_infeasible_and_say_why(
    ctx: SiteContext, vehicle: VehicleModel, goal: LocalPose, constraint: str, words: str
) -> None:
    r = plan_route(ctx, BASE, goal, vehicle, max_iterations=10)
    assert not r.feasible
    assert r.violations[0].constraint in (constraint, "side_slope") and words in r.reason


def test_unreachable_goal(vehicle: VehicleModel) -> None:
    # a goal inside a closed ring of obstacles
    ctx = prepare_site(site_from_geojson(walled_site_geojson()))
    r = plan_route(
        ctx,
        LocalPose(-120.0, -100.0, 0.0),
        LocalPose(0.0, 0.0, 0.0),
        vehicle,
        comms="none",
        max_iterations=150,
        time_budget_s=10.0,
    )
    assert not r.feasible and r.violations[0].constraint == "unreachable"


# ------------------------------------------------------------------ bad input


def _geo(tmp_path: Path, change: dict[int, dict[str, object]]) -> Path:
    data = json.loads(GEOJSON.read_text())
    for idx, props in change.items():
        data["features"][idx].update(props)
    p = tmp_path / "site.geojson"
    p.write_text(json.dumps(data))
    return p


def test_unknown_kind_and_invalid_polygon_named(tmp_path: Path) -> None:
    with pytest.raises(SiteError, match=r"'debris pile'.*unknown kind 'rubble'"):
        load_site(_geo(tmp_path, {7: {"properties": {"kind": "rubble", "name": "debris pile"}}}))
    bowtie = {
        "type": "Polygon",
        "coordinates": [
            [
                [-119.62, 46.55],
                [-119.61, 46.56],
                [-119.61, 46.55],
                [-119.62, 46.56],
                [-119.62, 46.55],
            ]
        ],
    }
    with pytest.raises(SiteError, match=r"#3.*invalid polygon.*Self-intersection"):
        load_site(_geo(tmp_path, {3: {"geometry": bowtie, "properties": {"kind": "obstacle"}}}))
    with pytest.raises(SiteError, match="cost_per_m"):
        load_site(_geo(tmp_path, {14: {"properties": {"kind": "hazard", "cost_per_m": -1}}}))


def test_dem_not_covering_the_site(tmp_path: Path, ctx: SiteContext) -> None:
    lines = DEM.read_text().splitlines()
    header, rows = lines[:6], lines[6:]
    keep = rows[: len(rows) // 2]  # the northern half only
    header[1] = f"nrows {len(keep)}"
    yll = float(header[3].split()[1]) + 2.0 * (len(rows) - len(keep))
    header[3] = f"yllcorner {yll:.3f}"
    (tmp_path / "half.asc").write_text("\n".join(header + keep) + "\n")
    (tmp_path / "half.prj").write_text((SITES / "hanford_200w_dem.prj").read_text())
    with pytest.raises(TerrainError, match=r"does not cover the site: \d+\.\d % "):
        load_terrain(tmp_path / "half.asc", ctx.site)
    (tmp_path / "half.prj").unlink()
    with pytest.raises(TerrainError, match="coordinate reference system"):
        load_terrain(tmp_path / "half.asc", ctx.site)


# ------------------------------------------------------------------ CLI


def test_cli_exit_codes_and_json(tmp_path: Path, ctx: SiteContext) -> None:
    runner = CliRunner()
    lon, lat = ctx.site.frame.to_lonlat(BASE.x_m, BASE.y_m)
    glon, glat = ctx.site.frame.to_lonlat(-60.0, 60.0)
    src = f"{float(lon):.7f},{float(lat):.7f},90"
    out = tmp_path / "r.json"
    res = runner.invoke(
        app,
        [
            "route",
            str(GEOJSON),
            "--from",
            src,
            "--to",
            f"{float(glon):.7f},{float(glat):.7f},90",
            "--json",
            str(out),
            "--iterations",
            "150",
            "--time-budget",
            "20",
            "--plot",
            str(tmp_path / "r.png"),
        ],
    )
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    for key in (
        "feasible",
        "verified",
        "length_m",
        "duration_s",
        "cusps",
        "hazard_length_m",
        "min_clearance_m",
        "max_cross_track_m",
        "compute_time_s",
        "path_lonlat",
    ):
        assert key in data
    assert data["path_lonlat"][0] == [float(f"{float(lon):.7f}"), float(f"{float(lat):.7f}"), 90.0]
    assert (tmp_path / "r.png").stat().st_size > 10_000
    # infeasible: goal in an obstacle → exit 1, JSON says which
    olon, olat = ctx.site.frame.to_lonlat(-80.0, -20.0)
    res = runner.invoke(
        app,
        [
            "route",
            str(GEOJSON),
            "--from",
            src,
            "--to",
            f"{float(olon):.7f},{float(olat):.7f},0",
            "--json",
            str(out),
        ],
    )
    assert res.exit_code == 1
    assert json.loads(out.read_text())["violations"][0]["constraint"] == "footprint"
    # bad input → exit 2, no traceback
    for args in (
        ["--from", "1,2", "--to", src],
        ["--from", src, "--to", src, "--terrain", str(tmp_path / "nope.asc")],
    ):
        res = runner.invoke(app, ["route", str(GEOJSON), *args, "--json", str(out)])
        assert res.exit_code == 2, res.output
        assert "Traceback" not in res.output
    bad = _geo(tmp_path, {5: {"properties": {"kind": "lake"}}})
    res = runner.invoke(app, ["route", str(bad), "--from", src, "--to", src, "--json", str(out)])
    assert res.exit_code == 2 and "unknown kind 'lake'" in res.output


def test_bundled_site_has_open_ground_for_sampling(ctx: SiteContext) -> None:
    obst = shapely.union_all([z.polygon for z in ctx.site.obstacles])
    for x, y in ((-60.0, 60.0), (90.0, -70.0), (140.0, 80.0), (-120.0, -40.0)):
        assert obst.distance(shapely.Point(x, y)) > 8.0
    assert len(ctx.site.obstacles) == 12 and len(ctx.site.hazards) == 2
    assert LineString(ctx.site.boundary.exterior.coords).length > 1300


# ------------------------------------------------------------------ planner internals


def _planner(ctx: SiteContext, vehicle: VehicleModel, towing: bool = False, payload: float = 0.0):  # type: ignore[no-untyped-def]
    from planner.routing.ompl_planner import OmplCarPlanner
    from planner.routing.speed import speed_limits

    return OmplCarPlanner(
        ctx.site,
        ctx.terrain,
        vehicle,
        speed_limits(vehicle, payload, towing),
        towing,
        ctx.clearance,
        0.5,
        ctx.site.station_xy_m,
        vehicle.comms.radio_range_m.v,
    )


def test_compiled_words_match_the_reference_curves(ctx: SiteContext, vehicle: VehicleModel) -> None:
    # the planner's compiled Reeds–Shepp/Dubins words: same lengths as curves.py (which the test
    # above checks against OMPL) and land on the goal
    rng = np.random.default_rng(11)
    for towing, ref in ((False, reeds_shepp), (True, dubins)):
        p = _planner(ctx, vehicle, towing)
        for _ in range(200):
            a = (*rng.uniform(-50, 50, 2), rng.uniform(-4.0, 4.0))
            b = (*rng.uniform(-50, 50, 2), rng.uniform(-4.0, 4.0))
            c = p.curve(a, b)
            assert c.length_m == pytest.approx(ref(a, b, p.radius_m).length_m, abs=1e-9)
            e = c.end()
            assert math.hypot(e[0] - b[0], e[1] - b[1]) < 1e-9
            assert abs(math.remainder(e[2] - b[2], 2 * math.pi)) < 1e-9


def test_grade_enters_the_planning_cost(ctx: SiteContext, vehicle: VehicleModel) -> None:
    from dataclasses import replace

    from planner.routing.speed import speed_limits

    slope = math.radians(15.0)
    z = np.zeros_like(ctx.terrain.z_m)
    tilted = replace(ctx.terrain, dzdx=z + math.tan(slope), dzdy=z, source="tilted")
    lim = speed_limits(vehicle, 700 * LB)
    p = _planner(prepare_site(ctx.site, tilted), vehicle, payload=700 * LB)
    start = (-120.0, -40.0, 0.0)  # open ground, outside the hazard zones
    up = p.segments_cost((("S", 40.0),), start)
    down = p.segments_cost((("S", 40.0),), (-80.0, -40.0, math.pi))
    # uphill east at the power-limited speed of a 10° climb, downhill at top speed
    assert up == pytest.approx(40.0 / float(lim.steady(slope)), rel=1e-9)
    assert down == pytest.approx(40.0 / lim.v_max_m_per_s, rel=1e-9)
    assert up > 1.5 * down


def test_yaw_beyond_pi_and_more_time_never_worse(ctx: SiteContext, vehicle: VehicleModel) -> None:
    # OMPL's SO(2) bounds are [−π, π): a yaw of 3.665 rad (or exactly π) used to make RRT* refuse
    # the start and run 0 iterations ("unreachable" towing legs of the ablation mission)
    p = _planner(ctx, vehicle, towing=True)
    a, b = (-128.29, -41.89, 3.665), BASE_POSE
    short = p.plan(a, b, 30.0, 400, seed=3)
    long = p.plan(a, b, 30.0, 800, seed=3)
    assert short is not None and long is not None
    assert short.iterations == 400 and long.iterations == 800
    assert long.cost <= short.cost + 1e-9
    assert long.cost == pytest.approx(p.path_cost(list(long.waypoints)), rel=1e-12)
    assert long.waypoints[0] == a and long.waypoints[-1] == b


BASE_POSE = (BASE.x_m, BASE.y_m, BASE.yaw_rad)


def test_direct_curve_taken_without_search_only_when_provably_near_optimal(
    open_site: SiteContext, vehicle: VehicleModel
) -> None:
    p = _planner(open_site, vehicle)
    straight = p.plan((-50.0, 5.0, 0.0), (60.0, 5.0, 0.0), 10.0, 40, seed=1)
    assert straight is not None and straight.stopped_by == "direct"
    assert straight.iterations == 0
    curvy = p.plan((-50.0, 5.0, 0.0), (20.0, 40.0, 1.5), 10.0, 40, seed=1)
    assert curvy is not None and curvy.stopped_by == "iterations" and curvy.iterations == 40


def test_short_curvy_leg_is_tracked_to_its_goal(ctx: SiteContext, vehicle: VehicleModel) -> None:
    # auger mission leg C3 -> C2: an 8 m R-S-L curve whose steering needs nearly lock to lock
    # (24 s); the tracker used to creep faster than the profile allowed and ended 2.07 m off
    a = LocalPose(-69.58756818042797, 56.00390221554008, 0.0)
    b = LocalPose(-61.64429912652094, 57.20927449376401, math.pi / 6)
    r = plan_route(ctx, a, b, vehicle, max_iterations=60, time_budget_s=30.0, seed=1)
    assert r.feasible and r.verified, r.reason
    assert r.final_position_error_m < 0.5
    assert r.max_cross_track_m < 0.75
    assert r.tracked is not None and r.tracked.diverged_at_s is None
    # the simulated drive takes about the planned time (within 10 %)
    assert r.tracked.t_s[-1] == pytest.approx(r.duration_s, rel=0.1)


def test_diverging_tracker_is_detected() -> None:
    from planner.routing.vehicle_sim import simulate_route

    vehicle = load_vehicle("guide_vehicle")
    fp = footprint_for(vehicle, False)
    # a "planned" path with a 10 m sideways jump halfway: no vehicle can follow it
    s = np.linspace(0.0, 60.0, 241)
    x, y = s.copy(), np.where(s < 30.0, 0.0, 10.0)
    zero, one = np.zeros_like(s), np.ones_like(s)
    v = np.minimum(np.minimum(np.sqrt(2 * 0.5 * s), np.sqrt(2 * 0.5 * (60 - s))), 3.0)
    tr = simulate_route(
        x, y, zero, zero, one, s, v, zero, (0, len(s) - 1), (0.0, 0.3), 1.98, 0.2, 24.1, fp
    )
    assert tr.diverged_at_s is not None and "off the path" in tr.diverged_why
    assert np.max(np.abs(tr.y_m)) < 5.0  # stopped near the jump, not driven on


def test_geotiff_dem_reads_like_the_ascii_grid(tmp_path: Path, ctx: SiteContext) -> None:
    import rasterio

    with rasterio.open(DEM) as src:
        data, profile = src.read(1), src.profile
        crs = src.crs if src.crs is not None else None
    assert crs is not None
    profile.update(driver="GTiff", crs=crs)
    tif = tmp_path / "dem.tif"
    with rasterio.open(tif, "w", **profile) as dst:
        dst.write(data, 1)
    t_asc = load_terrain(DEM, ctx.site)
    t_tif = load_terrain(tif, ctx.site)
    assert t_tif.z_m.shape == t_asc.z_m.shape
    assert np.allclose(t_tif.z_m, t_asc.z_m, atol=1e-9)
    # and the generator's closed form of the example terrain, to the DEM's resampling error
    from planner.routing.examples import example_dem_elevation_m

    gx, gy = np.meshgrid(
        t_tif.x0_m + t_tif.cell_m * np.arange(t_tif.z_m.shape[1]),
        t_tif.y0_m + t_tif.cell_m * np.arange(t_tif.z_m.shape[0]),
    )
    inside = shapely.contains_xy(ctx.site.boundary.buffer(-5.0), gx, gy)
    err = np.abs(t_tif.z_m - example_dem_elevation_m(gx, gy))[inside]
    assert np.percentile(err, 99) < 0.1
    # a GeoTIFF whose southern half is nodata does not cover the site
    half = data.copy()
    half[half.shape[0] // 2 :, :] = profile["nodata"]
    with rasterio.open(tmp_path / "half.tif", "w", **profile) as dst:
        dst.write(half, 1)
    with pytest.raises(TerrainError, match="does not cover the site"):
        load_terrain(tmp_path / "half.tif", ctx.site)
