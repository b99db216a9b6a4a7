"""One drilling model for the mission planner, the batch screen and the planned drill move:
the screen's time is the mission's, and both are what the planner's drill move takes, checked
against the E-0642's rated speed (an independent number: 4800 rpm, seed D.3)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from planner.batch.cases import drill_steady
from planner.machines import load_arm
from planner.mission import load_mission
from planner.mission.cycle import MoveCache, auger_cycle_requests, check_auger_motor
from planner.mission.drilling import auger_drilling
from planner.mission.plan import prepare_mission

ROOT = Path(__file__).resolve().parents[1]


def _prepared() -> tuple[object, object]:
    m = load_mission(ROOT / "missions" / "auger_3x3.yaml")
    return m, prepare_mission(m)


@pytest.mark.parametrize(
    ("over", "torque_Nm", "binding"),
    [
        (None, 1.7, "speed"),  # the bundled 60 V supply: the rated speed binds
        (None, 20.0, "speed"),
        ({"joints.spindle.motor.V_max_V": 24.0}, 5.1, "voltage"),  # the voltage binds
    ],
)
def test_screen_and_mission_planner_agree_on_drilling_time(
    over: dict[str, float] | None, torque_Nm: float, binding: str
) -> None:
    m, prep = _prepared()
    arm = load_arm("auger_arm", over)
    geom = prep.auger  # type: ignore[attr-defined]
    mission_model = check_auger_motor(
        arm, geom, m.auger, torque_Nm, 44.5, m.planning.headroom, "point A1"
    )
    screen = drill_steady(arm, torque_Nm, 44.5, 0.14, m.auger.pitch_m_per_rev)
    assert mission_model.binding == binding
    assert screen.binding == f"{binding}:spindle"
    t_mission = mission_model.time_to_drill_s(0.14, m.auger.pitch_m_per_rev)
    assert screen.duration_s == pytest.approx(t_mission, rel=1e-12)
    if binding == "speed":
        # 140 mm at 5 mm per turn is 28 turns; 4800 rpm through 50:1 is 1.6 turns/s
        assert screen.duration_s == pytest.approx(28 / (4800 / 60 / 50), rel=1e-9)
    else:
        assert screen.duration_s > 28 / (4800 / 60 / 50) * 1.2


def test_screen_refuses_sustained_overload_with_the_same_steady_state() -> None:
    """40 N·m is within the E-0642's planning (peak) current, so the mission planner plans it;
    the screen, for sustained drilling, refuses the steady current above the continuous rating
    and reports the same steady state."""
    m, prep = _prepared()
    arm = prep.arm  # type: ignore[attr-defined]
    mission_model = check_auger_motor(
        arm,
        prep.auger,
        m.auger,
        40.0,
        44.5,
        m.planning.headroom,
        "A1",  # type: ignore[attr-defined]
    )
    screen = drill_steady(arm, 40.0, 44.5, 0.14, m.auger.pitch_m_per_rev)
    assert not screen.feasible and screen.binding == "current_cont:spindle"
    assert screen.steady is not None
    assert screen.spindle_current_A == pytest.approx(mission_model.spindle_current_A, rel=1e-12)
    assert screen.spindle_current_A > mission_model.continuous_current_A[2]


def test_planned_drill_move_takes_the_steady_time() -> None:
    """toppra's drill move (approach from ground clearance + the hole, soil loads on) lasts
    the steady model's time for that length plus only the short speed-up and stop."""
    m, prep = _prepared()
    geom = prep.auger  # type: ignore[attr-defined]
    arm = prep.arm  # type: ignore[attr-defined]
    depth = 0.14
    reqs = auger_cycle_requests(geom, 0, depth, 1.7, 44.5, m.auger)
    drill = next(r for r in reqs if r.kind == "auger")
    move = MoveCache(arm, "toppra", False, m.planning.headroom).plan_request(drill)
    steady = drill_steady(arm, 1.7, 44.5, depth, m.auger.pitch_m_per_rev)
    stroke = depth + m.safety.ground_clearance_m
    t_steady = stroke * 2 * math.pi / m.auger.pitch_m_per_rev / steady.spindle_speed_rad_per_s
    assert t_steady < move.duration_s < t_steady + 0.1
    # the planned spindle speed in the soil is the model's
    tr = move.result.trajectory
    mid = tr.q.shape[0] // 2
    assert tr.qd[mid, 2] == pytest.approx(steady.spindle_speed_rad_per_s, rel=1e-3)


def test_screen_default_position_does_not_change_the_answer() -> None:
    """The screen evaluates the arm at mid-travel, the mission over its point: at constant speed
    the PPR arm's dynamics do not depend on where, so the two give the same numbers."""
    arm = load_arm("auger_arm")
    a = auger_drilling(arm, 5.1, 44.5, 0.005, 0.1)
    b = auger_drilling(arm, 5.1, 44.5, 0.005, 0.1, drill_position_m=0.05, surface_q2_m=0.2)
    assert a.spindle_speed_rad_per_s == pytest.approx(b.spindle_speed_rad_per_s, rel=1e-12)
    np.testing.assert_allclose(a.current_A, b.current_A, rtol=1e-9, atol=1e-12)
