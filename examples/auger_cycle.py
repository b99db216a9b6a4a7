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
    d = cycle.drill
    if d is not None:
        print(
            f"drilling: spindle {d.spindle_speed_rad_per_s:.2f} rad/s in the soil at "
            f"{d.spindle_current_A:.1f} A, limited by {d.binding} ({d.binding_joint}); "
            f"the spindle drills at most {d.max_torque_Nm:.0f} N·m"
        )
    drill = next(mv for mv in cycle.moves if mv.kind == "auger")
    if drill.simulation is not None:
        s = drill.simulation
        print(
            f"simulated drill: peak |I| {s.current_abs_A.max(axis=0).round(1)} A "
            f"(I_peak {s.current_max_A} A), peak |V| {abs(s.voltage_V).max(axis=0).round(1)} V"
        )


if __name__ == "__main__":
    main()
