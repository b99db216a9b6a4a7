"""Online jerk-limited motion: reaches targets from moving states, within limits that are
feasible in the exact model."""

from __future__ import annotations

import numpy as np
import pytest

from planner.dynamics import ActuatorSet, RigidBody
from planner.errors import InfeasibleError, InputError
from planner.machines.loader import load_arm
from planner.machines.schema import ArmModel
from planner.trajectory.ocp import motor_voltage_V
from planner.trajectory.online import MotionLimits, OnlineMotion, plan_online

ARMS = ("trailer_arm", "auger_arm")


def _range(arm: ArmModel) -> tuple[np.ndarray, np.ndarray]:
    lo = np.array([j.lower.v for j in arm.joints])
    hi = np.array([j.upper.v for j in arm.joints])
    return np.maximum(lo, -6.0), np.minimum(hi, 6.0)


@pytest.fixture(scope="module", params=ARMS)
def arm(request: pytest.FixtureRequest) -> ArmModel:
    return load_arm(request.param)


def _exact_ratios(arm: ArmModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple:
    """Worst |V|/V_max and |i|/I_peak along samples, pinocchio inverse dynamics."""
    rigid = RigidBody(arm)
    act = ActuatorSet(arm)
    tau = np.array([rigid.rnea(a, b, c) for a, b, c in zip(q, qd, qdd, strict=True)])
    volt, cur = motor_voltage_V(act, qd, qdd, tau, np.zeros(arm.dof))
    return float(np.max(np.abs(volt) / act.V_max_V)), float(np.max(np.abs(cur) / act.I_peak_A))


def _within(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, rel: float = 1e-6) -> bool:
    tol = rel * np.maximum(np.abs(lo), np.abs(hi))
    return bool(np.all(x >= lo - tol) and np.all(x <= hi + tol))


def test_from_moving_states_reaches_target_within_derived_feasible_limits(
    arm: ArmModel,
) -> None:
    rng = np.random.default_rng(21)
    lo, hi = _range(arm)
    om = OnlineMotion(arm)
    for _ in range(3):
        q = rng.uniform(lo + 0.2 * (hi - lo), hi - 0.2 * (hi - lo))
        goal = rng.uniform(lo, hi)
        lim = om.limits_at(q)
        # A moving start inside the limits: some speed and acceleration in either sense.
        qd = rng.uniform(0.3 * lim.v_min, 0.3 * lim.v_max)
        qdd = rng.uniform(0.3 * lim.a_min, 0.3 * lim.a_max)
        qs, vs, accs = [q], [qd], [qdd]
        for _step in range(20_000):
            o = om.step(q, qd, qdd, goal).copy()  # (kept past the next step)
            used: MotionLimits | None = om.limits
            assert used is not None
            # Within the limits in use. When a refresh has just tightened them below the
            # current speed, the jerk limit lets the speed overshoot by at most a²/(2·j) while
            # the acceleration ramps down (the voltage check below covers that overshoot).
            slack = qdd**2 / (2.0 * used.j_max) + 1e-9
            assert _within(
                o.qd, np.minimum(used.v_min, qd) - slack, np.maximum(used.v_max, qd) + slack
            )
            assert _within(o.qdd, used.a_min, used.a_max)
            q, qd, qdd = o.q, o.qd, o.qdd
            qs.append(q)
            vs.append(qd)
            accs.append(qdd)
            if o.finished:
                break
        assert o.finished and o.duration_s == 0.0
        np.testing.assert_allclose(q, goal, atol=1e-9)
        np.testing.assert_allclose(qd, 0.0, atol=1e-9)
        v_ratio, i_ratio = _exact_ratios(arm, np.array(qs), np.array(vs), np.array(accs))
        assert v_ratio <= 1.0, v_ratio
        assert i_ratio <= 1.0, i_ratio


def test_duration_counts_down(arm: ArmModel) -> None:
    lo, hi = _range(arm)
    om = OnlineMotion(arm)
    q0, goal = lo + 0.3 * (hi - lo), lo + 0.6 * (hi - lo)
    z = np.zeros(arm.dof)
    first = om.step(q0, z, z, goal).copy()
    second = om.step(first.q, first.qd, first.qdd, goal)
    assert first.duration_s > 0.0
    assert second.duration_s == pytest.approx(first.duration_s - om.dt_s, abs=1e-9)


def test_plan_online_is_rest_to_rest_and_feasible(arm: ArmModel) -> None:
    lo, hi = _range(arm)
    q0, q1 = lo + 0.1 * (hi - lo), hi - 0.15 * (hi - lo)
    tr = plan_online(arm, q0, q1)
    np.testing.assert_array_equal(tr.q[0], q0)
    np.testing.assert_allclose(tr.q[-1], q1, atol=1e-9)
    np.testing.assert_allclose(tr.qd[[0, -1]], 0.0, atol=1e-9)
    np.testing.assert_allclose(np.diff(tr.time_s), 1e-3, rtol=1e-9)
    act = ActuatorSet(arm)
    assert np.all(np.abs(tr.voltage_V) <= act.V_max_V)
    v_ratio, _ = _exact_ratios(arm, tr.q, tr.qd, tr.qdd)
    assert v_ratio <= 1.0
    # The plan's own voltage (closed forms) agrees with the pinocchio-based one.
    rigid = RigidBody(arm)
    tau = np.array([rigid.rnea(a, b, c) for a, b, c in zip(tr.q, tr.qd, tr.qdd, strict=True)])
    volt, _ = motor_voltage_V(act, tr.qd, tr.qdd, tau, np.sign(q1 - q0))
    np.testing.assert_allclose(tr.voltage_V, volt, atol=1e-6)


def test_zero_length_move(arm: ArmModel) -> None:
    lo, hi = _range(arm)
    q = 0.5 * (lo + hi)
    tr = plan_online(arm, q, q)
    assert tr.time_s.shape == (1,) and tr.duration_s == 0.0
    z = np.zeros(arm.dof)
    o = OnlineMotion(arm).step(q, z, z, q)
    assert o.finished and o.duration_s == 0.0
    np.testing.assert_array_equal(o.q, q)


def test_limits_follow_the_motor_model() -> None:
    arm = load_arm("trailer_arm")
    act = ActuatorSet(arm)
    lim = OnlineMotion(arm).limits_at(np.array([0.3, 0.0, 0.0]))
    # Speeds below the no-load speed; the shoulder lifts slower than it lowers (gravity).
    assert np.all(lim.v_max <= act.joint_speed_limit())
    assert np.all(-lim.v_min <= act.joint_speed_limit())
    assert lim.v_max[0] < -lim.v_min[0]
    # Heavier payload: less acceleration up, for the shoulder.
    heavy = OnlineMotion(arm, payload_kg=20.0).limits_at(np.array([0.3, 0.0, 0.0]))
    assert heavy.a_max[0] < lim.a_max[0]


def test_bad_input_and_infeasible_motor() -> None:
    arm = load_arm("trailer_arm")
    om = OnlineMotion(arm)
    z = np.zeros(3)
    with pytest.raises(InputError, match="outside its limits"):
        om.step(np.array([0.3, 0.0, 0.0]), z, z, np.array([5.0, 0.0, 0.0]))
    weak = load_arm("trailer_arm", {"joints.shoulder.motor.V_max_V": 8.0})
    with pytest.raises(InfeasibleError, match="shoulder"):
        OnlineMotion(weak).limits_at(np.array([0.3, 0.0, 0.0]))
