"""Load the bundled auger mission, plan its first site (three samples), read the typed results.

Run: ``python examples/mission_plan.py [OUT_DIR]`` (writes plan.json, trajectories/, report.html
when OUT_DIR is given). Verification is off here to keep the example quick; the CLI and the
benchmark plan the full mission verified.
"""

from __future__ import annotations

import sys
from pathlib import Path

from planner.data import example_mission
from planner.mission import load_mission, plan_mission, write_outputs


def main() -> None:
    mission = load_mission(
        example_mission("auger_3x3"),
        {"planning.verify": False, "planning.route_time_budget_s": 0.3},
    )
    first_site = mission.model_copy(update={"points": mission.points[:3]})
    plan = plan_mission(first_site)
    print(f"feasible={plan.feasible} total={plan.total_duration_s:.0f} s trips={len(plan.trips)}")
    for trip in plan.trips:
        print(f"  trip {trip.index}: {trip.sample_ids} {trip.start_s:.0f}-{trip.end_s:.0f} s")
    for act in plan.activities[:6]:
        print(f"  {act.kind:12s} {act.start_s:8.1f} {act.end_s:8.1f}  {act.label}")
    print(f"binding: {plan.binding_constraint} ({plan.binding_where})")
    if len(sys.argv) > 1:
        write_outputs(plan, Path(sys.argv[1]))


if __name__ == "__main__":
    main()
