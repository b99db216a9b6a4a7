"""The compiled toppra pieces give toppra's numbers: the TOPP-RA kernel against toppra's own
TOPPRA class and seidel solver, the compiled rows and gap against the numpy expressions, the
compiled screening of a shaped path against the numpy screening solve, the compiled reference
sampling against its Hermite formula."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from planner.dynamics import ActuatorSet, RigidBody
from planner.dynamics.closed_form_kernel import closed_form_packed
from planner.dynamics.effects import ArmEffects
from planner.errors import InfeasibleError, InputError
from planner.machines.loader import load_arm
from planner.machines.schema import ArmModel
from planner.sim.reference import ArmReference
from planner.trajectory import PlanningLimits, joint_path, solve_toppra
from planner.trajectory.api import _screening_parameters
from planner.trajectory.constraints import MotorLimitConstraint, PathDynamics
from planner.trajectory.path import JointPath, ShapedPath
from planner.trajectory.screen_kernel import shaped_screening
from planner.trajectory.toppra_backend import path_grid, screening_duration

ARMS = ("trailer_arm", "auger_arm")


def _moves(arm: ArmModel, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    lo = np.maximum([j.lower.v for j in arm.joints], -6.0)
    hi = np.minimum([j.upper.v for j in arm.joints], 6.0)
    return [(rng.uniform(lo, hi), rng.uniform(lo, hi)) for _ in range(count)]


def _paths(arm: ArmModel, speed: np.ndarray, seed: int) -> list[JointPath]:
    """Straight lines, shaped lines and a spline through a via point (which may reverse)."""
    rng = np.random.default_rng(seed)
    out: list[JointPath] = []
    for q0, q1 in _moves(arm, 6, seed):
        out.append(joint_path(arm, q0, q1, None, speed))
        out.append(ShapedPath(q0, q1, speed, rng.uniform(-0.45, 0.45, (2, arm.dof))))
    q0, q1 = _moves(arm, 1, seed + 1)[0]
    via = 0.5 * (q0 + q1) + 0.1 * (q1 - q0)[::-1]
    lo = np.array([j.lower.v for j in arm.joints])
    hi = np.array([j.upper.v for j in arm.joints])
    # (a spline that leaves the travel is refused: the lines above still cover the kernel)
    with contextlib.suppress(InputError):
        out.append(joint_path(arm, q0, q1, np.clip(via, lo, hi)[None, :], speed))
    return out


@pytest.mark.parametrize("name", ARMS)
def test_compiled_toppra_equals_toppra(name: str) -> None:
    arm = load_arm(name)
    rb, act = RigidBody(arm), ActuatorSet(arm)
    lim = PlanningLimits.from_actuators(act, 0.0, 0.02)
    for path in _paths(arm, lim.speed, 11):
        for grid, iters in ((100, 15), (50, 1)):
            try:
                ref = solve_toppra(rb, act, path, lim, grid, max_iter=iters, engine="toppra")
            except InfeasibleError:
                with pytest.raises(InfeasibleError):
                    solve_toppra(rb, act, path, lim, grid, max_iter=iters)
                continue
            got = solve_toppra(rb, act, path, lim, grid, max_iter=iters)
            assert got.iterations == ref.iterations
            assert got.duration_s == pytest.approx(ref.duration_s, rel=1e-10)
            np.testing.assert_allclose(got.x, ref.x, rtol=1e-8, atol=1e-10 * float(ref.x.max()))


def test_unknown_engine_is_an_input_error() -> None:
    arm = load_arm("auger_arm")
    rb, act = RigidBody(arm), ActuatorSet(arm)
    lim = PlanningLimits.from_actuators(act)
    q0, q1 = _moves(arm, 1, 0)[0]
    with pytest.raises(InputError):
        solve_toppra(rb, act, joint_path(arm, q0, q1, None, lim.speed), lim, engine="fast")


@pytest.mark.parametrize("name", ARMS)
def test_compiled_rows_and_gap_equal_the_numpy_rows(name: str) -> None:
    arm = load_arm(name)
    rb, act = RigidBody(arm), ActuatorSet(arm)
    lim = PlanningLimits.from_actuators(act, 0.0, 0.02)
    rng = np.random.default_rng(5)
    for path in _paths(arm, lim.speed, 3):
        s = path_grid(path.length_s, 40)
        dyn = PathDynamics(rigid=rb, act=act, path=path, s=s, speed_limit=lim.speed)
        for voltage_rows in (True, False):
            con = MotorLimitConstraint(dyn, lim, voltage_rows)
            x_ref = rng.uniform(0.05, 1.0, s.size) * dyn.x_max
            load = rng.normal(0.0, 0.1, dyn.q.shape)
            scale = rng.uniform(0.9, 1.0, dyn.q.shape)
            con.set_reference(x_ref, load, scale, scale[::-1].copy())
            a, b, c = con.rows()
            pa, pb, pc = con.packed_rows()[:3]
            np.testing.assert_array_equal(pa, a)
            np.testing.assert_allclose(pb, b, rtol=1e-14, atol=1e-14 * float(np.abs(b).max()))
            np.testing.assert_allclose(pc, c, rtol=1e-14, atol=1e-14 * float(np.abs(c).max()))
            x = x_ref * rng.uniform(0.7, 1.3, s.size)
            u = np.diff(x) / (2.0 * np.diff(s))
            assert con.packed_gap(u, x) == pytest.approx(con.linearisation_gap(u, x), rel=1e-12)


@pytest.mark.parametrize("name", ARMS)
def test_compiled_screening_equals_the_numpy_screening(name: str) -> None:
    arm = load_arm(name)
    rb, act = RigidBody(arm), ActuatorSet(arm)
    lim = PlanningLimits.from_actuators(act, 0.0, 0.02)
    packed, _ = closed_form_packed(rb)
    assert packed is not None
    kp, jp = _screening_parameters(act, ArmEffects.from_arm(arm), lim)
    rng = np.random.default_rng(9)
    for q0, q1 in _moves(arm, 12, 9):
        cd = rng.uniform(-0.45, 0.45, (2, arm.dof))
        path = ShapedPath(q0, q1, lim.speed, cd)
        try:
            want = screening_duration(rb, act, path, lim, 50)
        except InfeasibleError:
            want = float("inf")
        grid = path_grid(path.length_s, 50)
        got = shaped_screening(
            q0, q1 - q0, float(grid[-1]), cd, grid, packed, kp, jp, lim.control_period_s
        )
        assert got == pytest.approx(want, rel=1e-12)
        if np.isfinite(want):
            full = solve_toppra(rb, act, path, lim, 50, max_iter=1, max_tighten=0)
            assert full.duration_s == pytest.approx(want, rel=1e-14)


def test_compiled_reference_sampling_is_the_hermite_formula() -> None:
    rng = np.random.default_rng(2)
    T = np.cumsum(rng.uniform(0.001, 0.01, 30))
    q, qd, qdd = (rng.normal(size=(30, 3)) for _ in range(3))
    ref = ArmReference(time_s=T, q=q, qd=qd, qdd=qdd)
    t = np.concatenate([[T[0] - 0.1], rng.uniform(T[0], T[-1], 200), T, [T[-1] + 0.1]])
    gq, gqd, gqdd = ref.sample(t)
    for k, tk in enumerate(t):
        if tk > T[-1]:
            want = (q[-1], np.zeros(3), np.zeros(3))
        elif tk < T[0]:
            want = (q[0], qd[0], np.zeros(3))
        else:
            j = min(max(int(np.searchsorted(T, tk, side="right")) - 1, 0), T.size - 2)
            dt = T[j + 1] - T[j]
            s = (tk - T[j]) / dt
            h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
            h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
            want = (
                h00 * q[j] + h10 * dt * qd[j] + h01 * q[j + 1] + h11 * dt * qd[j + 1],
                h00 * qd[j] + h10 * dt * qdd[j] + h01 * qd[j + 1] + h11 * dt * qdd[j + 1],
                (1 - s) * qdd[j] + s * qdd[j + 1],
            )
        for got, exp in zip((gq[k], gqd[k], gqdd[k]), want, strict=True):
            np.testing.assert_allclose(got, exp, rtol=1e-12, atol=1e-12)
