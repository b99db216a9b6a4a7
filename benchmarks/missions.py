"""Mission planning speed.

1. The bundled 9-sample auger mission (missions/auger_3x3.yaml) planned and fully verified
   (every route and arm move simulated): wall time and its share per stage (target ≤ 10 s).
2. Growth with the number of samples: 3, 9, 27 and 81 samples (clusters of three points copied
   around the site's open ground), planned with the same settings; printed with the ratio of
   each time to the 3-sample one, against the ratio of sample counts (about linear expected).

Run: ``python benchmarks/missions.py [--quick]`` (``--quick``: growth part without verification).
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np

from planner.machines import repo_root
from planner.mission import Mission, load_mission, plan_mission
from planner.mission.schema import SamplePoint
from planner.routing.site import load_site


def _grown(mission: Mission, n: int) -> Mission:
    """``n`` samples: the mission's points, then seeded copies on open ground near them."""
    site = load_site(mission.site.map)
    rng = np.random.default_rng(0)
    pts = list(mission.points[:n])
    base_pts = mission.points
    k = 0
    while len(pts) < n:
        src = base_pts[k % len(base_pts)]
        x, y = site.frame.to_local(src.lon_deg, src.lat_deg)
        for _ in range(100):
            dx, dy = rng.uniform(-25.0, 25.0, 2)
            if site.where(float(x) + dx, float(y) + dy) == "open ground":
                break
        lon, lat = site.frame.to_lonlat(float(x) + dx, float(y) + dy)
        pts.append(
            SamplePoint(
                id=f"G{len(pts):03d}",
                lon_deg=float(lon),
                lat_deg=float(lat),
                depth_m=src.depth_m,
                soil=src.soil,
            )
        )
        k += 1
    return mission.model_copy(update={"points": pts})


def _run(mission: Mission) -> tuple[float, Any]:
    t0 = time.perf_counter()
    plan = plan_mission(mission)
    return time.perf_counter() - t0, plan


def main() -> None:
    quick = "--quick" in sys.argv
    path = repo_root() / "missions" / "auger_3x3.yaml"
    mission = load_mission(path)
    wall, plan = _run(mission)
    print(f"bundled 9-sample auger mission, fully verified: {wall:.2f} s (target <= 10 s)")
    print(
        f"  feasible={plan.feasible} verified={plan.verified} "
        f"mission time {plan.total_duration_s:.0f} s, cache {plan.cache}"
    )
    total = plan.stage_time_s["total"]
    for stage, t in plan.stage_time_s.items():
        if stage != "total":
            print(f"  {stage:10s} {t:7.2f} s  {100.0 * t / total:5.1f} %")
    growth = mission
    if quick:
        growth = load_mission(path, {"planning.verify": False})
    times = {}
    for n in (3, 9, 27, 81):
        wall_n, plan_n = _run(_grown(growth, n))
        times[n] = wall_n
        method = plan_n.schedule.method if plan_n.schedule else "-"
        print(
            f"  {n:3d} samples: {wall_n:7.2f} s, {len(plan_n.trips)} trips, "
            f"feasible={plan_n.feasible}, schedule {method}"
        )
    for n, t in times.items():
        print(f"  growth {n:3d}/3 samples = {n / 3:5.1f}x -> time ratio {t / times[3]:5.2f}x")


if __name__ == "__main__":
    main()
