"""Mission planning speed.

1. The bundled 9-sample auger mission (missions/auger_3x3.yaml) planned and fully verified
   (every route and arm move simulated), as ``planner plan`` does (worker processes plan the
   distinct arm moves while the legs are routed): wall time (target ≤ 10 s), the share of the
   work per stage, and the same plan in one process (``workers=1``) as the baseline, with the
   check that both plans are identical.
2. Growth with the number of samples: 3, 9, 27 and 81 samples (the mission's points, then
   seeded copies on open ground near them), planned with the same settings; printed with the
   ratio of each time to the 3-sample one, against the ratio of sample counts (about linear
   expected).

Wall times on a shared machine are inflated by the other processes; the CPU times (this
process and the workers' share for the arm moves) say what the planner itself spent.

Run: ``python benchmarks/missions.py [--quick] [--no-growth] [--no-baseline]``
(``--quick``: growth part without verification).
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any

import numpy as np

from planner.machines import repo_root
from planner.mission import Mission, load_mission, plan_mission
from planner.mission.schema import SamplePoint
from planner.routing.site import load_site

STAGES = ("prepare", "schedule", "routing", "arm_moves", "timeline")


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


def _run(mission: Mission, workers: int | None = None) -> tuple[float, float, Any]:
    t0, c0 = time.perf_counter(), time.process_time()
    plan = plan_mission(mission, workers=workers)
    return time.perf_counter() - t0, time.process_time() - c0, plan


def _stage_table(plan: Any) -> None:
    st = plan.stage_time_s
    cpu = {s: st.get(f"{s}_cpu", st.get(s, 0.0)) for s in STAGES}
    total = sum(cpu.values()) or 1.0
    print("  stage        wall s    CPU s   share of the CPU work")
    for s in STAGES:
        wall = st.get(s, 0.0)
        note = " (summed over the processes that planned them)" if s == "arm_moves" else ""
        print(f"  {s:10s} {wall:8.2f} {cpu[s]:8.2f}   {100.0 * cpu[s] / total:5.1f} %{note}")
    print(f"  after routing, waiting for the arm moves: {st.get('arm_moves_wait', 0.0):.2f} s wall")


def _same(a: Any, b: Any) -> bool:
    if a.total_duration_s != b.total_duration_s or list(a.moves) != list(b.moves):
        return False
    return all(
        np.array_equal(a.moves[k].result.trajectory.q, b.moves[k].result.trajectory.q)
        and np.array_equal(a.moves[k].result.max_current_A, b.moves[k].result.max_current_A)
        for k in a.moves
    )


def main() -> None:
    quick = "--quick" in sys.argv
    path = repo_root() / "missions" / "auger_3x3.yaml"
    mission = load_mission(path)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    wall, cpu, plan = _run(mission)
    print(
        f"bundled 9-sample auger mission, fully verified: {wall:.2f} s wall "
        f"(target <= 10 s), {cpu:.2f} s CPU here + "
        f"{plan.stage_time_s.get('arm_moves_cpu', 0.0):.2f} s CPU on arm moves in all processes"
    )
    print(
        f"  feasible={plan.feasible} verified={plan.verified} "
        f"mission time {plan.total_duration_s:.1f} s, cache {plan.cache}"
    )
    _stage_table(plan)
    if "--no-baseline" not in sys.argv:
        wall1, cpu1, plan1 = _run(mission, workers=1)
        print(
            f"  baseline, one process: {wall1:.2f} s wall, {cpu1:.2f} s CPU (arm moves "
            f"{plan1.stage_time_s.get('arm_moves_cpu', 0.0):.2f} s) -> speed-up "
            f"{wall1 / wall:.2f}x; identical plan: {_same(plan, plan1)}"
        )
    if "--no-growth" in sys.argv:
        return
    growth = mission
    if quick:
        growth = load_mission(path, {"planning.verify": False})
    times = {}
    for n in (3, 9, 27, 81):
        wall_n, _, plan_n = _run(_grown(growth, n))
        times[n] = wall_n
        method = plan_n.schedule.method if plan_n.schedule else "-"
        bad = [v.where for v in plan_n.violations][:3]
        print(
            f"  {n:3d} samples: {wall_n:7.2f} s, {len(plan_n.trips)} trips, "
            f"feasible={plan_n.feasible} verified={plan_n.verified}, schedule {method}, "
            f"{plan_n.cache.get('misses', 0)} distinct arm moves"
            + (f", failed: {bad}" if bad else "")
        )
    for n, t in times.items():
        print(f"  growth {n:3d}/3 samples = {n / 3:5.1f}x -> time ratio {t / times[3]:5.2f}x")


if __name__ == "__main__":
    main()
