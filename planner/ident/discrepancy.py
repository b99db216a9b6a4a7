"""Model-discrepancy workflow: fit the nominal joint model, find where it disagrees with the
logs, name the missing effect, add it, refit, and show the held-out gap shrink.

1. Split the runs: every third run (ordered by length, then peak voltage, then sign) is held out;
   the rest are fitted. The order depends only on what the runs contain, never on file names.
2. Nominal fit: the seed's model (6.31 with 7.11: I_eq, asymmetric Coulomb and viscous friction,
   stiction, constant TR·G where the joint carries gravity), started from the chapter-7 table and
   refined by scipy least squares on the simulated motor angle of the fitted runs.
3. Diagnosis: residuals of the nominal simulation (velocity, smoothed like the data) by regime —
   low speed and reversals, steady speed, transients after voltage steps — and the inverse-dynamics
   torque residual against motor angle (periodogram over whole cycles per revolution), against
   joint angle (one sine), and against speed (low-speed excess). These rank the candidates and
   give their starting points.
4. Each candidate of :mod:`planner.ident.effects` is added and everything is refitted (least
   squares from the best of a few starts). Its score is ln(gap/gap_nominal) + 0.05 per added
   parameter on the held-out runs; the best candidate is named only if its score is below 0 and
   it removes at least a quarter of the held-out gap, otherwise the answer is ``none``.

Gap metric: RMS motor-angle error (rad, motor side) of the simulation restarted from the
measured angle and smoothed speed every 0.5 s (hidden states — current, load minus motor — carry
over from the previous window), over the held-out runs, each run weighted equally. Restarts keep
one early stick-slip stop from dominating a whole run; window starts avoid voltage jumps.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares
from scipy.signal import savgol_filter

from planner.errors import DatasetError, InputError
from planner.ident.chapter7 import Chapter7Result, identify_chapter7
from planner.ident.effects import CANDIDATES, Candidate, Hints
from planner.ident.logs import JointDataset, Run
from planner.sim.joint import JointParams, run_kernel_windows

__all__ = [
    "GAP_METRIC",
    "HORIZON_S",
    "CandidateResult",
    "DiscrepancyResult",
    "RegimeStat",
    "corrected_model_document",
    "diagnose_dataset",
    "simulate_run",
    "split_runs",
]

FloatArray = NDArray[np.float64]

HORIZON_S = 0.5
"""Prediction horizon, s: simulations restart from the measured state this often."""
GAP_METRIC = (
    "held-out RMS motor-angle error, rad at the motor shaft, of the simulation restarted from "
    f"the measured angle and smoothed speed every {HORIZON_S} s; each held-out run weighted "
    "equally"
)
_PENALTY_PER_PARAM = 0.05
_RESIDUAL_POINTS = 3000
_MIN_GAIN = 0.75  # a named effect must leave at most 75 % of the nominal held-out gap
_NOMINAL_NAMES = (
    "inertia_kg_m2",
    "coulomb_pos_Nm",
    "coulomb_neg_Nm",
    "viscous_pos_Nm_s_per_rad",
    "viscous_neg_Nm_s_per_rad",
    "stiction_Nm",
    "gravity_torque_Nm",
)


@dataclass(frozen=True)
class RegimeStat:
    """How much of the nominal model's velocity residual falls in one regime.

    Attributes:
        regime: ``low_speed_reversal``, ``steady_speed`` or ``transient_after_step``.
        share_of_samples: fraction of all samples in the regime.
        share_of_residual: fraction of the squared velocity residual in the regime.
        rms_velocity_residual_rad_per_s: RMS velocity residual in the regime, rad/s.
    """

    regime: str
    share_of_samples: float
    share_of_residual: float
    rms_velocity_residual_rad_per_s: float


@dataclass(frozen=True)
class CandidateResult:
    """One candidate's refit, judged on the held-out runs.

    Attributes:
        name: effect name.
        n_params: parameters it adds.
        held_out_gap: the gap metric on the held-out runs, rad.
        fit_gap: the same metric on the fitted runs, rad.
        score: ln(held_out_gap / nominal held_out_gap) + 0.05·n_params (lower is better).
        diagnosis_rank: its place in the diagnosis ranking (1 = most suspected).
        parameters: the effect's fitted SI parameters.
        params: the whole refitted joint model.
    """

    name: str
    n_params: int
    held_out_gap: float
    fit_gap: float
    score: float
    diagnosis_rank: int
    parameters: dict[str, float]
    params: JointParams


@dataclass(frozen=True)
class DiscrepancyResult:
    """The workflow's answer for one data set (see the module docstring).

    Attributes:
        dataset: the data-set folder.
        joint: the joint tested.
        missing_effect: the named effect, or ``none``.
        gap_metric: what the gaps measure.
        gap_before, gap_after: held-out gap of the nominal and of the corrected model, rad.
        nominal: the fitted nominal model.
        corrected: the corrected model (the nominal one when the answer is ``none``).
        candidates: every candidate's result, best score first.
        ranking: candidate names as the diagnosis ranked them, most suspected first.
        indicators: the diagnosis figures behind the ranking.
        regimes: the nominal residual by regime.
        fit_runs, held_out_runs: which runs were fitted and which held out.
        chapter7: the chapter-7 table that started the fit (None if it could not be made).
        elapsed_s: wall time of the diagnosis, s.
    """

    dataset: str
    joint: str
    missing_effect: str
    gap_metric: str
    gap_before: float
    gap_after: float
    nominal: JointParams
    corrected: JointParams
    candidates: tuple[CandidateResult, ...]
    ranking: tuple[str, ...]
    indicators: dict[str, float]
    regimes: tuple[RegimeStat, ...]
    fit_runs: tuple[str, ...]
    held_out_runs: tuple[str, ...]
    chapter7: Chapter7Result | None
    elapsed_s: float
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def parameters(self) -> dict[str, Any]:
        """Fitted parameters of the corrected model: nominal (SI) and the effect's."""
        p = self.corrected
        out: dict[str, Any] = {k: getattr(p, k) for k in _NOMINAL_NAMES}
        out["effect"] = {k: dict(v) for k, v in p.effects.items()}
        return out

    def to_json(self) -> dict[str, Any]:
        """The ``planner discrepancy --json`` document."""
        nominal = {k: getattr(self.nominal, k) for k in _NOMINAL_NAMES}
        return {
            "dataset": self.dataset,
            "joint": self.joint,
            "missing_effect": self.missing_effect,
            "gap_metric": self.gap_metric,
            "gap_before": self.gap_before,
            "gap_after": self.gap_after,
            "gap_ratio": self.gap_after / self.gap_before if self.gap_before > 0 else None,
            "parameters": self.parameters,
            "nominal_parameters": nominal,
            "candidates": [
                {
                    "name": c.name,
                    "n_params": c.n_params,
                    "held_out_gap": c.held_out_gap,
                    "fit_gap": c.fit_gap,
                    "score": c.score,
                    "diagnosis_rank": c.diagnosis_rank,
                    "parameters": c.parameters,
                }
                for c in self.candidates
            ],
            "diagnosis": {
                "ranking": list(self.ranking),
                "indicators": self.indicators,
                "regimes": [vars(r) for r in self.regimes],
            },
            "fit_runs": list(self.fit_runs),
            "held_out_runs": list(self.held_out_runs),
            "chapter7": None if self.chapter7 is None else self.chapter7.to_json(),
            "selection": (
                f"score = ln(held-out gap / nominal gap) + {_PENALTY_PER_PARAM} per added "
                f"parameter; an effect is named if its score < 0 and its gap ≤ {_MIN_GAIN} × "
                "the nominal gap"
            ),
            "elapsed_s": self.elapsed_s,
            "notes": list(self.notes),
        }


# --------------------------------------------------------------------------- simulation


@dataclass(frozen=True)
class _Prepared:
    """A run cut into prediction windows, with the measured state at each window start."""

    run: Run
    starts: NDArray[np.int64]
    speed0_rad_per_s: FloatArray


def _prepare(run: Run, quantum_rad: float, horizon_s: float = HORIZON_S) -> _Prepared:
    n = run.time_s.size
    step = max(1, round(horizon_s / run.dt_s))
    starts = np.arange(0, n, step, dtype=np.int64)
    if starts.size > 1 and n - starts[-1] < step // 4:
        starts = starts[:-1]  # fold a short tail into the last window
    # A start next to a voltage jump gets a smeared speed estimate: move it before the jump.
    guard = round(0.03 / run.dt_s)
    jumps = _step_times(run.voltage_V, float(np.max(np.abs(run.voltage_V))))
    for k in range(1, starts.size):
        near = jumps[np.abs(jumps - starts[k]) <= guard]
        if near.size:
            starts[k] = max(int(near.min()) - guard, int(starts[k - 1]) + guard)
    speed, _ = _smooth(run.motor_angle_rad, run.dt_s)
    w0 = speed[starts].copy()
    still = np.abs(w0) < 2.0 * quantum_rad / (_window(run.dt_s, 0.031) * run.dt_s)
    w0[still] = 0.0  # at rest: start stuck, as the joint is
    w0[0] = 0.0  # every run starts at rest
    return _Prepared(run, starts, w0)


def _initial_states(p: JointParams, prep: _Prepared) -> FloatArray:
    """Measured motor state at each window start; row 0 (the run's start, at rest) is complete:
    no current, load centred in any backlash. Later rows' hidden states come from the
    simulation (see :func:`planner.sim.joint.run_kernel_windows`)."""
    a = prep.run.motor_angle_rad[prep.starts]
    w = prep.speed0_rad_per_s
    zeros = np.zeros_like(a)
    return np.column_stack([a, w, zeros, a, w])


def simulate_run(params: JointParams, run: Run, quantum_rad: float | None = None) -> FloatArray:
    """Simulated motor angle of ``run``, restarted from the measured state every
    :data:`HORIZON_S` seconds (the prediction the gap metric scores), shape (n,), rad."""
    q = quantum_rad if quantum_rad is not None else 2.0 * math.pi / params.encoder_counts_per_rev
    prep = _prepare(run, q)
    return _simulate(params, params.pack(), prep)


def _simulate(params: JointParams, packed: FloatArray, prep: _Prepared) -> FloatArray:
    run = prep.run
    n_sub = params.substeps_for(run.dt_s)
    x0s = _initial_states(params, prep)
    return run_kernel_windows(packed, run.voltage_V, run.dt_s, n_sub, prep.starts, x0s)[:, 0]


def _run_errors(params: JointParams, preps: tuple[_Prepared, ...]) -> list[FloatArray]:
    packed = params.pack()
    return [_simulate(params, packed, pr) - pr.run.motor_angle_rad for pr in preps]


def _gap(params: JointParams, preps: tuple[_Prepared, ...]) -> float:
    errs = _run_errors(params, preps)
    return float(math.sqrt(np.mean([np.mean(e**2) for e in errs])))


def split_runs(runs: tuple[Run, ...]) -> tuple[tuple[Run, ...], tuple[Run, ...]]:
    """(fitted, held out): every third run held out, ordered by content, never by name.

    Raises:
        DatasetError: fewer than three runs.
    """
    if len(runs) < 3:
        raise DatasetError(
            "dataset.yaml", f"only {len(runs)} runs; the workflow needs at least 3 (fit + held out)"
        )

    def key(r: Run) -> tuple[int, float, float]:
        peak = float(np.max(np.abs(r.voltage_V)))
        return (r.time_s.size, round(peak, 2), float(np.sign(np.mean(r.voltage_V))))

    ordered = sorted(runs, key=key)
    held = tuple(r for k, r in enumerate(ordered) if k % 3 == 1)
    fit = tuple(r for k, r in enumerate(ordered) if k % 3 != 1)
    return fit, held


# --------------------------------------------------------------------------- fitting


@dataclass(frozen=True)
class _Scales:
    friction_Nm: float
    viscous: float
    inertia_kg_m2: float


class _Fitter:
    """Least squares of the open-loop motor angle over the fitted runs."""

    def __init__(
        self, base: JointParams, runs: tuple[_Prepared, ...], fit_gravity: bool, scales: _Scales
    ) -> None:
        self.base = base
        self.runs = runs
        self.fit_gravity = fit_gravity
        self.s = scales
        # The residual is smooth at the sample rate: a few thousand points carry it, and the
        # least-squares linear algebra scales with their number.
        total = sum(r.run.time_s.size for r in runs)
        self.stride = max(1, total // _RESIDUAL_POINTS)
        self.weights = [
            1.0 / math.sqrt(r.run.time_s[:: self.stride].size * len(runs)) for r in runs
        ]
        self.evaluations = 0

    def z_of(self, p: JointParams) -> FloatArray:
        z = [
            math.log(p.inertia_kg_m2 / self.s.inertia_kg_m2),
            p.coulomb_pos_Nm / self.s.friction_Nm,
            -p.coulomb_neg_Nm / self.s.friction_Nm,
            p.viscous_pos_Nm_s_per_rad / self.s.viscous,
            p.viscous_neg_Nm_s_per_rad / self.s.viscous,
            p.stiction_Nm / self.s.friction_Nm,
        ]
        if self.fit_gravity:
            z.append(p.gravity_torque_Nm / self.s.friction_Nm)
        return np.array(z)

    def bounds(self) -> tuple[list[float], list[float]]:
        lo = [math.log(0.05), 0.0, 0.0, 0.0, 0.0, 0.0]
        hi = [math.log(20.0), 20.0, 20.0, 1e4, 1e4, 20.0]
        if self.fit_gravity:
            lo.append(-50.0)
            hi.append(50.0)
        return lo, hi

    def params_of(
        self, z: FloatArray, cand: Candidate | None, hints: Hints | None, period: int
    ) -> JointParams:
        s = self.s
        k = 7 if self.fit_gravity else 6
        effects: dict[str, dict[str, float]] = {}
        if cand is not None and hints is not None:
            effects[cand.name] = cand.to_si(z[k:], hints, period)
        stiction = float(z[5]) * s.friction_Nm
        if "stribeck" in effects:
            # Stribeck friction starts at its break-away level: that is the stiction
            stiction = 0.5 * float(z[1] + z[2]) * s.friction_Nm + effects["stribeck"]["excess_Nm"]
        return self.base.replace(
            inertia_kg_m2=s.inertia_kg_m2 * math.exp(float(z[0])),
            coulomb_pos_Nm=float(z[1]) * s.friction_Nm,
            coulomb_neg_Nm=-float(z[2]) * s.friction_Nm,
            viscous_pos_Nm_s_per_rad=float(z[3]) * s.viscous,
            viscous_neg_Nm_s_per_rad=float(z[4]) * s.viscous,
            stiction_Nm=stiction,
            gravity_torque_Nm=float(z[6]) * s.friction_Nm
            if self.fit_gravity
            else self.base.gravity_torque_Nm,
            effects=effects,
        )

    def residual(self, p: JointParams) -> FloatArray:
        self.evaluations += 1
        errs = _run_errors(p, self.runs)
        r = np.concatenate([w * e[:: self.stride] for w, e in zip(self.weights, errs, strict=True)])
        return np.nan_to_num(r, nan=1e6, posinf=1e6, neginf=-1e6)

    def fit_effect(
        self,
        z_nom: FloatArray,
        z_eff0: FloatArray,
        cand: Candidate,
        hints: Hints,
        period: int,
        max_nfev: int,
    ) -> FloatArray:
        lo, hi = np.array(cand.lower), np.array(cand.upper)
        z0 = np.clip(z_eff0, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))

        def fun(z: FloatArray) -> FloatArray:
            return self.residual(self.params_of(np.concatenate([z_nom, z]), cand, hints, period))

        sol = least_squares(
            fun, z0, bounds=(lo, hi), method="trf", diff_step=1e-2, max_nfev=max_nfev
        )
        return np.asarray(sol.x)

    def fit(
        self,
        z0: FloatArray,
        cand: Candidate | None,
        hints: Hints | None,
        period: int,
        max_nfev: int,
    ) -> tuple[FloatArray, float]:
        lo, hi = self.bounds()
        if cand is not None:
            lo = lo + list(cand.lower)
            hi = hi + list(cand.upper)
        lo_a, hi_a = np.array(lo), np.array(hi)
        z0 = np.clip(z0, lo_a + 1e-9 * (hi_a - lo_a), hi_a - 1e-9 * (hi_a - lo_a))

        def fun(z: FloatArray) -> FloatArray:
            return self.residual(self.params_of(z, cand, hints, period))

        sol = least_squares(
            fun,
            z0,
            bounds=(lo_a, hi_a),
            method="trf",
            diff_step=1e-3,
            x_scale=1.0,
            max_nfev=max_nfev,
            xtol=1e-6,
            ftol=1e-6,
        )
        return np.asarray(sol.x), float(math.sqrt(2.0 * sol.cost))


# --------------------------------------------------------------------------- diagnosis


def _window(dt: float, seconds: float) -> int:
    n = max(5, round(seconds / dt))
    return n if n % 2 else n + 1


def _smooth(angle: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    """(speed rad/s, acceleration rad/s²) of an angle series by Savitzky–Golay, 31 ms window."""
    w = _window(dt, 0.031)
    if angle.size <= w:
        w = angle.size - 1 if angle.size % 2 == 0 else angle.size
    vel = savgol_filter(angle, w, 2, deriv=1, delta=dt)
    acc = savgol_filter(angle, _window(dt, 0.061) if angle.size > 61 else w, 2, deriv=2, delta=dt)
    return np.asarray(vel), np.asarray(acc)


def _step_times(v: FloatArray, peak: float) -> NDArray[np.int64]:
    """Indices where the voltage jumps by more than 10 % of the data set's peak."""
    jump = np.abs(np.diff(v)) > 0.1 * peak
    return (np.flatnonzero(jump) + 1).astype(np.int64)


def _diagnose(
    ds: JointDataset, runs: tuple[Run, ...], nominal: JointParams
) -> tuple[tuple[RegimeStat, ...], dict[str, float], Hints, tuple[str, ...]]:
    peak_v = max(float(np.max(np.abs(r.voltage_V))) for r in runs)
    km_ra = nominal.Km_Nm_per_A / nominal.Ra_ohm
    fric = 0.5 * (nominal.coulomb_pos_Nm - nominal.coulomb_neg_Nm)
    fric = max(fric, 1e-6)
    res_v, masks_low, masks_tr, taus, thetas, omegas = [], [], [], [], [], []
    osc_segments = []
    for run in runs:
        dt = run.dt_s
        sim = simulate_run(nominal, run, ds.angle_quantum_rad)
        w_meas, a_meas = _smooth(run.motor_angle_rad, dt)
        w_sim, _ = _smooth(sim, dt)
        e = w_meas - w_sim
        ref = max(float(np.percentile(np.abs(w_meas), 95)), 1e-6)
        sign = np.sign(np.where(np.abs(w_meas) > 0.02 * ref, w_meas, 0.0))
        low = np.abs(w_meas) < 0.1 * ref
        flips = np.flatnonzero(np.diff(sign) != 0)
        near = round(0.05 / dt)
        for f in flips:
            low[max(0, f - near) : f + near] = True
        trans = np.zeros(run.time_s.size, dtype=bool)
        span = round(0.15 / dt)
        for k in _step_times(run.voltage_V, peak_v):
            trans[k : k + span] = True
            seg = e[k : k + round(0.3 / dt)]
            if seg.size > 32:
                osc_segments.append(seg - np.mean(seg))
        trans &= ~low
        res_v.append(e)
        masks_low.append(low)
        masks_tr.append(trans)
        moving = (np.abs(w_meas) > 0.1 * ref) & ~trans & ~low
        visc = np.where(
            w_meas > 0, nominal.viscous_pos_Nm_s_per_rad, nominal.viscous_neg_Nm_s_per_rad
        )
        coul = np.where(w_meas > 0, nominal.coulomb_pos_Nm, nominal.coulomb_neg_Nm)
        tau = (
            km_ra * (run.voltage_V - nominal.Kb_V_s_per_rad * w_meas)
            - nominal.inertia_kg_m2 * a_meas
            - nominal.gravity_torque_Nm
            - coul
            - visc * w_meas
        )
        taus.append(tau[moving])
        thetas.append(run.motor_angle_rad[moving])
        omegas.append(w_meas[moving])
    e_all = np.concatenate(res_v)
    low_all = np.concatenate(masks_low)
    tr_all = np.concatenate(masks_tr)
    steady_all = ~low_all & ~tr_all
    total = float(np.sum(e_all**2)) or 1e-30
    regimes = []
    for name, m in (
        ("low_speed_reversal", low_all),
        ("steady_speed", steady_all),
        ("transient_after_step", tr_all),
    ):
        regimes.append(
            RegimeStat(
                regime=name,
                share_of_samples=float(m.mean()),
                share_of_residual=float(np.sum(e_all[m] ** 2) / total),
                rms_velocity_residual_rad_per_s=float(np.sqrt(np.mean(e_all[m] ** 2)))
                if m.any()
                else 0.0,
            )
        )
    tau_all = np.concatenate(taus)
    th_all = np.concatenate(thetas)
    om_all = np.concatenate(omegas)
    ind: dict[str, float] = {}
    # torque residual against motor angle: whole cycles per revolution
    n_max = int(min(64, ds.encoder_counts_per_rev // 8))
    amps, abs_ = [], []
    if tau_all.size > 50:
        for n in range(1, n_max + 1):
            basis = np.column_stack([np.sin(n * th_all), np.cos(n * th_all), np.ones_like(th_all)])
            coef = np.linalg.lstsq(basis, tau_all, rcond=None)[0]
            amps.append(math.hypot(coef[0], coef[1]))
            abs_.append((float(coef[0]), float(coef[1])))
    if amps:
        order = np.argsort(amps)[::-1]
        best = int(order[0])
        ind["ripple_amplitude_rel"] = amps[best] / fric
        ind["ripple_cycles_per_rev"] = float(best + 1)
        ind["ripple_peak_over_median"] = amps[best] / max(float(np.median(amps)), 1e-12)
        top = [int(k) for k in order[:3]]
        periods = tuple(k + 1 for k in top)
        ripple_ab = tuple(abs_[k] for k in top)
    else:
        periods, ripple_ab = (2,), ((0.0, 0.0),)
    # against joint angle
    ratio = nominal.motor_rad_per_joint_unit
    grav_ab = (0.0, 0.0)
    if tau_all.size > 50:
        q = th_all / ratio
        basis = np.column_stack([np.sin(q), np.cos(q), np.ones_like(q)])
        coef = np.linalg.lstsq(basis, tau_all, rcond=None)[0]
        explained = basis[:, :2] @ coef[:2]
        ind["joint_angle_amplitude_rel"] = math.hypot(coef[0], coef[1]) / fric
        ind["joint_angle_torque_rms_rel"] = float(np.sqrt(np.mean(explained**2))) / fric
        ind["joint_angle_span_rad"] = float(np.ptp(q))
        grav_ab = (float(coef[0]), float(coef[1]))
        # against speed: friction excess at low speed over high speed
        speed = np.abs(om_all)
        lo_m = speed < np.percentile(speed, 20)
        hi_m = speed > np.percentile(speed, 60)
        opp = tau_all * np.sign(om_all)
        ind["low_speed_excess_rel"] = float(np.mean(opp[lo_m]) - np.mean(opp[hi_m])) / fric
    osc_hz: float | None = None
    if osc_segments:
        n_fft = 1024
        dt = runs[0].dt_s
        spec = np.zeros(n_fft // 2 + 1)
        for seg in osc_segments:
            spec += np.abs(np.fft.rfft(seg * np.hanning(seg.size), n_fft)) ** 2
        freqs = np.fft.rfftfreq(n_fft, dt)
        band = (freqs > 2.0) & (freqs < min(200.0, 0.4 / dt))
        if band.any():
            k = int(np.argmax(np.where(band, spec, 0.0)))
            osc_hz = float(freqs[k])
            ind["transient_oscillation_hz"] = osc_hz
            ind["transient_oscillation_peak_over_median"] = float(
                spec[k] / max(float(np.median(spec[band])), 1e-30)
            )
    shares = {r.regime: r.share_of_residual / max(r.share_of_samples, 1e-9) for r in regimes}
    ind.update({f"residual_density_{k}": v for k, v in shares.items()})
    hints = Hints(
        friction_Nm=fric,
        inertia_kg_m2=nominal.inertia_kg_m2,
        motor_inertia_kg_m2=nominal.motor_inertia_kg_m2,
        Ra_ohm=nominal.Ra_ohm,
        ripple_cycles_per_rev=periods,
        ripple_ab_Nm=ripple_ab,
        gravity_ab_Nm=grav_ab,
        oscillation_hz=osc_hz,
    )
    suspicion = {
        "stribeck": max(ind.get("low_speed_excess_rel", 0.0), 0.0)
        + 0.1 * shares["low_speed_reversal"],
        "position_ripple": ind.get("ripple_amplitude_rel", 0.0)
        * min(ind.get("ripple_peak_over_median", 0.0) / 5.0, 1.0),
        "gravity": ind.get("joint_angle_torque_rms_rel", 0.0),
        "backlash": 0.1 * shares["low_speed_reversal"],
        "armature_inductance": 0.1 * shares["transient_after_step"],
        "joint_compliance": 0.1
        * shares["transient_after_step"]
        * min(ind.get("transient_oscillation_peak_over_median", 0.0) / 10.0, 1.0),
    }
    ranking = tuple(sorted(suspicion, key=lambda k: -suspicion[k]))
    return tuple(regimes), ind, hints, ranking


# --------------------------------------------------------------------------- workflow


def _base_params(ds: JointDataset, model: JointParams | None) -> JointParams:
    m = ds.motor
    jm = m.J_rotor_kg_m2
    if model is None:
        ratio = ds.motor_rad_per_joint_unit or 100.0
        return JointParams(
            Km_Nm_per_A=m.Km_Nm_per_A,
            Kb_V_s_per_rad=m.Kb_V_s_per_rad,
            Ra_ohm=m.Ra_ohm,
            inertia_kg_m2=(jm or 1e-4) * 5.0,
            coulomb_pos_Nm=0.1,
            coulomb_neg_Nm=-0.1,
            viscous_pos_Nm_s_per_rad=0.0,
            viscous_neg_Nm_s_per_rad=0.0,
            stiction_Nm=0.1,
            rotor_inertia_kg_m2=jm,
            motor_rad_per_joint_unit=ratio,
            encoder_counts_per_rev=ds.encoder_counts_per_rev,
        )
    return model.replace(
        Km_Nm_per_A=m.Km_Nm_per_A,
        Kb_V_s_per_rad=m.Kb_V_s_per_rad,
        Ra_ohm=m.Ra_ohm,
        rotor_inertia_kg_m2=jm if jm is not None else model.rotor_inertia_kg_m2,
        motor_rad_per_joint_unit=ds.motor_rad_per_joint_unit or model.motor_rad_per_joint_unit,
        encoder_counts_per_rev=ds.encoder_counts_per_rev,
        effects={},
    )


def _start_from_chapter7(base: JointParams, ch7: Chapter7Result) -> JointParams:
    inertia = ch7.inertia_kg_m2 if math.isfinite(ch7.inertia_kg_m2) else base.inertia_kg_m2
    grav = ch7.gravity_torque_Nm
    return base.replace(
        inertia_kg_m2=max(inertia, 1e-7),
        coulomb_pos_Nm=max(ch7.coulomb_pos_Nm, 0.0),
        coulomb_neg_Nm=min(ch7.coulomb_neg_Nm, 0.0),
        viscous_pos_Nm_s_per_rad=max(ch7.viscous_pos_Nm_s_per_rad, 0.0),
        viscous_neg_Nm_s_per_rad=max(ch7.viscous_neg_Nm_s_per_rad, 0.0),
        stiction_Nm=max(ch7.stiction_Nm, 0.0),
        gravity_torque_Nm=grav if grav is not None else 0.0,
    )


def diagnose_dataset(
    ds: JointDataset,
    model: JointParams | None = None,
    *,
    candidates: tuple[str, ...] | None = None,
    max_nfev: int = 12,
) -> DiscrepancyResult:
    """Run the whole workflow on a data set.

    Args:
        ds: the data set.
        model: the nominal joint model to start from (e.g. ``JointParams.from_arm``); its motor
            constants are replaced by the data set's. None: start from the chapter-7 table alone.
        candidates: effect names to try (default: all of them).
        max_nfev: least-squares iterations per fit (each costs one simulation per parameter).

    Raises:
        DatasetError: too few runs, or neither the chapter-7 table nor a model to start from.
        InputError: an unknown candidate name.
    """
    t0 = time.perf_counter()
    names = tuple(CANDIDATES) if candidates is None else candidates
    for n in names:
        if n not in CANDIDATES:
            raise InputError(f"unknown candidate {n!r}", f"known: {sorted(CANDIDATES)}")
    notes: list[str] = []
    base = _base_params(ds, model)
    ch7: Chapter7Result | None = None
    try:
        ch7 = identify_chapter7(ds)
        start = _start_from_chapter7(base, ch7)
    except DatasetError as exc:
        if model is None:
            raise
        notes.append(f"chapter-7 table not available ({exc.message}); started from the model")
        start = base
    fit_raw, held_raw = split_runs(ds.runs)
    q = ds.angle_quantum_rad
    fit_runs = tuple(_prepare(r, q) for r in fit_raw)
    held_runs = tuple(_prepare(r, q) for r in held_raw)
    fit_gravity = ds.transmission_kind == "ball_screw" or (
        ch7 is not None and ch7.gravity_torque_Nm is not None
    )
    fric0 = max(0.5 * (start.coulomb_pos_Nm - start.coulomb_neg_Nm), 1e-4)
    b_el = start.Km_Nm_per_A * start.Kb_V_s_per_rad / start.Ra_ohm
    scales = _Scales(friction_Nm=fric0, viscous=0.05 * b_el, inertia_kg_m2=start.inertia_kg_m2)
    fitter = _Fitter(start, fit_runs, fit_gravity, scales)
    z_nom, _ = fitter.fit(fitter.z_of(start), None, None, 0, max_nfev=3 * max_nfev)
    nominal = fitter.params_of(z_nom, None, None, 0)
    gap0 = _gap(nominal, held_runs)
    regimes, indicators, hints, ranking = _diagnose(ds, ds.runs, nominal)
    results: list[CandidateResult] = []
    for name in names:
        cand = CANDIDATES[name]
        best: tuple[float, FloatArray, int] | None = None
        for z_eff, period in cand.starts(hints):
            z = np.concatenate([z_nom, z_eff])
            p = fitter.params_of(z, cand, hints, period)
            cost = float(np.sum(fitter.residual(p) ** 2))
            if best is None or cost < best[0]:
                best = (cost, z, period)
        if best is None:  # pragma: no cover - every candidate has starts
            continue
        # the effect alone first (cheap: few parameters), then everything together; stick-slip
        # makes the cost rough, so keep whichever stage fits the *fitted* runs best
        period = best[2]
        z_eff = fitter.fit_effect(z_nom, best[1][z_nom.size :], cand, hints, period, max_nfev)
        z_one = np.concatenate([z_nom, z_eff])
        z_all, _ = fitter.fit(z_one, cand, hints, period, max_nfev=max_nfev)
        stages = [best[1], z_one, z_all]
        costs = [
            float(np.sum(fitter.residual(fitter.params_of(z, cand, hints, period)) ** 2))
            for z in stages
        ]
        z_fit = stages[int(np.argmin(costs))]
        p_fit = fitter.params_of(z_fit, cand, hints, period)
        gap_c = _gap(p_fit, held_runs)
        score = math.log(max(gap_c, 1e-12) / max(gap0, 1e-12)) + _PENALTY_PER_PARAM * cand.n_params
        results.append(
            CandidateResult(
                name=name,
                n_params=cand.n_params,
                held_out_gap=gap_c,
                fit_gap=_gap(p_fit, fit_runs),
                score=score,
                diagnosis_rank=ranking.index(name) + 1,
                parameters=dict(p_fit.effects[name]),
                params=p_fit,
            )
        )
    results.sort(key=lambda c: c.score)
    chosen = results[0] if results else None
    if chosen is not None and chosen.score < 0.0 and chosen.held_out_gap <= _MIN_GAIN * gap0:
        missing, corrected, gap1 = chosen.name, chosen.params, chosen.held_out_gap
    else:
        missing, corrected, gap1 = "none", nominal, gap0
    return DiscrepancyResult(
        dataset=str(ds.path),
        joint=ds.joint,
        missing_effect=missing,
        gap_metric=GAP_METRIC,
        gap_before=gap0,
        gap_after=gap1,
        nominal=nominal,
        corrected=corrected,
        candidates=tuple(results),
        ranking=ranking,
        indicators=indicators,
        regimes=regimes,
        fit_runs=tuple(r.name for r in fit_raw),
        held_out_runs=tuple(r.name for r in held_raw),
        chapter7=ch7,
        elapsed_s=time.perf_counter() - t0,
        notes=tuple(notes),
    )


# --------------------------------------------------------------------------- model file


def corrected_model_document(
    result: DiscrepancyResult, ds: JointDataset, base_arm: str | Path = "trailer_arm"
) -> dict[str, Any]:
    """An arm-model document (``extends`` + ``overrides``) with the corrected joint.

    The joint's whole entry is replaced (the loader's dotted overrides cannot add the new
    ``effects`` key): friction from the fit, the data set's motor constants, ``J_extra_kg_m2``
    set so that J_rotor + J_extra + TR²·M_ii (arm locked mid-travel) equals the fitted I_eq, and
    the found effect's parameters under ``effects``.

    Raises:
        InputError: the base arm has no joint of the data set's name.
    """
    from planner.dynamics import RigidBody
    from planner.machines import load_arm

    arm = load_arm(base_arm)
    names = [j.name for j in arm.joints]
    if ds.joint not in names:
        raise InputError(
            f"{arm.name} has no joint {ds.joint!r} to correct",
            f"its joints are {names}; pass a base arm model that has it",
        )
    joint = arm.joint(ds.joint)
    idx = names.index(ds.joint)
    src = f"fitted by planner discrepancy from {ds.path}"
    p = result.corrected
    q_rest = np.array([0.5 * (j.lower.v + j.upper.v) for j in arm.joints])
    m_ii = float(RigidBody(arm).mass_matrix(q_rest)[idx, idx])
    n = joint.motor_rad_per_joint_unit
    j_rotor = ds.motor.J_rotor_kg_m2 or joint.motor.J_rotor_kg_m2.v
    j_extra = p.inertia_kg_m2 - j_rotor - m_ii / n**2
    entry = joint.model_dump(exclude_none=True)

    def qty(value: float, source: str) -> dict[str, Any]:
        return {"value": float(value), "source": source}

    entry["friction"] = {
        k: qty(getattr(p, k), src)
        for k in (
            "coulomb_pos_Nm",
            "coulomb_neg_Nm",
            "viscous_pos_Nm_s_per_rad",
            "viscous_neg_Nm_s_per_rad",
            "stiction_Nm",
        )
    }
    ds_src = f"dataset.yaml of {ds.path}"
    entry["motor"]["Km_Nm_per_A"] = qty(ds.motor.Km_Nm_per_A, ds_src)
    entry["motor"]["Kb_V_s_per_rad"] = qty(ds.motor.Kb_V_s_per_rad, ds_src)
    entry["motor"]["Ra_ohm"] = qty(ds.motor.Ra_ohm, ds_src)
    entry["motor"]["J_rotor_kg_m2"] = qty(j_rotor, ds_src if ds.motor.J_rotor_kg_m2 else "model")
    entry["transmission"]["J_extra_kg_m2"] = qty(
        j_extra,
        f"{src}: fitted I_eq {p.inertia_kg_m2:.6g} kg·m² minus J_rotor minus TR²·M_ii "
        f"({m_ii / n**2:.6g} kg·m², arm locked mid-travel)",
    )
    if "armature_inductance" in p.effects:
        entry["motor"]["La_H"] = qty(p.effects["armature_inductance"]["inductance_H"], src)
    entry["effects"] = {
        name: {k: qty(v, src) for k, v in pars.items()} for name, pars in p.effects.items()
    }
    return {
        "extends": str(base_arm),
        "name": f"{arm.name}_{ds.joint}_corrected",
        "description": (
            f"{arm.name} with joint {ds.joint} refitted by planner discrepancy from {ds.path}: "
            f"missing effect {result.missing_effect}, held-out gap {result.gap_before:.4g} → "
            f"{result.gap_after:.4g} rad"
        ),
        "overrides": {f"joints.{ds.joint}": entry},
    }
