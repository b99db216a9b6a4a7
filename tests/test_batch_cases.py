"""Case functions (planner.batch.cases, planner.batch.missions): the closed-form drilling
screen, mission cases against the mission planner, generated sites."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from batch_helpers import write_study

from planner.batch import (
    drill_steady,
    load_study,
    run_study,
)
from planner.data import missions_dir
from planner.dynamics import ActuatorSet, RigidBody
from planner.machines import load_arm


def test_drill_steady_matches_the_actuator_model() -> None:
    """The screen's top speed puts the binding limit exactly at its planning value in the
    (independent) vectorised actuator model — the no-load (rated) speed on the bundled 60 V
    supply, the voltage limit (V_max less the 10 % headroom) on a 24 V one — and its currents
    are the model's currents."""
    from planner.trajectory import PlanningLimits

    cases = (
        ({"joints.spindle.transmission.ratio": 50.0}, 0.005, "speed:spindle"),
        ({"joints.spindle.motor.V_max_V": 24.0}, 0.005, "voltage:spindle"),
        ({"joints.spindle.transmission.ratio": 50.0}, 1.0, "speed:vertical"),
    )
    for over, lead, binds in cases:
        arm = load_arm("auger_arm", over)
        act = ActuatorSet(arm)
        body = RigidBody(arm, payload_kg=0.0)
        lim = PlanningLimits.from_actuators(act, 0.1, 0.1)
        r = drill_steady(arm, 5.1, 44.5, 0.14, lead)
        assert r.feasible and r.binding == binds, r
        assert r.feed_m_per_s == pytest.approx(lead / (2 * math.pi) * r.spindle_speed_rad_per_s)
        # drilling goes down: the vertical joint moves along -d2 (y0 points down) against the
        # thrust, the spindle against the torque; gravity as the rigid body has it
        qd = np.array([0.0, -r.feed_m_per_s, r.spindle_speed_rad_per_s])
        q = np.array([0.3, 0.1, 0.0])
        tau = body.rnea(q, qd, np.zeros(3)) + np.array([0.0, -44.5, 5.1])
        st = act.voltage_for(qd, np.zeros(3), tau)
        k = 2 if binds.endswith("spindle") else 1
        if binds.startswith("speed"):
            assert abs(qd[k]) == pytest.approx(lim.speed[k], rel=1e-12)
        else:
            assert abs(st.voltage_V[k]) == pytest.approx(lim.voltage_V[k], rel=1e-9)
            assert lim.voltage_V[k] == pytest.approx(0.9 * 24.0)
        assert np.all(np.abs(st.voltage_V[1:]) <= lim.voltage_V[1:] * (1 + 1e-9))
        assert abs(st.current_A[2]) == pytest.approx(r.spindle_current_A, rel=1e-9)
        assert abs(st.current_A[1]) == pytest.approx(r.vertical_current_A, rel=1e-9)
        assert r.duration_s == pytest.approx(0.14 / r.feed_m_per_s)
    # the bundled arm drills 140 mm (28 turns at 5 mm) at the E-0642's 4800 rpm through 50:1
    r = drill_steady(load_arm("auger_arm"), 1.7, 44.5, 0.14, 0.005)
    assert r.duration_s == pytest.approx(28 * 50 / (4800 / 60))  # 17.5 s
    # 20 N·m through 10:1 asks the E-0642 for more than its continuous current
    weak = load_arm("auger_arm", {"joints.spindle.transmission.ratio": 10.0})
    r = drill_steady(weak, 20.0, 44.5, 0.14, 0.005)
    assert not r.feasible and r.binding == "current_cont:spindle"
    assert r.spindle_current_A > weak.joint("spindle").motor.I_cont_A
    # beyond the planning current (I_peak less headroom and reserve) the soil is refused
    r = drill_steady(weak, 60.0, 44.5, 0.14, 0.005)
    assert not r.feasible and r.binding == "auger_torque:spindle"


def _one_point_mission(tmp: Path) -> Path:
    """The first point of the bundled auger mission alone, unverified: a mission case in ~1 s."""
    base = yaml.safe_load((missions_dir() / "studies" / "base" / "auger_one_trip.yaml").read_text())
    base["site"] = {"map": str(missions_dir() / "sites" / "hanford_200w.geojson")}
    base["points"] = base["points"][:1]
    base["planning"] = {"route_time_budget_s": 0.2, "seed": 0, "verify": False}
    return write_study(tmp, "one.yaml", base)


def test_mission_cases_match_the_mission_planner(tmp_path: Path) -> None:
    """The default case function plans the mission with the case's overrides: its rows are what
    the mission planner gives for the same overrides through its own loader."""
    from planner.mission import load_mission, plan_mission

    mission = _one_point_mission(tmp_path)
    study = {
        "name": "one_point_soil",
        "mission": "one.yaml",
        "axes": [
            {
                "path": "mission.points.*.soil.torque_Nm",
                "name": "soil_torque_Nm",
                "values": [1.7, {"value": 1770.0, "unit": "lb-in"}],  # 200 N·m: beyond the motor
            }
        ],
    }
    s, p = load_study(write_study(tmp_path, "study.yaml", study))
    table = run_study(s, p, tmp_path / "out", workers=0, progress=False).table
    assert table["error"].isna().all(), table["error"].tolist()
    assert table["feasible"].tolist() == [True, False]
    assert table["binding_constraint"].iat[1] == "auger_torque"
    for row, torque in zip(table.itertuples(), (1.7, 1770.0 * 0.1129848290276167), strict=True):
        assert row.soil_torque_Nm == pytest.approx(torque, rel=1e-12)
        direct = plan_mission(
            load_mission(mission, {"points.A1.soil": {"torque_Nm": torque, "thrust_N": 44.5}})
        )
        assert row.feasible == direct.feasible
        assert row.total_duration_s == pytest.approx(direct.total_duration_s, rel=1e-9)
        assert row.binding_constraint == direct.binding_constraint


def test_generated_sites_are_deterministic_and_usable() -> None:
    from shapely.geometry import Point

    from planner.batch.missions import generate_site
    from planner.batch.study import SiteGenerator
    from planner.routing.site import site_from_geojson

    gen = SiteGenerator(seed=3, n_points=8, n_obstacles=4).model_dump()
    a, b = generate_site(gen), generate_site(gen)
    assert a == b and generate_site({**gen, "seed": 4}) != a
    site = site_from_geojson(a["geojson"])
    assert len(site.obstacles) == 4 and site.base is not None
    xs, ys = site.frame.to_local(
        np.array([p["lon_deg"] for p in a["points"]]), np.array([p["lat_deg"] for p in a["points"]])
    )
    for x, y in zip(xs, ys, strict=True):
        p = Point(float(x), float(y))
        assert site.where(float(x), float(y)) == "open ground"
        assert min(o.polygon.distance(p) for o in site.obstacles) >= gen["clearance_m"] - 1e-6
        assert site.boundary.exterior.distance(p) >= 8.0 - 1e-6
