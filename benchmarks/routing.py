"""Routing benchmark: exactness, time to a first route, cost within 2 s vs a long run, 1 km²,
and the site roadmap against RRT* on sampled legs.

Run: ``python benchmarks/routing.py [--quick] [--roadmap-only] [--legs N]`` (``--quick``: a
10 s reference run instead of 60 s; ``--roadmap-only``: only the roadmap part, ``--legs`` legs
per mode, default 40). Prints figures and ratios against baselines measured in this process.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from ompl import base as ob

from planner.machines import load_vehicle
from planner.machines.loader import repo_root
from planner.routing import LocalPose, load_site, plan_route, prepare_site, site_from_geojson
from planner.routing.examples import sampled_legs
from planner.routing.ompl_planner import OmplCarPlanner
from planner.routing.roadmap import Roadmap
from planner.routing.route import SiteContext
from planner.routing.speed import speed_limits


def roadmap_vs_rrt(ctx: SiteContext, n_legs: int) -> None:
    """Routed cost and time per leg: the site roadmap (lazy A* + smoothing) against the
    mission's RRT* (600 iterations, seed 1), both priced with the planner's exact cost."""
    vehicle = load_vehicle("guide_vehicle")
    for towing in (False, True):
        planner = OmplCarPlanner(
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
        rm = Roadmap.build(planner)
        ratios, t_rm, t_rrt, t_fail = [], [], [], []
        s_rm, s_rrt, fallback, neither, rm_only = 0.0, 0.0, 0, 0, 0
        for a, b in sampled_legs(planner, n_legs, 11 + int(towing)):
            t0 = time.perf_counter()
            q = rm.query(planner, a, b)
            t_rm.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            o = planner.plan(a, b, math.inf, 600, 1)
            t_rrt.append(time.perf_counter() - t0)
            if q is None:
                fallback += 1  # the mission would route it with this very RRT*
                t_fail.append(t_rm[-1])
            if o is None:
                neither += int(q is None)
                rm_only += int(q is not None)
                continue
            c = o.cost if q is None else q.cost
            ratios.append(c / o.cost)
            s_rm += c
            s_rrt += o.cost
        r = np.asarray(ratios)
        name = "Dubins (towing)" if towing else "Reeds–Shepp"
        print(
            f"roadmap vs RRT*, {name}, {len(r)} legs both routed ({n_legs} sampled; roadmap "
            f"fell back to RRT* on {fallback}, routed {rm_only} RRT* did not, neither {neither}):"
            f" cost ratio median {np.median(r):.3f}, p10 {np.percentile(r, 10):.3f}, p90 "
            f"{np.percentile(r, 90):.3f}, max {r.max():.3f}; {np.mean(r < 1 - 1e-6):.0%} cheaper, "
            f"{np.mean(r > 1 + 1e-6):.0%} dearer; summed cost {s_rm:.0f} s vs {s_rrt:.0f} s "
            f"({s_rm / s_rrt:.3f}); time per leg median {1e3 * np.median(t_rm):.0f} ms vs "
            f"{1e3 * np.median(t_rrt):.0f} ms, in total {sum(t_rm):.1f} s vs {sum(t_rrt):.1f} s "
            f"(the roadmap's first queries price its edges; its searches that joined no path "
            f"took {sum(t_fail):.1f} s)"
        )


def _square_site(half_deg_lon: float, half_deg_lat: float, n_obstacles: int, seed: int) -> object:
    lon0, lat0 = -119.6, 46.5
    rng = np.random.default_rng(seed)

    def box(cx: float, cy: float, hx: float, hy: float) -> list[list[list[float]]]:
        return [
            [
                [cx - hx, cy - hy],
                [cx + hx, cy - hy],
                [cx + hx, cy + hy],
                [cx - hx, cy + hy],
                [cx - hx, cy - hy],
            ]
        ]

    feats = [
        {
            "type": "Feature",
            "properties": {"kind": "boundary"},
            "geometry": {
                "type": "Polygon",
                "coordinates": box(lon0, lat0, half_deg_lon, half_deg_lat),
            },
        },
        {
            "type": "Feature",
            "properties": {"kind": "base"},
            "geometry": {
                "type": "Polygon",
                "coordinates": box(
                    lon0 - 0.85 * half_deg_lon, lat0 - 0.85 * half_deg_lat, 0.0002, 0.00015
                ),
            },
        },
    ]
    for _ in range(n_obstacles):
        cx = lon0 + rng.uniform(-0.6, 0.6) * half_deg_lon
        cy = lat0 + rng.uniform(-0.6, 0.6) * half_deg_lat
        feats.append(
            {
                "type": "Feature",
                "properties": {"kind": "obstacle"},
                "geometry": {
                    "type": "Polygon",
                    "coordinates": box(
                        cx, cy, rng.uniform(0.0001, 0.0004), rng.uniform(0.0001, 0.0003)
                    ),
                },
            }
        )
    return site_from_geojson({"type": "FeatureCollection", "features": feats})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="10 s reference instead of 60 s")
    ap.add_argument("--roadmap-only", action="store_true", help="only roadmap vs RRT*")
    ap.add_argument("--legs", type=int, default=40, help="sampled legs per mode (roadmap part)")
    args = ap.parse_args()
    if args.roadmap_only:
        sites = repo_root() / "missions" / "sites"
        roadmap_vs_rrt(
            prepare_site(
                load_site(sites / "hanford_200w.geojson"),
                terrain_path=sites / "hanford_200w_dem.asc",
            ),
            args.legs,
        )
        return
    ref_s = 10.0 if args.quick else 60.0
    vehicle = load_vehicle("guide_vehicle")
    radius = vehicle.steering.min_turn_radius_m.v

    # 1. free space: route length vs OMPL's exact Reeds–Shepp / Dubins distance
    free = prepare_site(_square_site(0.004, 0.004, 0, 1))  # type: ignore[arg-type]
    rng = np.random.default_rng(0)
    worst = {False: 0.0, True: 0.0}
    for _ in range(5):
        a = LocalPose(*rng.uniform(-120, 120, 2), rng.uniform(-math.pi, math.pi))
        b = LocalPose(*rng.uniform(-120, 120, 2), rng.uniform(-math.pi, math.pi))
        for towing in (False, True):
            r = plan_route(
                free, a, b, vehicle, towing=towing, comms="none", max_iterations=30, simulate=False
            )
            sp = ob.DubinsStateSpace(radius) if towing else ob.ReedsSheppStateSpace(radius)
            sa, sb = sp.allocState(), sp.allocState()
            sa.setX(a.x_m), sa.setY(a.y_m), sa.setYaw(a.yaw_rad)
            sb.setX(b.x_m), sb.setY(b.y_m), sb.setYaw(b.yaw_rad)
            if r.stopped_by == "direct":
                worst[towing] = max(worst[towing], abs(r.length_m - sp.distance(sa, sb)))
    print(
        f"free space |route length − exact|: Reeds–Shepp {worst[False]:.2e} m, "
        f"Dubins {worst[True]:.2e} m (target ≤ 1e-6)"
    )

    # 2. the bundled 400 m × 300 m site with a dozen obstacles
    sites = repo_root() / "missions" / "sites"
    ctx = prepare_site(
        load_site(sites / "hanford_200w.geojson"), terrain_path=sites / "hanford_200w_dem.asc"
    )
    lim = speed_limits(vehicle, 0.0)
    planner = OmplCarPlanner(
        ctx.site,
        ctx.terrain,
        vehicle,
        lim,
        False,
        ctx.clearance,
        0.5,
        ctx.site.station_xy_m,
        vehicle.comms.radio_range_m.v,
    )
    queries = [
        ((-167.0, -125.0, 0.0), (140.0, 80.0, math.pi / 2)),
        ((-167.0, -125.0, 0.0), (-60.0, 60.0, 0.0)),
        ((-120.0, -40.0, math.pi), (90.0, -70.0, 0.0)),
    ]
    big = 10**9
    for qi, (a, b) in enumerate(queries):
        why = planner.why_invalid(a) or planner.why_invalid(b)
        assert not why, why
        t0 = time.perf_counter()
        short = planner.plan(a, b, 2.0, big, seed=1)
        t_short = time.perf_counter() - t0
        long = planner.plan(a, b, ref_s, big, seed=1)
        assert short is not None and long is not None
        print(
            f"query {qi}: first valid route {short.first_solution_s:.3f} s (target ≤ 1 s); "
            f"cost in 2 s {short.cost:.1f} s (wall {t_short:.2f} s, {short.iterations} it) vs "
            f"{ref_s:.0f} s run {long.cost:.1f} s ({long.iterations} it): ratio "
            f"{short.cost / long.cost:.3f} (target ≤ 1.05; stopped by {short.stopped_by})"
        )

    # 2b. typical mission legs (the bundled auger mission's: base → site, between two samples,
    # site → base) at the mission's default cap of 600 iterations, verification included
    legs = [
        ((-167.5, -126.0, 0.0), (-124.79, -39.64, math.pi / 3)),
        ((-69.588, 56.004, 0.0), (-61.644, 57.209, math.pi / 6)),
        ((90.204, -72.644, math.pi / 3), (-167.5, -126.0, 0.0)),
    ]
    times, ok = [], 0
    for a, b in legs:
        t0 = time.perf_counter()
        leg = plan_route(
            ctx, LocalPose(*a), LocalPose(*b), vehicle, max_iterations=600, time_budget_s=10.0
        )
        times.append(time.perf_counter() - t0)
        ok += int(leg.verified)
    print(
        f"mission legs: {np.mean(times):.3f} s per leg on average (max {max(times):.3f} s), "
        f"{ok}/{len(legs)} verified (target ≤ 0.3 s per leg on an idle machine)"
    )

    # 3. a 1 km² site with 40 obstacles: time to a verified route
    km = prepare_site(_square_site(0.0065, 0.0045, 40, 3))  # type: ignore[arg-type]
    t0 = time.perf_counter()
    r = plan_route(
        km,
        LocalPose(-420.0, -420.0, 0.0),
        LocalPose(420.0, 400.0, math.pi / 2),
        vehicle,
        time_budget_s=3.0,
        max_iterations=10**9,
        seed=2,
    )
    print(
        f"1 km² site: {r.compute_time_s:.2f} s in plan_route (total {time.perf_counter() - t0:.2f}"
        f" s incl. distance field) for {r.length_m:.0f} m, verified={r.verified} "
        f"(target ≤ 5 s)"
    )

    # 4. determinism: same seed twice (iteration cap), then another seed
    kw = dict(max_iterations=300, time_budget_s=60.0, simulate=False)
    a, b = LocalPose(-167.0, -125.0, 0.0), LocalPose(140.0, 80.0, math.pi / 2)
    r1 = plan_route(ctx, a, b, vehicle, seed=7, **kw)  # type: ignore[arg-type]
    r2 = plan_route(ctx, a, b, vehicle, seed=7, **kw)  # type: ignore[arg-type]
    r3 = plan_route(ctx, a, b, vehicle, seed=8, **kw)  # type: ignore[arg-type]
    same = r1.segments == r2.segments
    print(
        f"determinism: seed 7 twice identical={same} (stopped by {r1.stopped_by}); "
        f"seed 8 cost/seed 7 cost = {r3.cost / r1.cost:.3f}"
    )

    # 5. the site roadmap against RRT* on sampled legs
    roadmap_vs_rrt(ctx, args.legs)


if __name__ == "__main__":
    main()
