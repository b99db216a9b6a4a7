"""``OnlineMotion.step``'s output contract and its two paths: one reused record whose read-only
arrays the next step overwrites (``copy()`` keeps one), the common-case fast path deciding and
computing exactly what the general step does, and states that are not finite continuing the
plan instead of raising."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ruckig import RuckigError

from planner.dynamics import ActuatorSet
from planner.errors import InputError
from planner.machines.loader import load_arm
from planner.machines.schema import ArmModel
from planner.trajectory.online import OnlineMotion, OnlineOutput

ARMS = ("trailer_arm", "auger_arm")


def _box(arm: ArmModel) -> tuple[np.ndarray, np.ndarray]:
    lo = np.maximum([j.lower.v for j in arm.joints], -6.0)
    hi = np.minimum([j.upper.v for j in arm.joints], 6.0)
    return lo, hi


def _record(o: OnlineOutput) -> tuple[object, ...]:
    return (
        o.q.tolist(),
        o.qd.tolist(),
        o.qdd.tolist(),
        o.duration_s,
        o.finished,
        o.resynced,
        o.recovery,
    )


def test_the_output_is_reused_read_only_and_copy_keeps_it() -> None:
    arm = load_arm("trailer_arm")
    om = OnlineMotion(arm)
    lo, hi = _box(arm)
    z = np.zeros(arm.dof)
    first = om.step(lo + 0.3 * (hi - lo), z, z, lo + 0.7 * (hi - lo))
    kept = first.copy()
    assert _record(kept) == _record(first) and kept is not first
    for name in ("q", "qd", "qdd"):
        arr = getattr(first, name)
        assert arr.shape == (arm.dof,) and arr.dtype == np.float64
        assert not arr.flags.writeable
        with pytest.raises(ValueError):
            arr[0] = 1.0
        assert getattr(kept, name).flags.writeable
    second = om.step(first.q, first.qd, first.qdd, lo + 0.7 * (hi - lo))
    assert second is first  # the same record, overwritten in place
    assert not np.array_equal(kept.q, second.q)  # the copy kept the first set point
    assert second.duration_s == pytest.approx(kept.duration_s - om.dt_s, abs=1e-9)


@pytest.mark.parametrize("name", ARMS)
def test_the_fast_path_equals_the_general_step(name: str) -> None:
    """The same measured sequence (noise, encoder counts, kicks beyond the tolerance, limit
    refreshes, new targets) through ``step`` and through the general ``_step`` alone: every
    output value and counter equal, bit for bit."""
    arm = load_arm(name)
    fast, general = OnlineMotion(arm), OnlineMotion(arm)
    act = ActuatorSet(arm)
    count = 2.0 * np.pi / (act.counts_per_rev * act.n)
    rng = np.random.default_rng(17)
    lo, hi = _box(arm)
    z = np.zeros(arm.dof)
    steps = 0
    for _move in range(4):
        goal = rng.uniform(lo, hi)
        q, qd, qdd = rng.uniform(lo, hi), z, z
        for _ in range(1500):
            a = _record(fast.step(q, qd, qdd, goal))
            b = _record(general._step(q, qd, qdd, goal, 0.0, 0.0))
            assert a == b
            steps += 1
            lim = general.limits
            assert lim is not None
            kick = rng.random() < 0.01
            q = np.round((np.array(a[0]) + rng.normal(0.0, count) * (1 + 30 * kick)) / count)
            q = np.clip(q * count, [j.lower.v for j in arm.joints], [j.upper.v for j in arm.joints])
            qd = np.array(a[1]) + rng.normal(0.0, 0.004, arm.dof) * (lim.v_max - lim.v_min)
            qdd = np.array(a[2]) + rng.normal(0.0, 0.004, arm.dof) * (lim.a_max - lim.a_min)
            if a[4]:
                break
    for attr in ("resyncs", "refreshes", "recoveries"):
        assert getattr(fast, attr) == getattr(general, attr)
    assert fast.refreshes > 0 or name == "auger_arm"
    assert fast.resyncs > 4


@pytest.mark.parametrize("name", ARMS)
def test_states_that_are_not_finite_continue_the_plan(name: str) -> None:
    """NaN and ±inf on any value (a sensor dropout), mixed with exact feedback and states beyond
    the tracking tolerance (finite hostile ones: ``test_online_soak``): no step raises, every
    set point is finite, and a non-finite state gives exactly the step that exact feedback
    (the last set point passed back) gives, saying so; the target is still reached."""
    arm = load_arm(name)
    om, twin = OnlineMotion(arm), OnlineMotion(arm)  # twin: the last set point instead
    rng = np.random.default_rng(23)
    lo, hi = _box(arm)
    goal = lo + 0.65 * (hi - lo)
    z = np.zeros(arm.dof)
    o = om.step(lo + 0.35 * (hi - lo), z, z, goal)
    t = twin.step(lo + 0.35 * (hi - lo), z, z, goal)
    held = 0
    for k in range(30_000):
        state = np.array([o.q, o.qd, o.qdd])
        given = state.copy()
        kind = rng.random()
        if kind < 0.1 and k < 3000:
            hits = rng.integers(1, 4)
            rows, cols = rng.integers(0, 3, hits), rng.integers(0, arm.dof, hits)
            state[rows, cols] = rng.choice([math.nan, math.inf, -math.inf], hits)
        elif kind < 0.13 and k < 3000:  # tracking error beyond the tolerance: a re-plan
            state[0] += rng.normal(0.0, 1e-3, arm.dof)
            given = state
        o = om.step(state[0], state[1], state[2], goal)
        t = twin.step(given[0], given[1], given[2], goal)
        assert np.all(np.isfinite(o.q)) and np.all(np.isfinite(o.qd))
        assert np.all(np.isfinite(o.qdd)) and math.isfinite(o.duration_s)
        assert _record(o)[:6] == _record(t)[:6]
        if not np.all(np.isfinite(state)):
            held += 1
            assert o.recovery.startswith("held_plan") and not o.resynced
        else:
            assert o.recovery == t.recovery
        if o.finished:
            break
    assert o.finished, "the target is reached after the dropouts"
    np.testing.assert_allclose(o.q, goal, atol=1e-9)
    assert held > 20 and om.recoveries == twin.recoveries + held


def test_a_state_that_is_not_finite_at_the_first_step_is_an_input_error() -> None:
    """Nothing to continue: the one case a non-finite state is refused."""
    arm = load_arm("auger_arm")
    lo, hi = _box(arm)
    z = np.zeros(arm.dof)
    q = 0.5 * (lo + hi)
    q[1] = math.nan
    with pytest.raises(InputError, match="finite"):
        OnlineMotion(arm).step(q, z, z, 0.5 * (lo + hi))


def test_arguments_of_any_form_give_a_step_or_an_input_error() -> None:
    """States as lists, tuples, (n, 1) / (1, n) / float32 / int / object arrays, with None,
    strings, NaN, wrong sizes, in any of the three places, on both paths (the fast one and the
    general one, after a kick): each step returns an output or raises InputError, never
    another exception, and a valid motion goes on afterwards."""
    arm = load_arm("trailer_arm")
    n = arm.dof
    om = OnlineMotion(arm)
    lo, hi = _box(arm)
    goal = lo + 0.7 * (hi - lo)
    z = np.zeros(n)
    o = om.step(lo + 0.3 * (hi - lo), z, z, goal).copy()
    rng = np.random.default_rng(31)

    def forms(x: np.ndarray) -> list[object]:
        obj = x.astype(object)
        obj[int(rng.integers(n))] = None
        txt = x.astype(object)
        txt[int(rng.integers(n))] = "0.1"
        return [
            x,
            x.tolist(),
            tuple(x.tolist()),
            x[:, None],
            x[None, :],
            x.astype(np.float32),
            np.round(x).astype(int),
            obj,
            txt,
            np.append(x, 0.0),
            x[:-1],
            np.array(0.0),
            [[0.0] * n],
            None,
            "q",
        ]

    outcomes = {"output": 0, "InputError": 0}
    for trial in range(600):
        state = [o.q.copy(), o.qd.copy(), o.qdd.copy()]
        if trial % 3 == 1:  # beyond the tracking tolerance: the re-plan path
            state[0] = state[0] + 1e-3
        k = int(rng.integers(3))
        choice = forms(state[k])
        state[k] = choice[int(rng.integers(len(choice)))]  # type: ignore[call-overload]
        try:
            got = om.step(state[0], state[1], state[2], goal)  # type: ignore[arg-type]
        except InputError:
            outcomes["InputError"] += 1
            continue
        outcomes["output"] += 1
        assert np.all(np.isfinite(got.q)) and np.all(np.isfinite(got.qd))
        o = got.copy()
    assert outcomes["output"] > 100 and outcomes["InputError"] > 50
    for _ in range(20_000):
        o = om.step(o.q, o.qd, o.qdd, goal)
        if o.finished:
            break
    assert o.finished


class _AlwaysUpdate(OnlineMotion):
    """The motion calling ``Ruckig.update`` at every step, as before follow steps sampled
    ruckig's plan in Python (the reference of the test below; ruckig's last input then always
    holds the last set point)."""

    def step(self, *args: object, **kw: object) -> OnlineOutput:  # type: ignore[override]
        self._in_sync = False
        return super().step(*args, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ARMS)
def test_sampling_the_plan_in_python_equals_ruckig_update(name: str) -> None:
    """Follow steps take ruckig's next sample in Python (its clock, ``at_time``, finished past
    the duration) instead of calling update: every output equal to calling update at every
    step, bit for bit, through measured noise, kicks, limit refreshes, new targets, targets
    reached and held, hostile finite states (recoveries, braking included) and NaN states."""
    arm = load_arm(name)
    fast, ref = OnlineMotion(arm), _AlwaysUpdate(arm)
    act = ActuatorSet(arm)
    count = 2.0 * np.pi / (act.counts_per_rev * act.n)
    rng = np.random.default_rng(41)
    lo, hi = _box(arm)
    z = np.zeros(arm.dof)
    q, qd, qdd = 0.5 * (lo + hi), z, z
    for _move in range(8):
        goal = rng.uniform(lo, hi)
        for k in range(2500):
            a = _record(fast.step(q, qd, qdd, goal))
            b = _record(ref.step(q, qd, qdd, goal))
            assert a == b, (k, a, b)
            lim = ref.limits
            assert lim is not None
            u = rng.random()
            q, qd, qdd = np.array(a[0]), np.array(a[1]), np.array(a[2])
            if u < 0.5:  # measured: encoder counts and noise
                q = np.clip(
                    np.round((q + rng.normal(0.0, count)) / count) * count,
                    [j.lower.v for j in arm.joints],
                    [j.upper.v for j in arm.joints],
                )
                qd = qd + rng.normal(0.0, 0.003, arm.dof) * (lim.v_max - lim.v_min)
            elif u < 0.51:  # a kick beyond the tolerance
                q = q + rng.normal(0.0, 30 * count, arm.dof)
            elif u < 0.512:  # a hostile finite value
                q[int(rng.integers(arm.dof))] = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(
                    0, 300
                )
            elif u < 0.515:  # a dropout
                qdd = qdd.copy()
                qdd[int(rng.integers(arm.dof))] = math.nan
            if a[4] and rng.random() < 0.05:
                break  # (else: held at the target for a while)
            if k == 1200 and rng.random() < 0.5:
                goal = rng.uniform(lo, hi)  # a new target while moving
    for attr in ("resyncs", "refreshes", "recoveries"):
        assert getattr(fast, attr) == getattr(ref, attr)
    assert fast.recoveries > 0 and fast.resyncs > 8


class _FailingRuckig:
    """Ruckig whose next ``fail`` updates raise (a stand-in for a numerical failure)."""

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


@pytest.mark.parametrize(
    ("fail", "expected"),
    [(1, "clamped"), (2, "previous_limits"), (3, "previous_plan"), (4, "brake")],
)
def test_after_each_recovery_sampling_equals_ruckig_update(fail: int, expected: str) -> None:
    """Every recovery (braking too: its input is then restored, so the next step re-plans),
    and the steps after it, equal between sampling the plan in Python and calling update."""
    arm = load_arm("trailer_arm")
    fast, ref = OnlineMotion(arm), _AlwaysUpdate(arm)
    lo, hi = _box(arm)
    q, goal = lo + 0.3 * (hi - lo), lo + 0.7 * (hi - lo)
    z = np.zeros(arm.dof)
    a = _record(fast.step(q, z, z, goal))
    assert a == _record(ref.step(q, z, z, goal))
    for _ in range(200):  # far enough for a refresh: previous limits exist
        state = (np.array(a[0]), np.array(a[1]), np.array(a[2]))
        a = _record(fast.step(*state, goal))
        assert a == _record(ref.step(*state, goal))
    fast._ruckig = _FailingRuckig(fast._ruckig, fail)  # type: ignore[assignment]
    ref._ruckig = _FailingRuckig(ref._ruckig, fail)  # type: ignore[assignment]
    state = (np.array(a[0]) + 0.01, np.array(a[1]), np.array(a[2]))
    a = _record(fast.step(*state, goal))
    assert a == _record(ref.step(*state, goal)) and a[6] == expected
    for _ in range(300):
        state = (np.array(a[0]), np.array(a[1]), np.array(a[2]))
        a = _record(fast.step(*state, goal))
        assert a == _record(ref.step(*state, goal)) and a[6] == ""
