"""Time-optimal path parametrisation with toppra under the DC-motor limits.

The √x terms of back-EMF and viscous friction are convexified around a reference profile and the
reference is moved to each solution until the duration settles or the bounds cost less than
``tol`` of a limit at every row that binds (see :mod:`planner.trajectory.constraints` for
exactly how, and why it is conservative). After it
settles, the exact model is evaluated at every segment midpoint; where it exceeds a limit, that
joint's limit is tightened at the two ends of the segment and the iteration resumes.

Each solve is toppra's algorithm (reachability analysis with its seidel LP, interpolation
scheme) on the rows of :class:`MotorLimitConstraint`. By default it runs compiled
(:mod:`planner.trajectory.reachability_kernel`, the rows from
:mod:`planner.trajectory.rows_kernel`), equal to toppra's own ``TOPPRA`` class to rounding and
≈ 5× faster, because a solve of 100 stages is ≈ 0.1 ms of LPs inside 3–4 ms of Python around
them; ``engine="toppra"`` runs toppra's class itself (the reference the kernel is tested
against).
"""

from __future__ import annotations

import functools
import logging
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from planner.dynamics import ActuatorSet, RigidBody
from planner.dynamics.loads import ExternalLoad, ToolForce
from planner.errors import InfeasibleError, InputError
from planner.trajectory.constraints import MotorLimitConstraint, PathDynamics, PlanningLimits
from planner.trajectory.path import JointPath
from planner.trajectory.reachability_kernel import reachability

__all__ = [
    "ProfileSamples",
    "ToppraSolution",
    "path_grid",
    "sample_profile",
    "screening_duration",
    "solve_toppra",
]

FloatArray = NDArray[np.float64]

_TOPPRA_LOG = logging.getLogger("toppra")
_quiet_lock = threading.Lock()
_quiet_depth = 0
_quiet_saved = logging.NOTSET


@contextmanager
def _toppra_quiet() -> Iterator[None]:
    """toppra logs a warning for every failed attempt, and failures are reported here as
    exceptions: raise its logger to ERROR during our calls only, then restore the user's level
    (toppra's child loggers inherit it; a logger filter would not see their records)."""
    global _quiet_depth, _quiet_saved
    with _quiet_lock:
        if _quiet_depth == 0:
            _quiet_saved = _TOPPRA_LOG.level
            if _TOPPRA_LOG.getEffectiveLevel() < logging.ERROR:
                _TOPPRA_LOG.setLevel(logging.ERROR)
        _quiet_depth += 1
    try:
        yield
    finally:
        with _quiet_lock:
            _quiet_depth -= 1
            if _quiet_depth == 0:
                _TOPPRA_LOG.setLevel(_quiet_saved)


@dataclass(frozen=True)
class ToppraSolution:
    """A path-velocity profile on a grid, with constant path acceleration on each segment.

    Attributes:
        s: grid points, shape (N+1,).
        x: ṡ² at the grid points, shape (N+1,).
        u: s̈ on each segment, shape (N,).
        t: time at the grid points, shape (N+1,), s.
        duration_s: t[-1].
        iterations: toppra solves made (convexification and midpoint tightening).
        durations_s: duration after each solve (non-increasing within a convexification run).
        current_ratio: exact (|i| + ZOH ripple) / current limit at the grid points, (N+1, n).
        voltage_ratio: exact |V| / voltage limit at the grid points, shape (N+1, n).
        speed_ratio: |q̇| / speed limit at the grid points, shape (N+1, n).
        midpoint_voltage_ratio: max over midpoints of exact |V| / voltage limit, per joint (n,).
    """

    s: FloatArray
    x: FloatArray
    u: FloatArray
    t: FloatArray
    duration_s: float
    iterations: int
    durations_s: list[float]
    current_ratio: FloatArray
    voltage_ratio: FloatArray
    speed_ratio: FloatArray
    midpoint_voltage_ratio: FloatArray


def toppra_constraint(con: MotorLimitConstraint) -> object:
    """``con`` as a toppra ``LinearConstraint`` (interpolation scheme, identical rows), for
    toppra's own classes (the reference engine, tests, benchmarks). toppra is imported here, not
    at module load: it costs ≈ 0.7 s (matplotlib.pyplot, scipy.interpolate) that the default
    compiled engine does not need."""
    return _toppra_classes()[0](con)


def reused_toppra(con: MotorLimitConstraint, path: JointPath, s: FloatArray) -> _ReusedToppra:
    """toppra's TOPPRA on ``con`` with its seidel solver, built once per path and re-solved after
    the constraint's reference moves (:meth:`_ReusedToppra.refresh`), with lean driver loops.

    Why: a toppra solve of 100 stages costs about 0.1 ms in its Cython LP solver and 4–5 ms in
    the Python around it (an array allocated and NaN-checked per stage, the solver-availability
    probe on every construction). The overrides make the same calls to the same solver in the
    same order, so the result is toppra's to the last bit (tested against the stock class);
    ``compute_parameterization`` (the forward pass with its retries) is toppra's own.
    """
    return _toppra_classes()[1](con, path, s)


class _ReusedToppra(Protocol):
    def refresh(self) -> None: ...

    def compute_parameterization(
        self, sd_start: float, sd_end: float
    ) -> tuple[FloatArray | None, FloatArray | None, FloatArray | None]: ...

    def compute_controllable_sets(self, sdmin: float, sdmax: float) -> FloatArray: ...


@functools.cache
def _toppra_classes() -> tuple[type, type]:
    """The toppra adapter classes, defined on first use (toppra imported then)."""
    import toppra.solverwrapper
    from toppra.algorithm import TOPPRA
    from toppra.constraint import DiscretizationType, LinearConstraint
    from toppra.solverwrapper.cy_seidel_solverwrapper import seidelWrapper

    probe = toppra.solverwrapper.available_solvers
    solvers: list[tuple[tuple[str, bool], ...]] = []

    def solvers_once(output_msg: bool = False) -> tuple[tuple[str, bool], ...]:
        """toppra's ``available_solvers`` (which installed solvers it can use), probed once."""
        if not solvers:
            solvers.append(tuple(probe(output_msg=False)))
        return solvers[0]

    class Constraint(LinearConstraint):
        def __init__(self, con: MotorLimitConstraint) -> None:
            super().__init__()
            self.con = con
            self.set_discretization_type(DiscretizationType.Interpolation)
            self.identical = True

        def compute_constraint_params(
            self, path: JointPath, gridpoints: FloatArray, *args: object, **kwargs: object
        ) -> tuple[object, ...]:
            return self.con.compute_constraint_params(path, gridpoints)

    class Reused(TOPPRA):
        def __init__(self, con: MotorLimitConstraint, path: JointPath, s: FloatArray) -> None:
            # toppra's constructor probes the installed solvers (importlib lookups, ≈ 0.3 ms, a
            # sixth of a coarse solve) although we name ours: answer from the first probe.
            toppra.solverwrapper.available_solvers = solvers_once
            try:
                super().__init__([Constraint(con)], path, gridpoints=s, solver_wrapper="seidel")
            finally:
                toppra.solverwrapper.available_solvers = probe
            deltas = np.diff(np.asarray(s, dtype=float))
            self._g_forward = np.zeros((deltas.size, 2))
            self._g_forward[:, 0] = -2.0 * deltas
            self._g_forward[:, 1] = -1.0
            self._g_up = np.array([1e-9, -1.0])
            self._g_down = -self._g_up

        def refresh(self) -> None:
            """Take the constraint's current rows (after ``set_reference``)."""
            self.solver_wrapper = seidelWrapper(
                self.constraints, self.path, self.gridpoints, solve_lp1d=True
            )

        def compute_controllable_sets(self, sdmin: float, sdmax: float) -> FloatArray:
            """toppra's backward pass: K (N+1, 2) of controllable ṡ² (NaN rows once it fails)."""
            N = self._N
            K = np.zeros((N + 1, 2))
            lo, hi = sdmin**2, sdmax**2
            K[N] = lo, hi
            solver = self.solver_wrapper
            solve = solver.solve_stagewise_optim
            g_up, g_down, nan = self._g_up, self._g_down, np.nan
            solver.setup_solver()
            for i in range(N - 1, -1, -1):
                hi = solve(i, None, g_up, nan, nan, lo, hi)[1]
                lo = solve(i, None, g_down, nan, nan, K[i + 1, 0], K[i + 1, 1])[1]
                lo = max(lo, 0.0) if lo == lo else lo
                K[i] = lo, hi
                if lo != lo or hi != hi:
                    return K
            solver.close_solver()
            return K

        def _forward_step(self, i: int, x: float, K_next: FloatArray) -> FloatArray:
            if x != x:
                return np.array([np.nan, np.nan])
            return np.asarray(
                self.solver_wrapper.solve_stagewise_optim(
                    i, None, self._g_forward[i], x, x, K_next[0], K_next[1]
                )
            )

    return Constraint, Reused


def _times(s: FloatArray, x: FloatArray) -> FloatArray:
    sd = np.sqrt(np.maximum(x, 0.0))
    dt = 2.0 * np.diff(s) / (sd[:-1] + sd[1:])
    return np.concatenate([[0.0], np.cumsum(dt)])


def _diagnose(
    dyn: PathDynamics, limits: PlanningLimits, names: list[str], load_A: FloatArray
) -> InfeasibleError:
    """Why no profile exists: the first grid point where standing still (or barely moving)
    already needs more than a limit."""
    i, v = dyn.exact(np.zeros(dyn.s.size), np.zeros(dyn.s.size), load_A)
    ri = np.abs(i) / limits.current_A
    rv = np.abs(v) / limits.voltage_V
    worst = np.maximum(ri, rv)
    k, j = np.unravel_index(int(np.argmax(worst)), worst.shape)
    frac = 100.0 * dyn.s[k] / max(dyn.s[-1], 1e-12)
    if worst[k, j] > 1.0:
        which = "current" if ri[k, j] >= rv[k, j] else "voltage"
        val, lim, unit = (
            (abs(i[k, j]), limits.current_A[j], "A")
            if which == "current"
            else (abs(v[k, j]), limits.voltage_V[j], "V")
        )
        return InfeasibleError(
            which,
            f"joint {names[j]}, {frac:.0f} % along the path",
            f"holding against gravity, friction and loads there needs {val:.3g} {unit}, "
            f"above the planning limit {lim:.3g} {unit}",
            "lighten the payload or load, or use a stronger motor / lower gear ratio",
        )
    return InfeasibleError(
        "voltage",
        "the whole path",
        "toppra found no feasible velocity profile under the motor limits",
        "check the loads and the motor model; try fewer via points",
    )


def path_grid(length_s: float, segments: int, end_refine: int = 6) -> FloatArray:
    """Grid points on [0, S], shape (segments + 1,): uniform, except that the first and last
    uniform segments are halved ``end_refine`` times towards the ends (``segments`` in all).

    Why: toppra holds s̈ constant on a segment, and the rows must hold at both of its ends; so
    the segment in which a joint speeds up from rest (or comes to rest) is crossed at about half
    the cruise speed. The motors reach their back-EMF-limited cruise in a few mechanical time
    constants (10–20 ms), far less than a uniform segment of a long move (1 % of it), so a
    uniform grid of 100 segments loses ~1 % of the duration at each end of a long
    shoulder move. Halving the end segments 6 times brings that below 0.05 % for the same
    number of points.
    """
    k = max(0, min(int(end_refine), (segments - 2) // 2))
    uniform = segments - 2 * k
    if uniform < 2:
        return np.linspace(0.0, length_s, segments + 1)
    base = np.linspace(0.0, length_s, uniform + 1)
    h = base[1]
    fine = h * 0.5 ** np.arange(k, 0, -1)
    return np.concatenate([[0.0], fine, base[1:-1], length_s - fine[::-1], [length_s]])


def _first_reference(
    rigid: RigidBody,
    act: ActuatorSet,
    path: JointPath,
    limits: PlanningLimits,
    s: FloatArray,
    external_load: ExternalLoad | None,
    tool_force: ToolForce | None,
    voltage_rows: bool,
) -> tuple[PathDynamics, MotorLimitConstraint, FloatArray, FloatArray]:
    """The path dynamics at the grid points ``s``, the constraint, the first reference x_ref
    (P,) and the load current there (P, n), A."""
    dyn = PathDynamics(rigid, act, path, s, limits.speed, True, limits.control_period_s)
    con = MotorLimitConstraint(dyn, limits, voltage_rows)
    # Initial reference: the steady speed at which the first joint reaches its voltage limit.
    zero_load = np.zeros_like(dyn.q)
    _, _, _, _, gv, dv = dyn.coefficients(dyn.direction, zero_load)
    with np.errstate(divide="ignore", invalid="ignore"):
        cruise = np.where(
            np.abs(dv) > 0.0, np.maximum(limits.voltage_V - np.abs(gv), 0.0) / np.abs(dv), np.inf
        )
    x_ref = np.minimum(np.min(cruise, axis=1) ** 2, dyn.x_max)
    x_ref = np.where(np.isfinite(x_ref) & (x_ref > 0.0), x_ref, 0.25 * dyn.x_max)
    t_ref = _times(s, np.maximum(x_ref, 1e-12))
    load_A = dyn.load_current_A(x_ref, t_ref, external_load, tool_force)
    return dyn, con, x_ref, load_A


def screening_duration(
    rigid: RigidBody,
    act: ActuatorSet,
    path: JointPath,
    limits: PlanningLimits,
    grid_points: int = 50,
    external_load: ExternalLoad | None = None,
    tool_force: ToolForce | None = None,
) -> float:
    """Duration (s) of the first convexification solve of :func:`solve_toppra` on ``path``
    (around the cruise-speed reference, rows at the grid points only): exactly
    ``solve_toppra(..., max_iter=1, max_tighten=0).duration_s``, without the midpoint check and
    the exact-model ratios that solve goes on to compute. An estimate for comparing paths (the
    path-shape search of :func:`planner.trajectory.plan_move`); never a plan.

    Raises:
        InfeasibleError: no profile satisfies the rows (without the diagnosis of
            :func:`solve_toppra`).
    """
    s = path_grid(path.length_s, grid_points)
    dyn, con, x_ref, load_A = _first_reference(
        rigid, act, path, limits, s, external_load, tool_force, True
    )
    con.set_reference(x_ref, load_A)
    a_r, b_r, c_r = con.packed_rows()[:3]
    _K, xs, ok = reachability(a_r, b_r, c_r, dyn.x_max, s)
    if not ok:
        raise InfeasibleError(
            "current",
            "the path",
            "no velocity profile satisfies the motor limits on this path",
            "try another path shape",
        )
    x = np.maximum(np.sqrt(xs) ** 2, 0.0)
    return float(_times(s, x)[-1])


def solve_toppra(
    rigid: RigidBody,
    act: ActuatorSet,
    path: JointPath,
    limits: PlanningLimits,
    grid_points: int = 100,
    external_load: ExternalLoad | None = None,
    tool_force: ToolForce | None = None,
    tol: float = 1e-3,
    max_iter: int = 15,
    max_tighten: int = 4,
    voltage_rows: bool = True,
    end_refine: int = 6,
    engine: str = "compiled",
) -> ToppraSolution:
    """Rest-to-rest time-optimal profile along ``path`` under ``limits``.

    Args:
        grid_points: number of segments N (see :func:`path_grid` for where they are).
        external_load, tool_force: loads of the environment, evaluated at the reference
            profile of each iteration (so at the planned speed once it has converged).
        tol: relative change of duration at which the convexification stops.
        max_iter: most toppra solves per convexification run.
        max_tighten: most midpoint-tightening rounds.
        voltage_rows: False plans with the current (torque) limit alone, no back-EMF: the
            constant-torque baseline, only for comparisons.
        end_refine: halvings of the first and last segment (:func:`path_grid`; 0: uniform).
        engine: ``"compiled"``: toppra's passes and seidel LP in one compiled kernel
            (:mod:`planner.trajectory.reachability_kernel`, equal to toppra's to rounding,
            ≈ 20× faster); ``"toppra"``: toppra's own ``TOPPRA`` class and solver (the
            reference the kernel is tested against).

    Raises:
        InfeasibleError: no profile satisfies the limits (naming the joint and limit).
        InputError: an unknown ``engine``.
    """
    if engine not in ("compiled", "toppra"):
        raise InputError(f"engine must be 'compiled' or 'toppra', got {engine!r}")
    names = list(act.names)
    s = path_grid(path.length_s, grid_points, end_refine)
    s_mid = 0.5 * (s[:-1] + s[1:])
    T_c = limits.control_period_s
    dyn, con, x_ref, load_A = _first_reference(
        rigid, act, path, limits, s, external_load, tool_force, voltage_rows
    )
    mid = PathDynamics(rigid, act, path, s_mid, limits.speed, False, T_c)
    has_loads = external_load is not None or tool_force is not None
    scale_V = np.ones_like(dyn.q)
    scale_I = np.ones_like(dyn.q)

    durations: list[float] = []
    x = x_ref
    iterations = 0
    mid_ratio_V = np.zeros(len(names))
    algo: _ReusedToppra | None = None
    for _round in range(max_tighten + 1):
        prev = np.inf
        for _ in range(max_iter):
            con.set_reference(x_ref, load_A, scale_V, scale_I)
            if engine == "compiled":
                a_r, b_r, c_r = con.packed_rows()[:3]
                _K, xs, ok = reachability(a_r, b_r, c_r, dyn.x_max, s)
                sd = np.sqrt(xs) if ok else None
            else:
                if algo is None:
                    algo = reused_toppra(con, path, s)
                else:
                    algo.refresh()
                with _toppra_quiet():
                    _sdd, sd, _v = algo.compute_parameterization(0.0, 0.0)
            iterations += 1
            if sd is None or not np.all(np.isfinite(sd)):
                raise _diagnose(dyn, limits, names, load_A)
            x = np.maximum(np.asarray(sd, dtype=float) ** 2, 0.0)
            dur = float(_times(s, x)[-1])
            durations.append(dur)
            # Converged when the duration has settled, or (without loads, which move with the
            # reference) when the rows around this reference are within tol of the exact model
            # at the solution: a new reference could not free more than that.
            gap = con.packed_gap if engine == "compiled" else con.linearisation_gap
            settled = abs(prev - dur) <= tol * dur or (
                not has_loads
                and _ + 1 < max_iter  # the last solve of the run in any case
                and gap(np.diff(x) / (2.0 * np.diff(s)), x) <= tol
            )
            x_ref = x
            if has_loads:
                load_A = dyn.load_current_A(x, _times(s, x), external_load, tool_force)
            if settled:
                break
            prev = dur
        # Exact model at the segment midpoints (the rows hold only at the segment ends).
        u = np.diff(x) / (2.0 * np.diff(s))
        xm = 0.5 * (x[:-1] + x[1:])
        tm = 0.5 * (_times(s, x)[:-1] + _times(s, x)[1:])
        mid_load = mid.load_current_A(xm, tm, external_load, tool_force)
        im, vm = mid.exact(u, xm, mid_load)
        lim_V = limits.voltage_V * np.minimum(scale_V[:-1], scale_V[1:])
        lim_I = limits.current_A * np.minimum(scale_I[:-1], scale_I[1:])
        rv = np.abs(vm) / lim_V if voltage_rows else np.zeros_like(vm)
        ri = (np.abs(im) + mid.ripple_A(u, xm)) / lim_I
        mid_ratio_V = np.max(np.abs(vm) / limits.voltage_V, axis=0)
        over_V = rv > 1.0 + 1e-6
        over_I = ri > 1.0 + 1e-6
        if not (over_V.any() or over_I.any()):
            break
        for over, ratio, scale in ((over_V, rv, scale_V), (over_I, ri, scale_I)):
            kk, jj = np.nonzero(over)
            f = 0.999 / ratio[kk, jj]
            scale[kk, jj] = np.minimum(scale[kk, jj], scale[kk, jj] * f)
            scale[kk + 1, jj] = np.minimum(scale[kk + 1, jj], scale[kk + 1, jj] * f)

    u = np.diff(x) / (2.0 * np.diff(s))
    t = _times(s, x)
    u_pt = np.concatenate([u, u[-1:]])
    i_g, v_g = dyn.exact(u_pt, x, load_A)
    i_g = np.abs(i_g) + dyn.ripple_A(u_pt, x)
    speed = np.abs(dyn.dq) * np.sqrt(x)[:, None]
    return ToppraSolution(
        s=s,
        x=x,
        u=u,
        t=t,
        duration_s=float(t[-1]),
        iterations=iterations,
        durations_s=durations,
        current_ratio=np.abs(i_g) / limits.current_A,
        voltage_ratio=np.abs(v_g) / limits.voltage_V,
        speed_ratio=speed / limits.speed,
        midpoint_voltage_ratio=mid_ratio_V,
    )


@dataclass(frozen=True)
class ProfileSamples:
    """A profile sampled in time: time_s (T,), s, sd, sdd (T,), q, qd, qdd (T, n)."""

    time_s: FloatArray
    s: FloatArray
    sd: FloatArray
    sdd: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray


def sample_profile(path: JointPath, sol: ToppraSolution, rate_hz: float) -> ProfileSamples:
    """Sample the profile at ``rate_hz`` from 0 to the first sample at or after the end; samples
    after the end hold the final rest state. Exact within each constant-s̈ segment."""
    T = sol.duration_s
    count = int(np.ceil(T * rate_hz - 1e-9)) + 1
    t = np.arange(count) / rate_hz
    k = np.clip(np.searchsorted(sol.t, t, side="right") - 1, 0, sol.u.size - 1)
    tau = np.clip(t - sol.t[k], 0.0, sol.t[k + 1] - sol.t[k])
    sd0 = np.sqrt(sol.x[k])
    sdd = sol.u[k]
    sd = np.maximum(sd0 + sdd * tau, 0.0)
    s = np.minimum(sol.s[k] + sd0 * tau + 0.5 * sdd * tau**2, sol.s[k + 1])
    after = t >= T
    s = np.where(after, sol.s[-1], s)
    sd = np.where(after, 0.0, sd)
    sdd = np.where(after, 0.0, sdd)
    dq = path(s, 1)
    q = path(s, 0)
    qd = dq * sd[:, None]
    qdd = dq * sdd[:, None] + path(s, 2) * (sd**2)[:, None]
    return ProfileSamples(time_s=t, s=s, sd=sd, sdd=sdd, q=q, qd=qd, qdd=qdd)
