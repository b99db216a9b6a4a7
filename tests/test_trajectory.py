"""Time-optimal trajectories under the DC-motor limits: the √x convexification is
conservative in the exact model, plans track in the simulator, bad input is answered."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from planner.cli.main import app
from planner.dynamics import ActuatorSet, RigidBody
from planner.errors import InfeasibleError, InputError
from planner.machines.loader import load_arm
from planner.machines.schema import ArmModel
from planner.trajectory import (
    PlanningLimits,
    joint_path,
    plan_move,
    plan_tool_move,
    sample_profile,
    solve_toppra,
)


@pytest.fixture(scope="module")
def arms() -> dict[str, ArmModel]:
    return {name: load_arm(name) for name in ("trailer_arm", "auger_arm")}


def _random_moves(arm: ArmModel, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    lo = np.array([j.lower.v for j in arm.joints])
    hi = np.array([j.upper.v for j in arm.joints])
    # The auger spindle is continuous (±1e4 rad numeric bounds): a few turns are realistic.
    lo = np.where([j.continuous for j in arm.joints], -6.0, lo)
    hi = np.where([j.continuous for j in arm.joints], 6.0, hi)
    return [
        (lo + (hi - lo) * rng.random(arm.dof), lo + (hi - lo) * rng.random(arm.dof))
        for _ in range(count)
    ]


def _exact_motor(
    arm: ArmModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, payload_kg: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Voltage and current of the exact model, independent of the planner's coefficients:
    pinocchio RNEA per sample, then V = Ra/Km·τm + Kb·θ̇m (ActuatorSet)."""
    rb = RigidBody(arm, payload_kg=payload_kg)
    act = ActuatorSet(arm)
    tau = np.array([rb.rnea(a, b, c) for a, b, c in zip(q, qd, qdd, strict=True)])
    st = act.voltage_for(qd, qdd, tau)
    return st.voltage_V, st.current_A


@pytest.mark.parametrize("name,seed", [("trailer_arm", 11), ("auger_arm", 12)])
def test_convexified_plans_never_need_more_than_vmax_in_the_exact_model(
    arms: dict[str, ArmModel], name: str, seed: int
) -> None:
    arm = arms[name]
    rb, act = RigidBody(arm), ActuatorSet(arm)
    limits = PlanningLimits.from_actuators(act)
    for q0, q1 in _random_moves(arm, 5, seed):
        path = joint_path(arm, q0, q1, None, limits.speed)
        sol = solve_toppra(rb, act, path, limits)
        # The convex–concave iteration never makes a move slower (solves 1 and 2 are always in
        # the first run: it needs two to see convergence).
        assert sol.durations_s[1] <= sol.durations_s[0] * (1 + 1e-6)
        # Fine grid: 20 kHz, ~20× finer than the toppra grid for these moves.
        smp = sample_profile(path, sol, 20000.0)
        v, i = _exact_motor(arm, smp.q, smp.qd, smp.qdd)
        ratio_v = np.max(np.abs(v), axis=0) / act.V_max_V
        assert np.all(ratio_v <= 1.0 + 1e-4), ratio_v
        assert np.all(np.max(np.abs(i), axis=0) <= act.I_peak_A * (1 + 1e-4))
        assert np.all(np.max(np.abs(smp.qd), axis=0) <= limits.speed * (1 + 1e-6))
        # Time-optimal means some limit is reached: the plan is not merely safe.
        active = max(
            float(np.max(sol.voltage_ratio)),
            float(np.max(sol.current_ratio)),
            float(np.max(sol.speed_ratio)),
        )
        assert active >= 0.99


def test_constant_torque_plan_needs_more_than_vmax_at_speed(arms: dict[str, ArmModel]) -> None:
    arm = arms["trailer_arm"]
    rb, act = RigidBody(arm), ActuatorSet(arm)
    limits = PlanningLimits.from_actuators(act)
    path = joint_path(arm, [0.05, -0.6, -1.5], [0.7, 0.6, 1.5], None, limits.speed)
    naive = solve_toppra(rb, act, path, limits, voltage_rows=False)
    motor = solve_toppra(rb, act, path, limits)
    smp = sample_profile(path, naive, 5000.0)
    v, _ = _exact_motor(arm, smp.q, smp.qd, smp.qdd)
    # Peak torque up to the no-load speed: the shoulder would need far more than 60 V.
    assert np.max(np.abs(v[:, 0])) > 1.3 * act.V_max_V[0]
    assert naive.duration_s < motor.duration_s


@pytest.mark.parametrize(
    "name,q0,q1",
    [
        ("trailer_arm", [0.1, -0.5, -1.0], [0.6, 0.5, 1.5]),
        ("trailer_arm", [0.7, 0.3, 0.5], [0.2, -0.2, -0.4]),
        ("auger_arm", [0.02, 0.30, 0.0], [0.35, 0.05, 3.0]),
        ("auger_arm", [0.30, 0.02, 2.0], [0.10, 0.25, -4.0]),
    ],
)
def test_every_plan_is_verified_by_simulation(
    arms: dict[str, ArmModel], name: str, q0: list[float], q1: list[float]
) -> None:
    res = plan_move(arms[name], q0, q1)
    assert res.simulated and res.verified, [v.message for v in res.violations]
    assert res.max_tracking_error_m <= 1e-3
    act = ActuatorSet(arms[name])
    assert np.all(res.max_current_A <= act.I_peak_A * (1 + 1e-6))
    assert np.all(res.max_voltage_V <= act.V_max_V * (1 + 1e-9))
    assert res.rms_current_A.shape == (3,) and np.all(res.rms_current_A > 0)
    assert res.binding is not None and res.binding.share > 0.3
    np.testing.assert_allclose(res.trajectory.q[-1], q1, atol=1e-9)


def test_shoulder_lift_is_voltage_bound(arms: dict[str, ArmModel]) -> None:
    # Lifting 122 kg with the ball screw: the E-0644 runs out of voltage, not current.
    res = plan_move(arms["trailer_arm"], [0.0, 0.0, 0.0], [0.7, 0.0, 0.0], verify=False)
    assert res.binding is not None
    assert (res.binding.constraint, res.binding.joint) == ("voltage", "shoulder")
    act = ActuatorSet(arms["trailer_arm"])
    # Cruise speed where V_max balances back-EMF, viscous drop and the lifting current.
    cruise = float(np.max(res.trajectory.qd[:, 0]))
    assert 0.7 * act.joint_speed_limit()[0] < cruise < act.joint_speed_limit()[0]


def test_zero_length_move(arms: dict[str, ArmModel]) -> None:
    q = [0.3, 0.1, -0.2]
    res = plan_move(arms["trailer_arm"], q, q)
    assert res.duration_s == 0.0
    assert res.trajectory.time_s.shape == (1,)
    assert res.verified
    np.testing.assert_allclose(res.trajectory.qd, 0.0)
    # Holding the shoulder against gravity still takes a voltage (the ball screw back-drives).
    assert res.trajectory.voltage_V[0, 0] > 0.0


def test_csv_has_the_columns_at_1khz(arms: dict[str, ArmModel], tmp_path: Path) -> None:
    res = plan_move(arms["auger_arm"], [0.1, 0.1, 0.0], [0.2, 0.2, 1.0], verify=False)
    out = res.write_csv(tmp_path / "move.csv")
    with out.open() as fh:
        rows = list(csv.reader(fh))
    header = [
        "time_s",
        "q1",
        "q2",
        "q3",
        "qd1",
        "qd2",
        "qd3",
        "qdd1",
        "qdd2",
        "qdd3",
        "V1",
        "V2",
        "V3",
    ]
    assert rows[0] == header
    data = np.array(rows[1:], dtype=float)
    np.testing.assert_allclose(np.diff(data[:, 0]), 1e-3, atol=1e-9)
    assert data[-1, 0] >= res.duration_s - 1e-12
    np.testing.assert_allclose(data[-1, 1:4], [0.2, 0.2, 1.0], atol=1e-8)


def test_via_points_and_tool_points(arms: dict[str, ArmModel]) -> None:
    arm = arms["trailer_arm"]
    via = [0.4, 0.3, 0.8]
    res = plan_move(arm, [0.1, -0.3, -0.5], [0.6, -0.1, 1.2], via=[via], verify=False)
    # Passes through the via point: within one 1 kHz step of it.
    d = np.min(np.max(np.abs(res.trajectory.q - np.array(via)), axis=1))
    assert d <= 1e-3 * np.max(np.abs(res.trajectory.qd)) + 1e-9
    rb = RigidBody(arm)
    target = rb.p_tool_in_base_m(np.array([0.5, 0.2, 0.9]))
    res2 = plan_tool_move(arm, [0.1, -0.3, -0.5], target, verify=False)
    np.testing.assert_allclose(rb.p_tool_in_base_m(res2.trajectory.q[-1]), target, atol=1e-6)


def test_loads_and_cache(arms: dict[str, ArmModel]) -> None:
    arm = arms["auger_arm"]

    # Drilling down: 44.5 N of thrust against the feed (+q2 raises the tool, 8.6) and 5.1 N·m of
    # soil torque against the spindle (seed 8.2.2, rocky soil).
    def soil(t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return np.array([0.0, 44.5, -5.1 * np.sign(qd[2])])

    # (the cache of planned moves is planner.mission.MoveCache, tested with the mission stage)
    a = plan_move(arm, [0.2, 0.2, 0.0], [0.2, 0.06, 20.0], external_load=soil)
    assert a.verified, [v.message for v in a.violations]
    free = plan_move(arm, [0.2, 0.2, 0.0], [0.2, 0.06, 20.0], verify=False)
    assert a.duration_s >= free.duration_s - 1e-9


def test_library_errors(arms: dict[str, ArmModel]) -> None:
    arm = arms["trailer_arm"]
    with pytest.raises(InputError, match="upper_arm"):
        plan_move(arm, [0.1, 0.0, 0.0], [0.1, 1.2, 0.0])
    with pytest.raises(InputError, match="capacity"):
        plan_move(arm, [0.1, 0.0, 0.0], [0.2, 0.0, 0.0], payload_kg=40.0)
    with pytest.raises(InputError, match="method"):
        plan_move(arm, [0.1, 0.0, 0.0], [0.2, 0.0, 0.0], method="totg")
    with pytest.raises(InputError, match="3 values"):
        plan_move(arm, [0.1, 0.0], [0.2, 0.0, 0.0])


def _weak_shoulder(tmp_path: Path) -> Path:
    # A shoulder motor with 2 A peak cannot hold 122 kg on the ball screw (1.2 N·m at the motor).
    p = tmp_path / "weak.yaml"
    p.write_text(
        "extends: trailer_arm\nname: weak_trailer_arm\noverrides:\n"
        "  joints.shoulder.motor.I_peak_A: {value: 2.0, source: 'test: a weak motor'}\n",
        encoding="utf-8",
    )
    return p


def test_motors_that_cannot_hold_are_infeasible(tmp_path: Path) -> None:
    with pytest.raises(InfeasibleError, match="shoulder"):
        plan_move(load_arm(_weak_shoulder(tmp_path)), [0.1, 0.0, 0.0], [0.3, 0.0, 0.0])


def test_cli_plans_and_writes_outputs(tmp_path: Path) -> None:
    r = CliRunner().invoke(
        app,
        [
            "trajectory",
            "--robot",
            "auger_arm",
            "--from",
            "0.05,0.3,0",
            "--to",
            "0.3,0.1,2",
            "--json",
            str(tmp_path / "m.json"),
            "--csv",
            str(tmp_path / "m.csv"),
            "--plot",
            str(tmp_path / "m.png"),
        ],
    )
    assert r.exit_code == 0, r.output
    doc = json.loads((tmp_path / "m.json").read_text())
    for key in (
        "duration_s",
        "method",
        "verified",
        "max_voltage_V",
        "max_current_A",
        "rms_current_A",
        "max_tracking_error_m",
        "binding",
        "compute_time_s",
    ):
        assert key in doc
    assert doc["verified"] is True and len(doc["rms_current_A"]) == 3
    assert (tmp_path / "m.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    "args,code,needle",
    [
        (["--robot", "no_such_arm", "--from", "0,0,0", "--to", "0,0,0"], 2, "no_such_arm"),
        (["--robot", "trailer_arm", "--from", "0,0", "--to", "0,0,0"], 2, "3 joints"),
        (["--robot", "trailer_arm", "--from", "0,0,0", "--to", "0.1,x,0"], 2, "numbers"),
        (["--robot", "trailer_arm", "--from", "0,0,0", "--to", "0.9,0,0"], 2, "shoulder"),
        (
            ["--robot", "trailer_arm", "--from", "0,0,0", "--to", "0.1,0,0", "--payload-kg", "100"],
            2,
            "capacity",
        ),
        (
            ["--robot", "trailer_arm", "--from", "0,0,0", "--to", "0.1,0,0", "--method", "x"],
            2,
            "method",
        ),
    ],
)
def test_cli_bad_input(tmp_path: Path, args: list[str], code: int, needle: str) -> None:
    r = CliRunner().invoke(app, ["trajectory", *args, "--json", str(tmp_path / "o.json")])
    assert r.exit_code == code, r.output
    assert needle in r.output
    assert "Traceback" not in r.output


def test_cli_infeasible_writes_the_reason(tmp_path: Path) -> None:
    out = tmp_path / "o.json"
    r = CliRunner().invoke(
        app,
        [
            "trajectory",
            "--robot",
            str(_weak_shoulder(tmp_path)),
            "--from",
            "0.1,0,0",
            "--to",
            "0.3,0,0",
            "--json",
            str(out),
        ],
    )
    assert r.exit_code == 1, r.output
    assert "Traceback" not in r.output
    doc = json.loads(out.read_text())
    assert doc["feasible"] is False
    assert doc["error"]["constraint"] == "current" and "shoulder" in doc["error"]["where"]


def test_single_joint_toppra_matches_the_ocp_optimum(arms: dict[str, ArmModel]) -> None:
    # A long shoulder lift: the motor reaches its back-EMF-limited cruise in ~20 ms, so a
    # uniform toppra grid loses ~1 % at each end; the refined end segments must not.
    from planner.trajectory import solve_ocp

    arm = arms["trailer_arm"]
    rb, act = RigidBody(arm), ActuatorSet(arm)
    limits = PlanningLimits.from_actuators(act)
    q0, q1 = np.array([0.1, 0.0, 0.0]), np.array([0.6, 0.0, 0.0])
    path = joint_path(arm, q0, q1, None, limits.speed)
    top = solve_toppra(rb, act, path, limits, 100)
    fine = solve_toppra(rb, act, path, limits, 400)
    ocp = solve_ocp(arm, q0, q1, limits=limits)
    assert top.duration_s == pytest.approx(fine.duration_s, rel=1e-3)
    # The OCP (free path, same limits) is the optimum: never slower, and toppra within 0.2 %.
    assert ocp.duration_s <= top.duration_s * (1 + 1e-4)
    assert top.duration_s <= ocp.duration_s * 1.002


def test_shaped_path_is_monotone_and_its_derivatives_are_exact() -> None:
    from planner.trajectory.path import ShapedPath

    q0, q1 = np.array([0.1, -0.5, 1.0]), np.array([0.3, 0.4, -1.0])
    cd = np.array([[0.0, 0.4, -0.3], [0.0, 0.5, 0.6]])
    p = ShapedPath(q0, q1, np.array([0.2, 2.0, 5.0]), cd)
    s = np.linspace(0.0, p.length_s, 2001)
    q = p(s)
    np.testing.assert_allclose(q[0], q0, atol=1e-12)
    np.testing.assert_allclose(q[-1], q1, atol=1e-12)
    assert np.all(np.diff(q, axis=0) * np.sign(q1 - q0) > 0.0)
    h = 1e-6 * p.length_s
    mid = s[1:-1]
    np.testing.assert_allclose(p(mid, 1), (p(mid + h) - p(mid - h)) / (2 * h), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(
        p(mid, 2), (p(mid + h, 1) - p(mid - h, 1)) / (2 * h), rtol=1e-5, atol=1e-6
    )
    with pytest.raises(InputError, match="shape"):
        ShapedPath(q0, q1, np.ones(3), np.array([[0.6, 0, 0], [0.5, 0, 0]]))


def test_path_shape_pays_on_a_short_coupled_move_and_still_verifies(
    arms: dict[str, ArmModel],
) -> None:
    arm = arms["trailer_arm"]
    # Seeded benchmark move 2: the shoulder is the slowest joint, the upper arm and forearm take
    # its torque on the straight line at both ends.
    q0, q1 = [0.48, 0.127, 0.453], [0.408, 0.779, 0.009]
    line = plan_move(arm, q0, q1, path_shape="line", verify=False)
    shaped = plan_move(arm, q0, q1)
    info = shaped.extra["path"]
    assert info["shape"] == "shaped" and line.extra["path"]["shape"] == "line"
    assert info["straight_line_duration_s"] == pytest.approx(line.duration_s, abs=1.5e-3)
    assert shaped.duration_s <= 0.97 * line.duration_s
    assert shaped.verified, [v.message for v in shaped.violations]
    np.testing.assert_allclose(shaped.trajectory.q[-1], q1, atol=1e-9)


def test_verification_controller_is_a_real_pd_and_its_reserve_is_the_one_count_answer(
    arms: dict[str, ArmModel],
) -> None:
    from planner.sim import ArmSimulator
    from planner.trajectory.verify import default_controller, feedback_reserve_A

    arm = arms["trailer_arm"]
    ctl = default_controller()
    assert ctl.filter_reference_velocity and ctl.feedforward and ctl.quantised_encoder
    g = ArmSimulator(arm).derive_gains(ctl)
    # Upper arm and forearm: back-EMF alone damps them at ζ ≈ 0.13 / 0.28, so the PD adds D.
    assert np.all(g.kd_V_s_per_unit[1:] > 0.0) and np.all(g.kp_V_per_unit > 0.0)
    act = ActuatorSet(arm)
    beta = 1.0 - np.exp(-2.0 * np.pi * g.velocity_filter_hz / ctl.rate_hz)
    count = 2.0 * np.pi / act.counts_per_rev
    expect = (g.kp_V_per_unit + g.kd_V_s_per_unit * beta * ctl.rate_hz) / act.n * count / act.Ra
    np.testing.assert_allclose(feedback_reserve_A(arm), expect, rtol=1e-12)
    # The planning limit keeps that reserve free on top of the headroom.
    lim = PlanningLimits.from_actuators(act, 0.0, 0.02, feedback_current_A=expect)
    np.testing.assert_allclose(lim.current_A, 0.98 * act.I_peak_A - expect)


@pytest.mark.parametrize(
    "name,q0,q1",
    [
        ("trailer_arm", [0.67, 0.556, -1.042], [0.726, 0.774, 0.879]),
        # The spindle move that once drew 40.47 A (a braking switch inside a hold interval).
        ("auger_arm", [0.25, 0.008, -5.262], [0.05, 0.297, 3.395]),
    ],
)
def test_ocp_and_toppra_plans_both_verify(
    arms: dict[str, ArmModel], name: str, q0: list[float], q1: list[float]
) -> None:
    res = plan_move(arms[name], q0, q1, method="compare")
    e = res.extra
    assert e["toppra_verified"] and e["ocp_verified"], e["ocp_violations"]
    act = ActuatorSet(arms[name])
    assert np.all(np.asarray(e["ocp_max_current_A"]) <= act.I_peak_A)
    assert np.all(res.max_current_A <= act.I_peak_A)
    assert 1.0 - 1e-3 <= e["toppra_over_ocp"] <= 1.10


@pytest.mark.parametrize("name,seed", [("trailer_arm", 31), ("auger_arm", 32)])
def test_path_terms_equal_pinocchio_rnea(arms: dict[str, ArmModel], name: str, seed: int) -> None:
    """The compiled closed forms along a path (M·q', M·q'' + C·q', g) equal pinocchio's RNEA
    point by point, with and without a payload."""
    from planner.trajectory.constraints import _path_terms

    arm = arms[name]
    rng = np.random.default_rng(seed)
    ((q0, q1),) = _random_moves(arm, 1, seed)
    for payload in (None, 0.5):
        rb = RigidBody(arm, payload_kg=payload)
        q = q0 + (q1 - q0) * rng.random((50, 1))
        dq = rng.normal(size=q.shape)
        ddq = rng.normal(size=q.shape)
        Mdq, h, g = _path_terms(rb, q, dq, ddq)
        zero = np.zeros(arm.dof)
        for k in range(q.shape[0]):
            gk = rb.rnea(q[k], zero, zero)
            scale = 1.0 + np.max(np.abs(gk))
            np.testing.assert_allclose(g[k], gk, atol=1e-9 * scale)
            np.testing.assert_allclose(Mdq[k], rb.rnea(q[k], zero, dq[k]) - gk, atol=1e-9 * scale)
            np.testing.assert_allclose(h[k], rb.rnea(q[k], dq[k], ddq[k]) - gk, atol=1e-9 * scale)


def test_reused_toppra_equals_stock_toppra(arms: dict[str, ArmModel]) -> None:
    """The lean, reused TOPPRA driver gives stock toppra's profile to rounding, also after the
    constraint's reference has moved."""
    from toppra.algorithm import TOPPRA

    from planner.trajectory.constraints import MotorLimitConstraint, PathDynamics
    from planner.trajectory.toppra_backend import (
        _ReusedToppra,
        path_grid,
        reused_toppra,
        toppra_constraint,
    )

    arm = arms["trailer_arm"]
    rb, act = RigidBody(arm), ActuatorSet(arm)
    limits = PlanningLimits.from_actuators(act)
    for q0, q1 in _random_moves(arm, 3, 33):
        path = joint_path(arm, q0, q1, None, limits.speed)
        s = path_grid(path.length_s, 100)
        con = MotorLimitConstraint(PathDynamics(rb, act, path, s, limits.speed), limits)
        reused: _ReusedToppra | None = None
        for x_ref in (np.full(s.size, 1.0), np.full(s.size, 4.0)):
            con.set_reference(x_ref)
            if reused is None:
                reused = reused_toppra(con, path, s)
            else:
                reused.refresh()
            _, sd, _ = reused.compute_parameterization(0.0, 0.0)
            stock = TOPPRA([toppra_constraint(con)], path, gridpoints=s, solver_wrapper="seidel")
            _, sd_ref, _ = stock.compute_parameterization(0.0, 0.0)
            assert sd is not None and sd_ref is not None
            np.testing.assert_allclose(sd, sd_ref, rtol=0.0, atol=1e-12)


def test_convexification_stops_without_losing_duration(arms: dict[str, ArmModel]) -> None:
    """Stopping when the √x bounds cost < tol at the binding rows (usually after 2 solves)
    loses < 0.2 % of duration against iterating the reference to convergence."""
    from planner.trajectory.constraints import MotorLimitConstraint, PathDynamics
    from planner.trajectory.toppra_backend import path_grid

    for name, seed in (("trailer_arm", 41), ("auger_arm", 42)):
        arm = arms[name]
        rb, act = RigidBody(arm), ActuatorSet(arm)
        limits = PlanningLimits.from_actuators(act, 0.0, 0.02)
        for q0, q1 in _random_moves(arm, 4, seed):
            path = joint_path(arm, q0, q1, None, limits.speed)
            fast = solve_toppra(rb, act, path, limits, 100)
            slow = solve_toppra(rb, act, path, limits, 100, tol=1e-12, max_iter=8)
            assert fast.iterations <= slow.iterations
            assert fast.duration_s == pytest.approx(slow.duration_s, rel=2e-3)
            assert fast.duration_s >= slow.duration_s * (1.0 - 1e-9)
    # The gap is zero at the reference itself.
    arm = arms["trailer_arm"]
    rb, act = RigidBody(arm), ActuatorSet(arm)
    limits = PlanningLimits.from_actuators(act)
    q0, q1 = _random_moves(arm, 1, 43)[0]
    path = joint_path(arm, q0, q1, None, limits.speed)
    s = path_grid(path.length_s, 100)
    con = MotorLimitConstraint(PathDynamics(rb, act, path, s, limits.speed), limits)
    x = np.full(s.size, 2.0)
    con.set_reference(x)
    assert con.linearisation_gap(np.zeros(s.size - 1), x) == pytest.approx(0.0, abs=1e-12)


def test_cli_tool_tip_goal_and_via_by_ik(tmp_path: Path) -> None:
    """--to-tool / --via-tool plan to tool-tip positions through IK; an unreachable point and a
    doubled goal are bad input (exit 2) naming the option."""
    arm = load_arm("trailer_arm")
    rb = RigidBody(arm)
    via = rb.p_tool_in_base_m(np.array([0.3, 0.0, 0.8]))
    goal = rb.p_tool_in_base_m(np.array([0.5, 0.2, 0.9]))
    out = tmp_path / "o.json"
    csv_out = tmp_path / "o.csv"
    r = CliRunner().invoke(
        app,
        [
            "trajectory", "--robot", "trailer_arm", "--from", "0.1,-0.3,-0.5",
            "--via-tool", ",".join(map(str, via)), "--to-tool", ",".join(map(str, goal)),
            "--no-verify", "--json", str(out), "--csv", str(csv_out),
        ],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    rows = list(csv.DictReader(csv_out.open()))
    q_end = np.array([float(rows[-1][f"q{j}"]) for j in (1, 2, 3)])
    np.testing.assert_allclose(rb.p_tool_in_base_m(q_end), goal, atol=1e-6)
    for args, needle in (
        (["--to-tool", "50,0,0"], "reach"),
        (["--to", "0.2,0,0", "--to-tool", ",".join(map(str, goal))], "goal once"),
        (["--to-tool", "0.1,0.2"], "3 coordinates"),
    ):
        r = CliRunner().invoke(
            app,
            ["trajectory", "--robot", "trailer_arm", "--from", "0.1,-0.3,-0.5", *args,
             "--no-verify", "--json", str(out)],
        )  # fmt: skip
        assert r.exit_code == 2, r.output
        assert needle in r.output and "Traceback" not in r.output


def test_the_default_engine_loads_no_toppra_and_no_matplotlib() -> None:
    """toppra (≈ 0.7 s to import: matplotlib.pyplot, scipy.interpolate) loads only for the
    reference engine; a planned move with the default compiled engine needs neither."""
    import subprocess
    import sys
    from pathlib import Path

    code = (
        "import sys\n"
        "from planner.machines import load_arm\n"
        "from planner.trajectory.api import plan_move\n"
        "arm = load_arm('trailer_arm')\n"
        "q0 = [0.4 * j.lower.v + 0.6 * j.upper.v for j in arm.joints]\n"
        "q1 = [0.7 * j.lower.v + 0.3 * j.upper.v for j in arm.joints]\n"
        "plan_move(arm, q0, q1)\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('toppra', 'matplotlib')))\n"
    )
    root = Path(__file__).resolve().parents[1]
    res = subprocess.run(
        [sys.executable, "-c", code], cwd=root, capture_output=True, text=True, check=True
    )
    assert res.stdout.strip() == "[]", res.stdout


def test_inverse_model_takes_a_tabulated_load_whole() -> None:
    """A TabulatedLoad is evaluated along the whole series (its vectorised form): the same
    voltages and currents as the per-sample call of any other external load."""
    from planner.mission.drilling import LoadSpec
    from planner.trajectory.api import inverse_model

    arm = load_arm("auger_arm")
    rb, act = RigidBody(arm), ActuatorSet(arm)
    load = LoadSpec(torque_Nm=1.7, thrust_N=44.5, surface_q=0.295).external_load(3)
    rng = np.random.default_rng(5)
    T = 300
    t = np.arange(T) * 1e-3
    q = np.column_stack([np.full(T, 0.1), np.linspace(0.30, 0.28, T), np.linspace(0, 3, T)])
    qd = rng.normal(scale=[0.0, 1e-2, 5.0], size=(T, 3))
    qdd = rng.normal(size=(T, 3))
    V, current = inverse_model(rb, act, t, q, qd, qdd, load)
    V_ref, current_ref = inverse_model(rb, act, t, q, qd, qdd, lambda s, x, v: load(s, x, v))
    assert np.abs(current - inverse_model(rb, act, t, q, qd, qdd)[1]).max() > 0.1  # it loads
    np.testing.assert_allclose(V, V_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(current, current_ref, rtol=1e-12, atol=1e-12)
