"""OnlineMotion in a control loop with measured feedback: it never raises on a valid state, the
fast limits equal the numpy reference, and a step that ruckig cannot plan recovers and says so."""

from __future__ import annotations

import time

import numpy as np
import pytest
from ruckig import RuckigError

from planner.dynamics import ActuatorSet
from planner.machines.loader import load_arm
from planner.machines.schema import ArmModel
from planner.trajectory.online import OnlineMotion, sx_to_python

ARMS = ("trailer_arm", "auger_arm")


def _box(arm: ArmModel) -> tuple[np.ndarray, np.ndarray]:
    lo = np.maximum([j.lower.v for j in arm.joints], -6.0)
    hi = np.minimum([j.upper.v for j in arm.joints], 6.0)
    return lo, hi


@pytest.mark.parametrize("name", ARMS)
def test_fast_limits_equal_the_numpy_reference(name: str) -> None:
    arm = load_arm(name)
    rng = np.random.default_rng(3)
    lo, hi = _box(arm)
    for payload in (None, 0.0, 5.0):
        om = OnlineMotion(arm, payload_kg=payload)
        for _ in range(50):
            q = rng.uniform(lo, hi)
            fast, ref = om.limits_at(q), om.limits_reference(q)
            for f in ("v_max", "v_min", "a_max", "a_min", "j_max", "q_ref"):
                np.testing.assert_allclose(getattr(fast, f), getattr(ref, f), rtol=1e-12)


def test_sx_to_python_matches_casadi() -> None:
    import casadi as ca

    x = ca.SX.sym("x", 3)
    y = ca.SX.sym("y", 2)
    e = ca.vertcat(
        ca.fmin(ca.sin(x[0]) * y[1], ca.fabs(x[1]) ** 3),
        ca.fmax(x[2] / (1.0 + x[0] ** 2), ca.sqrt(ca.exp(y[0]))),
        ca.atan2(x[1], y[0]) - ca.cos(x[2]) * 2.0,
    )
    f = ca.Function("f", [x, y], [e, ca.sumsqr(x)])
    g = sx_to_python(f)
    rng = np.random.default_rng(0)
    for _ in range(20):
        xv, yv = rng.normal(size=3), rng.normal(size=2)
        out = g(xv.tolist(), yv.tolist())
        ref = f(xv, yv)
        np.testing.assert_allclose(out[0], np.asarray(ref[0]).ravel(), rtol=1e-14)
        np.testing.assert_allclose(out[1], np.asarray(ref[1]).ravel(), rtol=1e-14)


@pytest.mark.parametrize("name", ARMS)
def test_soak_measured_noisy_feedback_never_raises(name: str) -> None:
    """5·10⁴ steps per arm (10⁵ in all) from random moving states, feedback with tracking error,
    encoder quantisation, noise, accelerations exactly on the limits in use, and kicks."""
    arm = load_arm(name)
    om = OnlineMotion(arm)
    act = ActuatorSet(arm)
    count = 2.0 * np.pi / (act.counts_per_rev * act.n)
    rng = np.random.default_rng(2026)
    lo, hi = _box(arm)
    steps, moves, t0 = 0, 0, time.perf_counter()
    while steps < 50_000:
        moves += 1
        q = rng.uniform(lo, hi)
        lim = om.limits_at(q)
        # A moving start: up to 1.2× the speed limits, accelerations on, inside or beyond them.
        qd = rng.uniform(1.2 * lim.v_min, 1.2 * lim.v_max)
        qdd = rng.choice([-1.0, 0.0, 0.5, 1.0], size=arm.dof) * np.where(
            rng.random(arm.dof) < 0.5, lim.a_min, lim.a_max
        )
        goal = rng.uniform(lo, hi)
        noise = rng.normal(size=(400, 3, arm.dof))
        for k in range(int(rng.integers(50, 400))):
            o = om.step(q, qd, qdd, goal)
            steps += 1
            assert np.all(np.isfinite(o.q)) and np.all(np.isfinite(o.qd))
            assert np.all(np.isfinite(o.qdd)) and np.isfinite(o.duration_s)
            used = om.limits
            assert used is not None
            v_span = np.maximum(used.v_max, -used.v_min)
            a_span = np.maximum(used.a_max, -used.a_min)
            kick = rng.random() < 0.01
            q = np.round((o.q + noise[k, 0] * count * (1 + 30 * kick)) / count) * count
            q = np.clip(q, [j.lower.v for j in arm.joints], [j.upper.v for j in arm.joints])
            qd = o.qd + noise[k, 1] * 0.005 * v_span * (1 + 20 * kick)
            qdd = o.qdd + noise[k, 2] * 0.005 * a_span
            if rng.random() < 0.05:  # the measured acceleration exactly on a limit
                qdd = np.where(qdd > 0.0, used.a_max, used.a_min)
            if o.finished:
                break
    assert time.perf_counter() - t0 < 60.0  # a guard for CI, not a benchmark
    assert om.resyncs > moves  # the kicks re-planned from measured states


class _FailingRuckig:
    """Ruckig that raises on the next ``fail`` calls (a stand-in for a numerical failure)."""

    def __init__(self, inner: object, fail: int) -> None:
        self.inner = inner
        self.fail = fail

    def update(self, inp: object, out: object) -> object:
        if self.fail > 0:
            self.fail -= 1
            raise RuckigError("simulated failure")
        return self.inner.update(inp, out)  # type: ignore[attr-defined]

    def reset(self) -> None:
        self.inner.reset()  # type: ignore[attr-defined]


@pytest.mark.parametrize(("fail", "expected"), [(1, "clamped"), (2, "previous_limits")])
def test_a_step_ruckig_cannot_plan_recovers_and_reports_it(fail: int, expected: str) -> None:
    arm = load_arm("trailer_arm")
    om = OnlineMotion(arm)
    lo, hi = _box(arm)
    q, goal = lo + 0.3 * (hi - lo), lo + 0.7 * (hi - lo)
    z = np.zeros(arm.dof)
    o = om.step(q, z, z, goal)
    for _ in range(200):  # far enough for a refresh: previous limits exist
        o = om.step(o.q, o.qd, o.qdd, goal)
    om._ruckig = _FailingRuckig(om._ruckig, fail)
    o = om.step(o.q + 0.01, o.qd, o.qdd, goal)
    assert o.recovery == expected and om.recoveries == 1
    assert np.all(np.isfinite(o.q))
    nxt = om.step(o.q, o.qd, o.qdd, goal)
    assert nxt.recovery == "" and not nxt.resynced


def test_tracking_tolerance_follows_the_plan_and_resyncs_beyond_it() -> None:
    arm = load_arm("trailer_arm")
    om = OnlineMotion(arm)
    lo, hi = _box(arm)
    q, goal = lo + 0.3 * (hi - lo), lo + 0.7 * (hi - lo)
    z = np.zeros(arm.dof)
    first = om.step(q, z, z, goal)
    assert first.resynced
    exact = om.step(first.q, first.qd, first.qdd, goal)
    assert not exact.resynced
    tol_q = 2.0 * np.pi / (ActuatorSet(arm).counts_per_rev * ActuatorSet(arm).n)
    near = om.step(exact.q + 2.0 * tol_q, exact.qd, exact.qdd, goal)
    assert not near.resynced  # 2 counts: tracking error, the plan goes on
    far = om.step(near.q + 40.0 * tol_q, near.qd, near.qdd, goal)
    assert far.resynced  # 40 counts: re-planned from the measured state
    strict = OnlineMotion(arm, resync_counts=0.0, resync_fraction=0.0)
    o = strict.step(q, z, z, goal)
    assert strict.step(o.q + 1e-9, o.qd, o.qdd, goal).resynced


@pytest.mark.parametrize("name", ARMS)
def test_limits_in_use_are_always_those_of_the_region_the_arm_is_in(name: str) -> None:
    """The limits derived one step ahead (applied at the next step) are never used outside the
    refresh distance of where they were derived, and the set points keep within them."""
    arm = load_arm(name)
    om = OnlineMotion(arm)
    lo, hi = _box(arm)
    q, goal = lo + 0.15 * (hi - lo), lo + 0.85 * (hi - lo)
    z = np.zeros(arm.dof)
    o = om.step(q, z, z, goal)
    reach = np.array([j.type == "prismatic" for j in arm.joints])
    dist = np.where(reach, 0.005, 0.02)
    steps = 0
    while not o.finished and steps < 20_000:
        lim = om.limits
        assert lim is not None
        # the set point was made under these limits: within them, and near where they hold
        depends = np.isfinite(om._refresh)
        travel = np.abs(o.qd) * om.dt_s
        assert np.all(np.abs(o.q - lim.q_ref)[depends] <= (dist + 2.0 * travel + 1e-12)[depends])
        assert np.all(o.qd <= lim.v_max * (1 + 1e-9) + 1e-12)
        assert np.all(o.qd >= lim.v_min * (1 + 1e-9) - 1e-12)
        o = om.step(o.q, o.qd, o.qdd, goal)
        steps += 1
    assert o.finished
    assert om.refreshes > 0 or name == "auger_arm"  # (the auger's limits hardly vary)


@pytest.mark.parametrize("name", ARMS)
def test_hostile_finite_states_never_raise(name: str) -> None:
    """Finite states far outside every limit (up to 1e308, several at once, so that sums
    overflow) are re-planned from or recovered, never an error, and the set points stay
    finite (ruckig 0.19 reports some of these with result codes its Python enum lacks)."""
    arm = load_arm(name)
    om = OnlineMotion(arm)
    rng = np.random.default_rng(11)
    lo, hi = _box(arm)
    goal = lo + 0.6 * (hi - lo)
    z = np.zeros(arm.dof)
    o = om.step(lo + 0.4 * (hi - lo), z, z, goal)
    for _ in range(1500):
        state = np.array([o.q, o.qd, o.qdd])
        hits = rng.integers(1, 4)
        rows, cols = rng.integers(0, 3, hits), rng.integers(0, arm.dof, hits)
        state[rows, cols] = rng.choice([-1.0, 1.0], hits) * 10.0 ** rng.uniform(-3, 308, hits)
        o = om.step(state[0], state[1], state[2], goal)
        assert np.all(np.isfinite(o.q)) and np.all(np.isfinite(o.qd))
    assert om.recoveries > 0
