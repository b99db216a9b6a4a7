"""Arm cycles (planner.mission.cycle): the move cache, the auger cycle, the drilling model and
the motors' limits in the soil, planning moves in worker processes."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from planner.errors import InfeasibleError
from planner.mission import (
    MoveCache,
    Router,
    load_mission,
    plan_auger_cycle,
    plan_mission,
    prepare_mission,
)


def test_move_cache_reuses_identical_moves(
    tmp_path: Path, mission_dict: Callable[..., dict[str, Any]], write_yaml: Callable[..., Path]
) -> None:
    m = load_mission(write_yaml(mission_dict(2)))
    from planner.machines import load_arm

    cache = MoveCache(load_arm("auger_arm"), "toppra", verify=False)
    first = plan_auger_cycle(m, "A1", slot=0, cache=cache)
    misses = cache.misses
    assert misses == len(first.moves)  # nothing to reuse inside one cycle
    again = plan_auger_cycle(m, "A2", slot=0, cache=cache)  # same depth and soil as A1
    assert cache.misses == misses and cache.hits == len(again.moves)
    assert all(mv.cache_hit for mv in again.moves)
    # another slot of the fixture: the horizontal axis does not enter the dynamics, so its
    # vertical moves (down, thread, lift, drill, retract, deposit, unthread) are the slot-1
    # moves shifted; only the 4 moves along the fixture are new
    other = plan_auger_cycle(m, "A2", slot=1, cache=cache)
    new = [mv.label for mv in other.moves if not mv.cache_hit]
    assert new == ["stow to over tool 2", "over the point", "over liner 2", "back to stow"]
    np.testing.assert_allclose(other.moves[1].result.trajectory.q[:, 0], 0.07, atol=1e-12)
    misses = cache.misses
    # the spindle angle does not enter the dynamics: a cycle from another spindle angle reuses
    # every move, shifted, and starts where it is asked to
    from planner.mission.cycle import auger_geometry, plan_auger_cycle_moves
    from planner.mission.poses import load_mount

    arm = cache.arm
    geom = auger_geometry(arm, m.auger, m.safety, float(load_mount(arm, None, 0.36).origin_m[2]))
    q0 = geom.q_stow + np.array([0.0, 0.0, 7.5])
    shifted = plan_auger_cycle_moves(cache, geom, 0, 0.10, 1.7, 44.5, m.auger, q_start=q0)
    assert cache.misses == misses
    np.testing.assert_allclose(shifted.moves[0].result.trajectory.q[0], q0, atol=1e-9)
    for a, b in itertools.pairwise(shifted.moves):
        np.testing.assert_allclose(a.result.trajectory.q[-1], b.result.trajectory.q[0], atol=1e-6)


def test_auger_cycle_drills_with_the_pitch_and_is_verified(
    tmp_path: Path, mission_dict: Callable[..., dict[str, Any]], write_yaml: Callable[..., Path]
) -> None:
    data = mission_dict(1)
    data["points"][0]["depth_m"] = 0.01  # short drill: a short simulation
    data["planning"]["verify"] = True
    m = load_mission(write_yaml(data))
    cyc = plan_auger_cycle(m)
    kinds = [mv.kind for mv in cyc.moves]
    assert kinds == [
        "arm_move", "arm_move", "thread_tool", "arm_move", "arm_move", "auger", "retract",
        "arm_move", "deposit", "thread_tool", "arm_move",
    ]  # fmt: skip
    drill = cyc.moves[5].result.trajectory
    dq = drill.q[-1] - drill.q[0]
    # 10 mm + 20 mm approach at 5 mm/rev: spindle turns 2π·0.030/0.005 rad
    assert dq[2] == pytest.approx(2 * math.pi * 0.030 / 0.005, rel=1e-9)
    assert dq[1] == pytest.approx(-0.030, abs=1e-12)
    assert cyc.verified, [v.message for mv in cyc.moves for v in mv.result.violations]
    for mv in cyc.moves:
        assert np.all(mv.result.max_voltage_V <= mv.result.voltage_limit_V + 1e-6)


def test_soil_beyond_the_auger_motor(
    tmp_path: Path,
    mission_dict: Callable[..., dict[str, Any]],
    write_yaml: Callable[..., Path],
    straight_router: Router,
) -> None:
    # spindle: E-0642 (assumed), 40 A peak x 0.0836 N·m/A x 50:1 = 167 N·m at the joint
    data = mission_dict(1)
    data["points"][0]["soil"] = {"torque_Nm": 400.0, "thrust_N": 44.5}
    m = load_mission(write_yaml(data))
    with pytest.raises(InfeasibleError) as exc:
        plan_auger_cycle(m)
    assert exc.value.constraint == "auger_torque" and "A1" in exc.value.where
    plan = plan_mission(m, router=straight_router)
    assert not plan.feasible
    assert plan.binding_constraint == "auger_torque"
    assert plan.violations[0].where == "point A1"


def _drill(arm_overrides: dict[str, Any] | None, torque_Nm: float, verify: bool) -> Any:
    """A 10 mm drill from the surface with the seed's thrust, planned alone; (move, steady)."""
    from planner.machines import load_arm
    from planner.mission.cycle import LoadSpec, steady_drilling

    arm = load_arm("auger_arm", arm_overrides)
    surface, depth, pitch = 0.14, 0.010, 0.005
    per_rad = pitch / (2 * math.pi)
    q0 = np.array([0.36, surface, 0.0])
    q1 = np.array([0.36, surface - depth, depth / per_rad])
    load = LoadSpec(torque_Nm, 44.5, surface)
    move = MoveCache(arm, "toppra", verify, 0.1).plan("auger", "drill", q0, q1, 0.0, load=load)
    steady = steady_drilling(
        arm, load, np.array([0.36, surface - 0.007, 0.0]), np.array([0.0, -per_rad, 1.0]), 0.1
    )
    return move, steady


def test_drilling_time_follows_the_soil_torque_where_the_spindle_voltage_binds() -> None:
    # A 24 V supply on the spindle: V_max/Kb = 289 rad/s at the motor, under its 4800 rpm
    # rating, so the voltage binds and the speed under load (V_lim − Ra·i(τ))/(Kb·n) falls
    # with the soil torque: 5.02 rad/s dry (1.7 N·m), 4.96 rad/s rocky (5.1 N·m), seed 8.1.
    over = {"joints.spindle.motor.V_max_V": 24.0}
    dry, dry_ss = _drill(over, 1.7, verify=True)
    rocky, rocky_ss = _drill(over, 5.1, verify=True)
    for mv, ss in ((dry, dry_ss), (rocky, rocky_ss)):
        r = mv.result
        assert r.simulated and r.verified, [v.message for v in r.violations]  # with the loads
        assert r.binding.constraint == "voltage" and r.binding.joint == "spindle"
        assert ss.binding == "voltage"
        # planned speed deep in the soil (7 mm: past the loads' 5 mm ramp) vs the closed form
        tr = r.trajectory
        k = int(np.argmin(np.abs(tr.q[:, 1] - (0.14 - 0.007))))
        assert tr.qd[k, 2] == pytest.approx(ss.spindle_speed_rad_per_s, rel=2e-3)
    assert rocky_ss.spindle_speed_rad_per_s < dry_ss.spindle_speed_rad_per_s * 0.99

    # the extra time is the soil part of the path at the slower speed: at least the 5 mm
    # past the loads' ramp (2π rad of spindle), at most all 10 mm (4π rad) at the full load
    def extra(rad: float) -> float:
        return rad / rocky_ss.spindle_speed_rad_per_s - rad / dry_ss.spindle_speed_rad_per_s

    assert extra(2 * math.pi) * 0.9 < rocky.duration_s - dry.duration_s < extra(4 * math.pi) * 1.1
    # the simulated spindle current grows with the torque
    assert rocky.result.rms_current_A[2] > dry.result.rms_current_A[2]


def test_bundled_spindle_is_speed_bound_so_soil_changes_current_not_time() -> None:
    # The bundled 60 V supply drives the E-0642 past its 4800 rpm rating at up to ~140 N·m,
    # so the rated speed binds: 1.7 and 40 N·m drill in the same time (the batch finding).
    dry, dry_ss = _drill(None, 1.7, verify=False)
    hard, hard_ss = _drill(None, 40.0, verify=False)
    assert dry_ss.binding == hard_ss.binding == "speed"
    assert dry_ss.spindle_speed_rad_per_s == pytest.approx(4800 * 2 * math.pi / 60 / 50)
    assert hard.duration_s == pytest.approx(dry.duration_s, abs=2e-3)
    assert hard_ss.spindle_current_A > 4 * dry_ss.spindle_current_A


def test_soil_torque_beyond_the_spindle_current_limit_is_infeasible(
    tmp_path: Path, mission_dict: Callable[..., dict[str, Any]], write_yaml: Callable[..., Path]
) -> None:
    from planner.mission.cycle import check_auger_motor

    m = load_mission(write_yaml(mission_dict(1)))
    prep = prepare_mission(m)
    assert prep.auger is not None
    ok = check_auger_motor(prep.arm, prep.auger, m.auger, 140.0, 44.5, 0.1, "point A1")
    # (I_lim·Km − friction)·n: 35.9 A (40 A less 10 % and the feedback reserve) x 0.0836 N·m/A
    assert ok.max_torque_Nm == pytest.approx((35.9 * 0.08361 - 0.12) * 50, rel=0.01)
    with pytest.raises(InfeasibleError) as exc:
        check_auger_motor(prep.arm, prep.auger, m.auger, 150.0, 44.5, 0.1, "point A1")
    assert exc.value.constraint == "auger_torque" and exc.value.where == "point A1"
    assert "144" in exc.value.message  # says how much the spindle can drill


def test_parallel_planning_gives_the_serial_plan() -> None:
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    from planner.machines import load_arm
    from planner.mission.cycle import MoveRequest

    arm = load_arm("auger_arm")
    reqs = [
        MoveRequest("arm_move", f"m{k}", np.array([0.0, 0.33, 0.0]), np.array([0.0, z, 0.0]), p)
        for k, (z, p) in enumerate([(0.27, 0.0), (0.25, 0.0), (0.27, 0.3), (0.30, 0.3)])
    ]
    serial = MoveCache(arm)
    serial.prefetch(reqs)
    parallel = MoveCache(arm)
    with ProcessPoolExecutor(2, mp_context=get_context("fork")) as pool:
        parallel.prefetch(reqs, pool)
    for r in reqs:
        a, b = serial.plan_request(r), parallel.plan_request(r)
        assert a.cache_key == b.cache_key and not b.cache_hit
        assert a.result.verified and b.result.verified
        np.testing.assert_array_equal(a.result.trajectory.q, b.result.trajectory.q)
        np.testing.assert_array_equal(a.result.max_current_A, b.result.max_current_A)
        assert a.simulation is not None and b.simulation is not None
        np.testing.assert_array_equal(a.simulation.current_abs_A, b.simulation.current_abs_A)
        # the downsampled trace keeps the simulation's peaks
        np.testing.assert_array_equal(
            np.max(b.simulation.current_abs_A, axis=0), b.result.max_current_A
        )
        np.testing.assert_array_equal(
            np.max(np.abs(b.simulation.voltage_V), axis=0), b.result.max_voltage_V
        )
    assert serial.misses == parallel.misses == len(reqs)
