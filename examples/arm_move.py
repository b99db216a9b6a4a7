"""Plan one arm move for a controller: time-optimal under the motor limits, verified.

Run: ``python examples/arm_move.py``. The auger arm moves from its stowed pose (over tool 1)
to over the drilling point; joint units are m, m, rad.
"""

from __future__ import annotations

import numpy as np

from planner.machines import load_arm
from planner.mission import MoveCache, plan_arm_move


def main() -> None:
    arm = load_arm("auger_arm")
    cache = MoveCache(arm)
    q_from = np.array([0.0, 0.33, 0.0])
    q_to = np.array([0.36, 0.16, 0.0])
    move = plan_arm_move(arm, q_from, q_to, payload_kg=0.3, cache=cache)
    again = plan_arm_move(arm, q_from, q_to, payload_kg=0.3, cache=cache)
    r = move.result
    print(f"duration {r.duration_s:.3f} s, verified={r.verified}, reused={again.cache_hit}")
    print(f"max |V| {np.round(r.max_voltage_V, 1)} V of {r.voltage_limit_V} V")
    print(f"max |I| {np.round(r.max_current_A, 1)} A of {r.current_limit_A} A")
    print(f"tracking error {r.max_tracking_error_m * 1e3:.3f} mm; binding {r.binding}")


if __name__ == "__main__":
    main()
