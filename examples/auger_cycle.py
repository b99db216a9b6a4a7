"""Plan and verify one auger cycle alone (thread a tool on, drill, deposit, unthread).

Run: ``python examples/auger_cycle.py``. The point is drilled 20 mm deep in rocky soil (5.1 N·m,
44.5 N, seed 8.1); every move is time-optimal (toppra) and checked by forward simulation.
"""

from __future__ import annotations

from planner.machines import repo_root
from planner.mission import load_mission, plan_auger_cycle


def main() -> None:
    mission = load_mission(repo_root() / "missions" / "auger_3x3.yaml", {"points.A3.depth_m": 0.02})
    cycle = plan_auger_cycle(mission, "A3", slot=0)
    for mv in cycle.moves:
        b = mv.result.binding
        limit = f"{b.constraint} on {b.joint}" if b is not None else "-"
        print(f"{mv.kind:12s} {mv.duration_s:7.3f} s verified={mv.verified}  {mv.label}  ({limit})")
    print(f"cycle: {cycle.duration_s:.2f} s, verified={cycle.verified}")


if __name__ == "__main__":
    main()
