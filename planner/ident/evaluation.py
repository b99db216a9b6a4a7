"""The gap metric's evaluator and the parameter space of the output-error fits (issue 12).

:class:`_Evaluator` simulates a model on prepared runs (:func:`_prepare`) and measures the gap
metric: open loop, the position error of the simulation restarted from the measured state every
:data:`HORIZON_S` (the input reconstructed between samples as the description's ``input.hold``
says: held or interpolated); closed loop, the error of the drive force the simulated loop
commands from the reference, low-passed at the IDIM band. :class:`_Space` maps a model (the
nominal part and at most one effect) to the scaled, bounded vector that :func:`_fit`
(``scipy.optimize.least_squares``) refines. Used by :mod:`planner.ident.verdict` and
:mod:`planner.ident.noise_floor`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from planner.ident.description import LogRun, LogSet
from planner.ident.idim import derivatives
from planner.ident.models import Effect, Scales
from planner.ident.plant import LoopParams, PlantParams, simulate_plant, simulate_windows

__all__ = ["HORIZON_S"]

FloatArray = NDArray[np.float64]

HORIZON_S = 0.5
_NOMINAL = ("mass", "coulomb_pos", "coulomb_neg", "viscous_pos", "viscous_neg", "stiction")


# --------------------------------------------------------------------------- evaluation


@dataclass(frozen=True)
class _Prepared:
    run: LogRun
    starts: NDArray[np.int64]
    q0s: FloatArray
    v0s: FloatArray
    excitation: FloatArray | None  # closed loop: input the controller does not explain
    target: FloatArray  # what the metric compares: position (open) or force (closed)
    stride: int


def _controller_output(ls: LogSet, run: LogRun) -> FloatArray:
    """The controller law evaluated on the measured signals (logged input units), with the
    loop's joint-side gains (:func:`_loop`)."""
    c = ls.controller
    lp = _loop(ls)
    assert c is not None and lp is not None and run.reference is not None
    q = run.position
    dt = run.dt_s
    qf = 0.5 * (q + np.concatenate([q[:1], q[:-1]])) if lp.two_sample_average else q
    dq = np.concatenate([[0.0], np.diff(qf)]) / dt
    e = run.reference - q
    integ = np.cumsum(e) * dt
    if lp.cascade:
        u = lp.kd_or_kv * (lp.kp * e + lp.ki * integ - dq)
    else:
        u = lp.kp * e - lp.kd_or_kv * dq + lp.ki * integ
    return np.asarray(u, dtype=np.float64)


def _loop(ls: LogSet) -> LoopParams | None:
    c = ls.controller
    if c is None or not ls.closed_loop:
        return None
    form = c.resolved_form
    kd = (c.kv if form == "cascade" else c.kd) or 0.0
    scale = ls.motor_rad_per_joint_unit if c.gains_side == "motor" else 1.0
    return LoopParams(
        cascade=form == "cascade",
        kp=c.kp if form == "cascade" else c.kp * scale,
        kd_or_kv=kd * scale,
        ki=c.ki if form == "cascade" else c.ki * scale,
        two_sample_average=c.speed_estimate == "two_sample_average",
        output_limit=c.output_limit or 0.0,
        gain=ls.input_gain,
        # the fit's loop reads the exact position: a quantised one makes the cost piecewise
        # constant in the parameters; the noise floor simulates the real, quantised reading
        quantum=0.0,
    )


def _speed(run: LogRun, cutoff_hz: float) -> FloatArray:
    """The measured speed, shape (n,), position units/s: the zero-phase filtered derivative
    (:func:`planner.ident.idim.derivatives`). Inside a run only: at its first samples the
    filter's padding bends the trajectory (:func:`_start_speed`)."""
    return (
        derivatives(run.position, run.dt_s, cutoff_hz).dq
        if run.n > 30
        else np.gradient(run.position, run.dt_s)
    )


_START_DEGREE = 3
"""Degree of the one-sided least-squares polynomial that :func:`_start_speed` fits (assumed:
one above a constant acceleration, so that a joint braking or speeding up at the start, with
the jerk of a smooth profile, is followed; measured against the independent simulator's true
speed on the mid-motion runs of dev seeds 8080 and 3141, cases 01/02/04: degree 3 within
0.5 %, degree 2 up to 6.5 %, degree 1 up to 46 %, the zero-phase filter up to 14 %)."""


def _start_speed(run: LogRun, cutoff_hz: float) -> float:
    """The speed at the run's first sample, position units/s: the slope at t = 0 of a
    least-squares cubic (:data:`_START_DEGREE`) through the first samples, over one period of
    the analysis band's cutoff (the time scale on which the band holds the motion smooth, the
    filter's own).

    A run recorded mid-motion has no samples before its first: a zero-phase filter pads the
    edge by odd reflection, which takes the acceleration there for zero, so while the joint
    brakes or speeds up its speed reads several per cent off (3.4 % low on 8080/01's
    test run), and a closed loop restarted from it answers with a force transient larger than
    the complete model's whole remaining gap. A one-sided polynomial fit has no padding."""
    m = round(1.0 / (cutoff_hz * run.dt_s)) if cutoff_hz > 0.0 else 0
    # at least twice the coefficients, so that the fit averages the encoder's counts (assumed)
    m = min(max(m, 2 * (_START_DEGREE + 1)), run.n)
    if m <= _START_DEGREE + 1:
        return float(_speed(run, cutoff_hz)[0])
    t = np.arange(m, dtype=np.float64) * run.dt_s
    coef = np.polynomial.polynomial.polyfit(t, run.position[:m], _START_DEGREE)
    return float(coef[1])


def _away_from_jumps(force: FloatArray, starts: NDArray[np.int64], guard: int) -> NDArray[np.int64]:
    """Window starts moved to ``guard`` samples before any jump of the input near them.

    The speed a restart takes from the data is a zero-phase filter's: at a jump of the input
    the acceleration jumps, and the filtered speed is smeared over the filter's time scale
    (``guard``) on both sides, so a restart there starts the coast-down after a step from a
    wrong speed."""
    if starts.size < 2 or force.size < 3:
        return starts
    du = np.abs(np.diff(force))
    jumps = np.flatnonzero(du > 0.1 * max(float(np.ptp(force)), 1e-300)) + 1
    if not jumps.size:
        return starts
    out = starts.copy()
    for k in range(1, out.size):
        near = jumps[np.abs(jumps - out[k]) <= guard]
        if near.size:
            out[k] = max(int(near.min()) - guard, int(out[k - 1]) + 1)
    return np.unique(out)


def _prepare(
    ls: LogSet, run: LogRun, cutoff_hz: float, resolution: float, points: int
) -> _Prepared:
    n = run.n
    stride = max(1, n // max(points, 1))
    if ls.closed_loop:
        u_law = _controller_output(ls, run)
        ext = run.input_raw - u_law
        ext[0] = 0.0
        limit = ls.controller.output_limit if ls.controller is not None else None
        if limit is not None:
            # where the logged output sits at its limit the clip, not an excitation, explains it
            ext[np.abs(run.input_raw) >= 0.999 * limit] = 0.0
        v_start = _start_speed(run, cutoff_hz)
        if abs(v_start) < resolution:
            v_start = 0.0
        lp = _loop(ls)
        assert lp is not None
        # the first output: the kernel's controller reads the speed estimate there as the start
        # speed (it has no earlier sample), the real one read its own history; the excitation
        # there is what makes the two agree (was 0: the first output ignored)
        ext[0] = (
            0.0
            if limit is not None and abs(run.input_raw[0]) >= 0.999 * limit
            else float(run.input_raw[0] - u_law[0] + lp.kd_or_kv * v_start)
        )
        return _Prepared(
            run,
            np.zeros(1, dtype=np.int64),
            run.position[:1].copy(),
            np.array([v_start]),
            ext,
            run.force.copy(),
            stride,
        )
    step = max(1, round(HORIZON_S / run.dt_s))
    starts = np.arange(0, n, step, dtype=np.int64)
    if starts.size > 1 and n - starts[-1] < step // 4:
        starts = starts[:-1]
    starts = _away_from_jumps(run.force, starts, max(2, round(1.0 / (cutoff_hz * run.dt_s))))
    v = _speed(run, cutoff_hz)
    v0 = v[starts].copy()
    if starts.size and starts[0] == 0:
        v0[0] = _start_speed(run, cutoff_hz)  # the run's edge: no filter padding there
    v0[np.abs(v0) < resolution] = 0.0
    return _Prepared(
        run, starts, run.position[starts].copy(), v0, None, run.position.copy(), stride
    )


class _Evaluator:
    """Simulates a model on prepared runs and measures the gap metric."""

    def __init__(self, ls: LogSet, loop: LoopParams | None, cutoff_hz: float = 0.0) -> None:
        self.ls = ls
        self.loop = loop
        self.sensor_on_motor = ls.position_side == "motor"
        self.calls = 0
        # closed loop: the force error is low-passed (zero phase) at the IDIM band: above it the
        # controller output is the encoder's quantisation seen through the speed estimate
        self._ba: tuple[FloatArray, FloatArray] | None = None
        if loop is not None and cutoff_hz > 0.0:
            from scipy.signal import butter

            nyq = 0.5 / ls.runs[0].dt_s
            b, a = butter(4, min(cutoff_hz / nyq, 0.95))
            self._ba = (np.asarray(b, dtype=np.float64), np.asarray(a, dtype=np.float64))

    def error(self, p: PlantParams, pr: _Prepared) -> FloatArray:
        """The metric's error signal on one run (simulated − measured target)."""
        e = self.predict(p, pr) - pr.target
        if self._ba is not None and e.size > 30:
            from scipy.signal import filtfilt

            e = np.asarray(filtfilt(self._ba[0], self._ba[1], e), dtype=np.float64)
        return e

    def predict(self, p: PlantParams, pr: _Prepared) -> FloatArray:
        self.calls += 1
        run = pr.run
        if self.loop is not None:
            assert run.reference is not None
            sim = simulate_plant(
                p,
                run.dt_s,
                reference=run.reference,
                excitation=pr.excitation,
                loop=self.loop,
                q0=float(pr.q0s[0]),
                v0=float(pr.v0s[0]),
                sensor_on_motor=self.sensor_on_motor,
            )
            return sim.force_cmd
        return simulate_windows(
            p,
            run.dt_s,
            run.force,
            pr.starts,
            pr.q0s,
            pr.v0s,
            sensor_on_motor=self.sensor_on_motor,
            linear_input=self.ls.linear_for(run),
        )

    def errors(self, p: PlantParams, preps: tuple[_Prepared, ...]) -> list[FloatArray]:
        return [self.error(p, pr) for pr in preps]

    def gaps(self, p: PlantParams, preps: tuple[_Prepared, ...]) -> list[float]:
        return [float(np.sqrt(np.mean(e**2))) for e in self.errors(p, preps)]

    def gap(self, p: PlantParams, preps: tuple[_Prepared, ...]) -> float:
        g = self.gaps(p, preps)
        return float(math.sqrt(np.mean(np.square(g))))

    def residual(self, p: PlantParams, preps: tuple[_Prepared, ...]) -> FloatArray:
        errs = self.errors(p, preps)
        parts = [
            e[:: pr.stride] / math.sqrt(e[:: pr.stride].size * len(preps))
            for e, pr in zip(errs, preps, strict=True)
        ]
        return np.nan_to_num(np.concatenate(parts), nan=1e9, posinf=1e9, neginf=-1e9)


# --------------------------------------------------------------------------- parameterisation


@dataclass(frozen=True)
class _Space:
    """z ↔ PlantParams for the nominal part (+ one effect)."""

    base: PlantParams
    scales: Scales
    stiction_min: float
    effect: Effect | None = None

    def k_nom(self) -> int:
        return len(_NOMINAL)

    def bounds(self) -> tuple[FloatArray, FloatArray]:
        s = self.scales
        lo = [math.log(0.05), 0.0, 0.0, 0.0, 0.0, self.stiction_min / s.force]
        hi = [math.log(20.0), 50.0, 50.0, 1e3, 1e3, max(60.0, 2.0 * self.stiction_min / s.force)]
        if self.effect is not None:
            lo += list(self.effect.lower(s))
            hi += list(self.effect.upper(s))
        return np.array(lo), np.array(hi)

    def z_of(self, p: PlantParams) -> FloatArray:
        s = self.scales
        return np.array(
            [
                math.log(p.mass / s.mass),
                p.coulomb_pos / s.force,
                p.coulomb_neg / s.force,
                p.viscous_pos / s.viscous,
                p.viscous_neg / s.viscous,
                max(p.stiction, self.stiction_min) / s.force,
            ]
        )

    def params(self, z: FloatArray) -> PlantParams:
        s = self.scales
        effects: dict[str, dict[str, float]] = {}
        mass = s.mass * math.exp(float(z[0]))
        if self.effect is not None:
            # the effect sees the model's own mass (two bodies split it)
            here = dataclasses.replace(s, mass=mass)
            effects[self.effect.name] = self.effect.to_si(z[len(_NOMINAL) :], here)
        return self.base.replace(
            mass=mass,
            coulomb_pos=float(z[1]) * s.force,
            coulomb_neg=float(z[2]) * s.force,
            viscous_pos=float(z[3]) * s.viscous,
            viscous_neg=float(z[4]) * s.viscous,
            stiction=float(z[5]) * s.force,
            effects=effects,
        )

    def clip(self, z: FloatArray) -> FloatArray:
        lo, hi = self.bounds()
        span = hi - lo
        return np.clip(z, lo + 1e-6 * span, hi - 1e-6 * span)

    def on_bound(self, z: FloatArray) -> list[str]:
        lo, hi = self.bounds()
        names = (
            list(_NOMINAL) + [f"{self.effect.name}[{k}]" for k in range(len(z) - len(_NOMINAL))]
            if self.effect
            else list(_NOMINAL)
        )
        out = []
        for k, (x, a, b) in enumerate(zip(z, lo, hi, strict=True)):
            tol = 1e-4 * (b - a)
            if names[k] == "stiction" and self.stiction_min > 0 and abs(x - a) <= tol:
                out.append("stiction (at the break-away bound of the runs that never moved)")
            elif names[k] in (
                "coulomb_pos",
                "coulomb_neg",
                "viscous_pos",
                "viscous_neg",
                "stiction",
            ):
                if abs(x - a) <= tol and a == 0.0:
                    out.append(f"{names[k]} (at 0)")
                elif abs(x - b) <= tol:
                    out.append(f"{names[k]} (upper bound)")
            elif abs(x - a) <= tol or abs(x - b) <= tol:
                out.append(names[k])
        return out


def _fit(
    ev: _Evaluator, space: _Space, z0: FloatArray, preps: tuple[_Prepared, ...], max_nfev: int
) -> FloatArray:
    lo, hi = space.bounds()

    def fun(z: FloatArray) -> FloatArray:
        return ev.residual(space.params(z), preps)

    sol = least_squares(
        fun,
        space.clip(z0),
        bounds=(lo, hi),
        method="trf",
        diff_step=1e-3,
        max_nfev=max_nfev,
        xtol=1e-8,
        ftol=1e-8,
    )
    return np.asarray(sol.x, dtype=np.float64)
