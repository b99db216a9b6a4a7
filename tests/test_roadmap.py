"""The site roadmap (planner.routing.roadmap): deterministic whatever was searched before,
routes at least as cheap as the mission's RRT* on the whole, forward-only when towing, and a
fallback to RRT* (or a clear "unreachable") when its graph joins no path."""

from __future__ import annotations

import math

import numpy as np
import pytest
from doubles import walled_site_geojson

from planner.errors import InputError
from planner.machines import load_vehicle
from planner.machines.loader import repo_root
from planner.machines.schema import VehicleModel
from planner.routing import (
    LocalPose,
    SiteContext,
    load_site,
    plan_route,
    prepare_site,
    site_from_geojson,
    site_roadmap,
)
from planner.routing.examples import sampled_legs
from planner.routing.ompl_planner import OmplCarPlanner
from planner.routing.roadmap import Roadmap
from planner.routing.speed import speed_limits

SITES = repo_root() / "missions" / "sites"
Pose = tuple[float, float, float]


@pytest.fixture(scope="module")
def vehicle() -> VehicleModel:
    return load_vehicle("guide_vehicle")


@pytest.fixture(scope="module")
def ctx() -> SiteContext:
    return prepare_site(
        load_site(SITES / "hanford_200w.geojson"), terrain_path=SITES / "hanford_200w_dem.asc"
    )


def _planner(ctx: SiteContext, vehicle: VehicleModel, towing: bool) -> OmplCarPlanner:
    return OmplCarPlanner(
        ctx.site,
        ctx.terrain,
        vehicle,
        speed_limits(vehicle, 0.0, towing),
        towing,
        ctx.clearance,
        0.5,
        ctx.site.station_xy_m,
        vehicle.comms.radio_range_m.v,
    )


def test_same_leg_same_route_whatever_was_searched_before(
    ctx: SiteContext, vehicle: VehicleModel
) -> None:
    planner = _planner(ctx, vehicle, False)
    legs = sampled_legs(planner, 6, 3)
    fresh = [Roadmap.build(planner).query(planner, a, b) for a, b in legs]  # empty memo each
    shared = Roadmap.build(planner)
    again = [shared.query(planner, a, b) for a, b in reversed(legs)][::-1]  # other order
    assert shared.counts[1] > 0  # the memo was used
    for x, y in zip(fresh, again, strict=True):
        assert x is not None and y is not None
        assert x.waypoints == y.waypoints and x.cost == y.cost
        assert x.stopped_by in ("roadmap", "direct")


@pytest.mark.parametrize("towing", [False, True])
def test_cost_equals_or_beats_rrt_star_on_the_whole(
    ctx: SiteContext, vehicle: VehicleModel, towing: bool
) -> None:
    # The mission's RRT* (600 iterations, seed 1) against the roadmap on sampled legs, both
    # priced by the same exact cost. Stated tolerance: summed cost ≤ RRT*'s, median ratio ≤ 1,
    # and no single leg more than 25 % dearer (a lattice detour the smoothing cannot leave;
    # benchmarks/routing.py prints the whole distribution).
    planner = _planner(ctx, vehicle, towing)
    rm = Roadmap.build(planner)
    ratios, s_rm, s_rrt = [], 0.0, 0.0
    for a, b in sampled_legs(planner, 12, 5 + int(towing)):
        o = planner.plan(a, b, math.inf, 600, 1)
        q = rm.query(planner, a, b)
        if o is None or q is None:
            continue
        assert math.isclose(q.cost, planner.path_cost(list(q.waypoints)), rel_tol=1e-12)
        ratios.append(q.cost / o.cost)
        s_rm, s_rrt = s_rm + q.cost, s_rrt + o.cost
    assert len(ratios) >= 8
    assert s_rm <= s_rrt
    assert float(np.median(ratios)) <= 1.0 + 1e-9
    assert max(ratios) <= 1.25, ratios


def test_towing_routes_drive_forward_only(ctx: SiteContext, vehicle: VehicleModel) -> None:
    planner = _planner(ctx, vehicle, True)
    rm = Roadmap.build(planner)
    assert not rm.allowed[:, :].all()  # the cone behind each heading is not connected
    n = 0
    for a, b in sampled_legs(planner, 6, 9):
        q = rm.query(planner, a, b)
        if q is None:
            continue
        n += 1
        for path in q.paths:
            assert all(length >= 0.0 for _kind, length in path.segments)
            assert planner.path_valid(path)
    assert n >= 4


def test_no_graph_path_falls_back_to_rrt_star_and_says_unreachable(
    vehicle: VehicleModel,
) -> None:
    # a goal inside a closed ring of walls: the roadmap joins nothing, RRT* finds nothing
    ring = prepare_site(site_from_geojson(walled_site_geojson()))
    rm = site_roadmap(ring, vehicle, comms="none")
    a, b = LocalPose(-120.0, -100.0, 0.0), LocalPose(0.0, 0.0, 0.0)
    planner = OmplCarPlanner(
        ring.site,
        ring.terrain,
        vehicle,
        speed_limits(vehicle, 0.0, False),
        False,
        ring.clearance,
        0.5,
        None,
        math.inf,
    )
    assert rm.query(planner, (a.x_m, a.y_m, a.yaw_rad), (b.x_m, b.y_m, b.yaw_rad)) is None
    r = plan_route(ring, a, b, vehicle, comms="none", max_iterations=150, roadmap=rm)
    assert not r.feasible and r.violations[0].constraint == "unreachable"
    # a reachable leg on the same site is routed on the roadmap
    ok = plan_route(ring, a, LocalPose(120.0, 90.0, math.pi / 2), vehicle, comms="none", roadmap=rm)
    assert ok.feasible and ok.verified and ok.stopped_by in ("roadmap", "direct")


def test_a_roadmap_of_other_settings_is_refused(ctx: SiteContext, vehicle: VehicleModel) -> None:
    towed = site_roadmap(ctx, vehicle, towing=True)
    a, b = LocalPose(-167.0, -125.0, 0.0), LocalPose(-60.0, 60.0, 0.0)
    with pytest.raises(InputError, match="roadmap was built for another"):
        plan_route(ctx, a, b, vehicle, towing=False, roadmap=towed)
    with pytest.raises(InputError, match="roadmap was built for another"):
        plan_route(ctx, a, b, vehicle, towing=True, margin_m=0.8, roadmap=towed)
    other = prepare_site(ctx.site, ctx.terrain)  # same map, another distance field object
    with pytest.raises(InputError, match="roadmap was built for another"):
        plan_route(other, a, b, vehicle, towing=True, roadmap=towed)
    r = plan_route(ctx, a, b, vehicle, towing=True, roadmap=towed)
    assert r.feasible and r.stopped_by in ("roadmap", "direct")


def test_the_lattice_stays_bounded_on_a_large_site() -> None:
    from planner.routing.roadmap import DEFAULT_HEADINGS, MAX_NODES, default_spacing_m

    assert default_spacing_m(9.75, 400.0, 300.0, DEFAULT_HEADINGS) == 9.75  # the bundled site
    for w, h in ((3000.0, 3000.0), (10_000.0, 500.0)):
        step = default_spacing_m(9.75, w, h, DEFAULT_HEADINGS)
        assert (w // step) * (h // step) * DEFAULT_HEADINGS <= MAX_NODES
