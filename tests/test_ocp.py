"""Minimum-time OCP: feasible in the exact model, never slower than toppra, exact endpoints."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from planner.dynamics import ActuatorSet, RigidBody
from planner.errors import InputError
from planner.machines.loader import load_arm
from planner.machines.schema import ArmModel
from planner.trajectory.ocp import OcpSolution, OcpSolver, motor_voltage_V
from planner.trajectory.result import JointTrajectory
from planner.trajectory.toppra_backend import solve_toppra

ARMS = ("trailer_arm", "auger_arm")


def _range(arm: ArmModel) -> tuple[np.ndarray, np.ndarray]:
    lo = np.array([j.lower.v for j in arm.joints])
    hi = np.array([j.upper.v for j in arm.joints])
    # The auger's spindle is continuous (±1e4 rad bound for numerics): use a few turns.
    return np.maximum(lo, -6.0), np.minimum(hi, 6.0)


@pytest.fixture(scope="module", params=ARMS)
def solver(request: pytest.FixtureRequest) -> OcpSolver:
    return OcpSolver(load_arm(request.param))


def _moves(arm: ArmModel, seed: int, count: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    lo, hi = _range(arm)
    return [(rng.uniform(lo, hi), rng.uniform(lo, hi)) for _ in range(count)]


def _exact_check(arm: ArmModel, sol: OcpSolution, per_interval: int = 30) -> dict[str, float]:
    """Worst ratios to the limits on a fine grid, with pinocchio (not the closed forms)."""
    rigid = RigidBody(arm)
    act = ActuatorSet(arm)
    t_nodes = sol.node_time_s
    # Strictly inside each interval plus both ends of the move.
    frac = (np.arange(per_interval) + 0.5) / per_interval
    t = np.concatenate([t_nodes[:-1, None] + np.diff(t_nodes)[:, None] * frac[None, :]]).reshape(-1)
    t = np.concatenate([[0.0], t, [sol.duration_s - 1e-9]])
    q, qd, qdd = sol.evaluate(t)
    tau = np.array([rigid.rnea(a, b, c) for a, b, c in zip(q, qd, qdd, strict=True)])
    volt, cur = motor_voltage_V(act, qd, qdd, tau, sol.sense)
    lo = np.array([j.lower.v for j in arm.joints])
    hi = np.array([j.upper.v for j in arm.joints])
    return {
        "voltage": float(np.max(np.abs(volt) / act.V_max_V)),
        "current": float(np.max(np.abs(cur) / act.I_peak_A)),
        "speed": float(np.max(np.abs(qd) / act.joint_speed_limit())),
        "below_lower": float(np.max(lo - q)),
        "above_upper": float(np.max(q - hi)),
    }


def test_closed_forms_in_the_nlp_agree_with_pinocchio(solver: OcpSolver) -> None:
    rng = np.random.default_rng(3)
    rigid = RigidBody(solver.arm)
    lo, hi = _range(solver.arm)
    for _ in range(5):
        q = rng.uniform(lo, hi)
        qd, qdd = rng.normal(size=3), rng.normal(size=3)
        tau_cf = np.asarray(solver.dyn.tau(q, qd, qdd), dtype=float).reshape(-1)
        tau_pin = rigid.rnea(q, qd, qdd)
        np.testing.assert_allclose(tau_cf, tau_pin, rtol=1e-9, atol=1e-9)


def test_ocp_is_feasible_exact_and_never_slower_than_toppra(solver: OcpSolver) -> None:
    arm = solver.arm
    rigid = RigidBody(arm)
    act = ActuatorSet(arm)
    from planner.trajectory.constraints import PlanningLimits
    from planner.trajectory.path import joint_path
    from planner.trajectory.toppra_backend import sample_profile

    limits = PlanningLimits.from_actuators(act, 0.0, 0.0)
    ratios = []
    for q0, q1 in _moves(arm, seed=11, count=3):
        path = joint_path(arm, q0, q1, None, limits.speed)
        top = solve_toppra(rigid, act, path, limits, 100, None, None)
        smp = sample_profile(path, top, 1000.0)
        warm = JointTrajectory(smp.time_s, smp.q, smp.qd, smp.qdd, smp.qd * 0, smp.qd * 0)
        sol = solver.solve(q0, q1, warm_start=warm)
        assert sol.warm_started
        # The OCP can follow the straight line too: it must not be slower (0.1 % for the
        # different discretisations of the two methods).
        assert sol.duration_s <= top.duration_s * 1.001, (sol.duration_s, top.duration_s)
        ratios.append(top.duration_s / sol.duration_s)
        worst = _exact_check(arm, sol)
        assert worst["voltage"] <= 1.001, worst
        assert worst["current"] <= 1.001, worst
        assert worst["speed"] <= 1.001, worst
        assert worst["below_lower"] <= 1e-9 and worst["above_upper"] <= 1e-9, worst
        assert sol.voltage_ok
        # Endpoints exact and at rest.
        q, qd, _ = sol.evaluate(np.array([0.0, sol.duration_s]))
        np.testing.assert_array_equal(q[0], q0)
        np.testing.assert_array_equal(q[1], q1)
        np.testing.assert_array_equal(qd, np.zeros_like(qd))
    # The straight line is near-optimal for these nearly decoupled arms: a far larger gap
    # would mean one of the two solutions is wrong (the median over 20+ moves is the
    # benchmark's figure, not this test's).
    assert max(ratios) <= 1.2, ratios


def test_cold_start_finds_the_same_optimum(solver: OcpSolver) -> None:
    q0, q1 = _moves(solver.arm, seed=5, count=1)[0]
    cold = solver.solve(q0, q1)
    assert not cold.warm_started
    warm = solver.solve(q0, q1, warm_start=_as_traj(cold))
    assert warm.duration_s == pytest.approx(cold.duration_s, rel=2e-3)


def _as_traj(sol: OcpSolution) -> JointTrajectory:
    t, q, qd, qdd = sol.sample(500.0)
    z = np.zeros_like(q)
    return JointTrajectory(t, q, qd, qdd, z, z)


def test_sampling_is_at_rate_and_rests_at_the_ends(solver: OcpSolver) -> None:
    q0, q1 = _moves(solver.arm, seed=8, count=1)[0]
    sol = solver.solve(q0, q1)
    t, q, qd, qdd = sol.sample(1000.0)
    assert t[0] == 0.0 and t[-1] == pytest.approx(sol.duration_s, abs=1e-12)
    assert np.max(np.diff(t)) <= 1e-3 + 1e-12
    np.testing.assert_allclose(q[-1], q1, atol=1e-12)
    assert np.all(qdd[-1] == 0.0) and np.all(qd[-1] == 0.0)


def test_single_joint_move_holds_the_others(solver: OcpSolver) -> None:
    lo, hi = _range(solver.arm)
    q0 = 0.5 * (lo + hi)
    q1 = q0.copy()
    q1[0] = lo[0] + 0.8 * (hi[0] - lo[0])
    sol = solver.solve(q0, q1)
    assert list(sol.sense) == [1.0, 0.0, 0.0]
    np.testing.assert_array_equal(sol.q_nodes[:, 1:], np.tile(q0[1:], (sol.q_nodes.shape[0], 1)))
    assert sol.duration_s > 0.0


def test_zero_length_move_and_bad_input(solver: OcpSolver) -> None:
    lo, hi = _range(solver.arm)
    q = 0.5 * (lo + hi)
    sol = solver.solve(q, q)
    assert sol.duration_s == 0.0 and sol.status == "zero_length"
    t, qs, _, _ = sol.sample(1000.0)
    assert t.shape == (1,)
    np.testing.assert_array_equal(qs[0], q)
    with pytest.raises(InputError, match="outside its limits"):
        solver.solve(q, q + np.array([0.0, 0.0, 1e5]))
    with pytest.raises(InputError, match="3 values"):
        solver.solve(q, q[:2])


def test_ocp_honours_the_planning_limits_with_the_zoh_ripple(solver: OcpSolver) -> None:
    from planner.trajectory.constraints import PlanningLimits

    arm = solver.arm
    act = ActuatorSet(arm)
    reserve = np.array([0.5, 2.0, 1.0])
    limits = PlanningLimits.from_actuators(act, 0.0, 0.02, feedback_current_A=reserve)
    q0, q1 = _moves(arm, seed=21, count=1)[0]
    sol = solver.solve(q0, q1, limits=limits)
    assert sol.current_ok and sol.voltage_ok
    rigid = RigidBody(arm)
    t = np.linspace(0.0, sol.duration_s, 4001)
    q, qd, qdd = sol.evaluate(t)
    tau = np.array([rigid.rnea(a, b, c) for a, b, c in zip(q, qd, qdd, strict=True)])
    _, cur = motor_voltage_V(act, qd, qdd, tau, sol.sense)
    ripple = act.Kb * act.n * 0.5 * limits.control_period_s / act.Ra * np.abs(qdd)
    assert np.all(np.max(np.abs(cur) + ripple, axis=0) <= limits.current_A * (1 + 1e-3))
    # The tighter limits cost time against the bare motor limits.
    bare = solver.solve(q0, q1)
    assert bare.duration_s <= sol.duration_s * (1 + 1e-6)


def test_same_inputs_give_the_same_plan_whatever_was_solved_before(solver: OcpSolver) -> None:
    # Nothing (multipliers, guesses) is carried from one move to the next: a move solved again
    # after another one gives bit-identical nodes.
    (a0, a1), (b0, b1) = _moves(solver.arm, seed=31, count=2)
    first = solver.solve(a0, a1)
    solver.solve(b0, b1)
    again = solver.solve(a0, a1)
    assert again.duration_s == first.duration_s
    np.testing.assert_array_equal(again.q_nodes, first.q_nodes)
    np.testing.assert_array_equal(again.qd_nodes, first.qd_nodes)


def test_a_second_solve_restarts_from_the_first_ones_multipliers(
    solver: OcpSolver, monkeypatch: pytest.MonkeyPatch
) -> None:
    import planner.trajectory.ocp as ocp_module

    q0, q1 = _moves(solver.arm, seed=41, count=1)[0]
    once = solver.solve(q0, q1)
    # A check tolerance nothing passes: two more solves, each tightening the limits that are
    # within the tolerance by the excess (+5e-4) and restarting from the previous primal-dual
    # optimum.
    monkeypatch.setattr(ocp_module, "CHECK_TOL", -1.0)
    warm = solver.solve(q0, q1)
    # The same without the multipliers (zero duals, as a first solve starts).
    plain = solver._solve_once

    def without_multipliers(*args: Any) -> Any:
        return plain(*args[:-1])

    monkeypatch.setattr(solver, "_solve_once", without_multipliers)
    cold = solver.solve(q0, q1)
    assert warm.iterations <= cold.iterations, (once.iterations, warm.iterations, cold.iterations)
    assert warm.duration_s == pytest.approx(cold.duration_s, rel=1e-6)
    # Tightening by at most the excess plus 5e-4, twice, costs at most that much time.
    assert once.duration_s * (1 - 1e-6) <= warm.duration_s <= once.duration_s * (1 + 2e-3)


def test_warm_start_nodes_recover_the_end_of_motion_between_ticks() -> None:
    from planner.trajectory.ocp import _warm_nodes

    # Bang-bang in one joint, ±2 rad/s² for 0.3173 s each, sampled at 1 kHz the way the planned
    # trajectories are: up to the first tick at or after the end, at rest from then on.
    a, half = 2.0, 0.3173
    T = 2.0 * half
    t = np.arange(int(np.ceil(T * 1000.0)) + 1) / 1000.0

    def exact(tt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        up = tt < half
        td = np.clip(tt - half, 0.0, half)
        q = np.where(up, 0.5 * a * tt**2, 0.5 * a * half**2 + a * half * td - 0.5 * a * td**2)
        qd = np.where(up, a * tt, a * half - a * td)
        qdd = np.where(up, a, -a)
        after = tt >= T
        return (
            np.where(after, a * half**2, q)[:, None],
            np.where(after, 0.0, qd)[:, None],
            np.where(after, 0.0, qdd)[:, None],
        )

    q, qd, qdd = exact(t)
    frac = np.full(40, 1.0 / 40)
    Q, V, dur = _warm_nodes(t, q, qd, qdd, frac)
    assert dur == pytest.approx(T, abs=1e-12)
    qe, qde, _ = exact(dur * np.concatenate([[0.0], np.cumsum(frac)]))
    # Exact but for nodes within a tick after the switch (Taylor from the other phase).
    assert np.max(np.abs(Q - qe)) <= a * 1e-6 and np.max(np.abs(V - qde)) <= 2 * a * 1e-3
    # Without accelerations: linear interpolation and the last tick as the duration.
    _, _, dur_lin = _warm_nodes(t, q, qd, None, frac)
    assert dur_lin == t[-1]
