"""Model-discrepancy workflow: fit the nominal joint model, find where it disagrees with the
logs, name the missing effect, add it, refit, and show the held-out gap shrink.

1. Split the runs: every third run (ordered by length, then peak voltage, then sign) is held out;
   the rest are fitted. The order depends only on what the runs contain, never on file names.
2. Nominal fit: the seed's model (6.31 with 7.11: I_eq, asymmetric Coulomb and viscous friction,
   stiction, constant TR·G where the joint carries gravity), started from the chapter-7 table and
   refined by scipy least squares on the simulated motor angle of the fitted runs; then the runs
   whose RMS error under that fit is above the median run's are down-weighted to the median (a
   chaotic stick-slip run must not drive every later fit) and the fit is polished.
3. Diagnosis: residuals of the nominal simulation (velocity, smoothed like the data) by regime —
   low speed and reversals, steady speed, transients after voltage steps — and the inverse-dynamics
   torque residual against motor angle (periodogram over whole cycles per revolution), against
   joint angle (one sine), and against speed (low-speed excess). These rank the candidates and
   give their starting points. A linear screen of the *angle* residual (the linearised joint's
   response to sin/cos of n·θ for every whole n, and to sin/cos of the joint angle) gives the
   ripple periods and the slope load's (a, b) where inverse dynamics cannot see them (the ripple
   shows mostly at low speed); the best few periods are scored by simulation.
4. Each candidate of :mod:`planner.ident.effects` is added to two nominal bases — the nominal
   fit, and the chapter-7 table (steady-state friction, which low-speed effects leave nearly
   alone, while the nominal fit has bent its terms to mimic the missing effect) — at each of its
   starting points, and scored with the nominal part re-optimised to first order (one
   Gauss–Newton step on the nominal fit's Jacobian: two simulations per start). The three best
   candidates are then refitted whole (least squares from their best start); the others keep
   their best start. Its score is ln(gap/gap_nominal) + 0.05 per added parameter on the
   held-out runs; the best candidate is named only if its score is below 0 and it removes at
   least a quarter of the held-out gap, otherwise the answer is ``none``.
   Nested models: before judging, the nominal model is refitted from the nominal part of the
   two best candidates' fits and kept if that fits the fitted runs better — a candidate must
   not win only because the first nominal fit stopped in a worse basin.

Gap metric: RMS motor-angle error (rad, motor side) of the simulation restarted from the
measured angle and smoothed speed every 0.5 s (hidden states — current, load minus motor — carry
over from the previous window), over the held-out runs, each run weighted equally. Restarts keep
one early stick-slip stop from dominating a whole run; window starts avoid voltage jumps.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from pydantic import JsonValue
from scipy.optimize import least_squares
from scipy.signal import savgol_filter

from planner.errors import DatasetError, InputError
from planner.ident.chapter7 import Chapter7Result, identify_chapter7
from planner.ident.effects import CANDIDATES, Candidate, Hints
from planner.ident.logs import JointDataset, Run
from planner.sim.joint import JointParams, linear_torque_response, run_kernel_windows

__all__ = [
    "GAP_METRIC",
    "HORIZON_S",
    "CandidateResult",
    "DiscrepancyResult",
    "LoadCheck",
    "RegimeStat",
    "corrected_model_document",
    "diagnose_dataset",
    "load_check",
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
_FULL_REFITS = 3  # candidates that get the full least-squares refit (best profiled cost)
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
    def parameters(self) -> dict[str, JsonValue]:
        """Fitted parameters of the corrected model: nominal (SI) and the effect's."""
        p = self.corrected
        out: dict[str, JsonValue] = {k: getattr(p, k) for k in _NOMINAL_NAMES}
        out["effect"] = {k: {name: x for name, x in v.items()} for k, v in p.effects.items()}
        return out

    def to_json(self) -> dict[str, object]:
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
    x0s: FloatArray  # (windows, 5) initial states, see _initial_states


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
    return _Prepared(run, starts, w0, _initial_states(run.motor_angle_rad[starts], w0))


def _initial_states(angle_rad: FloatArray, speed_rad_per_s: FloatArray) -> FloatArray:
    """Measured motor state at each window start, shape (windows, 5); row 0 (the run's start,
    at rest) is complete: no current, load centred in any backlash. Later rows' hidden states
    come from the simulation (see :func:`planner.sim.joint.run_kernel_windows`)."""
    zeros = np.zeros_like(angle_rad)
    return np.ascontiguousarray(
        np.column_stack([angle_rad, speed_rad_per_s, zeros, angle_rad, speed_rad_per_s])
    )


def simulate_run(params: JointParams, run: Run, quantum_rad: float | None = None) -> FloatArray:
    """Simulated motor angle of ``run``, restarted from the measured state every
    :data:`HORIZON_S` seconds (the prediction the gap metric scores), shape (n,), rad."""
    q = quantum_rad if quantum_rad is not None else 2.0 * math.pi / params.encoder_counts_per_rev
    prep = _prepare(run, q)
    return _simulate(params, params.pack(), prep)


def _simulate(
    params: JointParams, packed: FloatArray, prep: _Prepared, substeps: int | None = None
) -> FloatArray:
    run = prep.run
    n_sub = params.substeps_for(run.dt_s) if substeps is None else substeps
    return run_kernel_windows(packed, run.voltage_V, run.dt_s, n_sub, prep.starts, prep.x0s)[:, 0]


def _run_errors(params: JointParams, preps: tuple[_Prepared, ...]) -> list[FloatArray]:
    packed = params.pack()
    cache: dict[float, int] = {}
    out = []
    for pr in preps:
        dt = pr.run.dt_s
        if dt not in cache:
            cache[dt] = params.substeps_for(dt)
        out.append(_simulate(params, packed, pr, cache[dt]) - pr.run.motor_angle_rad)
    return out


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
        self._gauss_newton: FloatArray | None = None
        self.last_jacobian: FloatArray | None = None
        self.last_status = 0

    def reweight(self, p: JointParams, floor_rad: float) -> None:
        """Down-weight the fitted runs whose RMS error under ``p`` is above the median run's.

        The runs have very different predictability: where the joint sticks and slips through
        a chaotic sequence (a chirp near the dead band) the prediction error is large whatever
        the model, and with equal weights that one run would drive the fit — and overfit it.
        A run whose error exceeds the median gets weight median/error (its error counts as if
        it were the median's); the others keep weight 1, so a run the nominal model happens to
        fit well is not made to dominate either. ``floor_rad`` floors the median."""
        rms = [float(np.sqrt(np.mean(e**2))) for e in _run_errors(p, self.runs)]
        ref = max(float(np.median(rms)), floor_rad)
        self.weights = [
            min(1.0, ref / max(e, 1e-30))
            / math.sqrt(r.run.time_s[:: self.stride].size * len(self.runs))
            for r, e in zip(self.runs, rms, strict=True)
        ]

    def set_nominal_jacobian(self, jac: FloatArray) -> None:
        """Keep the nominal fit's Jacobian (residual by nominal z, shape (m, k)) for
        :meth:`profile`: Δz = −(JᵀJ + λ·diag JᵀJ)⁻¹ Jᵀ r, λ = 10⁻³."""
        jtj = jac.T @ jac
        reg = jtj + 1e-3 * np.diag(np.diag(jtj)) + 1e-12 * np.eye(jtj.shape[0])
        self._gauss_newton = np.asarray(np.linalg.solve(reg, jac.T), dtype=np.float64)

    def profile(
        self,
        z_nom: FloatArray,
        z_eff: FloatArray,
        cand: Candidate,
        hints: Hints,
        period: int,
    ) -> tuple[float, FloatArray]:
        """Cost of adding an effect at ``z_eff`` with the nominal part re-optimised to first
        order (one Gauss–Newton step on the nominal fit's Jacobian; kept only if it helps).

        The nominal fit has absorbed part of any missing effect into friction, inertia or
        TR·G, so an effect scored with the nominal part frozen looks worse than it is. Costs
        two simulations. Returns (cost, whole z)."""
        lo_e, hi_e = np.array(cand.lower), np.array(cand.upper)
        z_eff = np.clip(z_eff, lo_e + 1e-9 * (hi_e - lo_e), hi_e - 1e-9 * (hi_e - lo_e))
        z = np.concatenate([z_nom, z_eff])
        r = self.residual(self.params_of(z, cand, hints, period))
        best = (float(r @ r), z)
        if self._gauss_newton is not None:
            lo, hi = (np.array(b) for b in self.bounds())
            z_c = np.clip(
                z_nom - self._gauss_newton @ r, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo)
            )
            z2 = np.concatenate([z_c, z_eff])
            c2 = self.cost(z2, cand, hints, period)
            if c2 < best[0]:
                best = (c2, z2)
        return best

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

    def cost(
        self, z: FloatArray, cand: Candidate | None, hints: Hints | None, period: int
    ) -> float:
        """Sum of squared residuals of the fitted runs at z."""
        return float(np.sum(self.residual(self.params_of(z, cand, hints, period)) ** 2))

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
        self.last_jacobian = np.asarray(sol.jac)
        self.last_status = int(sol.status)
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
    ds: JointDataset, runs: tuple[Run, ...], nominal: JointParams, friction_floor_Nm: float
) -> tuple[tuple[RegimeStat, ...], dict[str, float], Hints, tuple[str, ...]]:
    peak_v = max(float(np.max(np.abs(r.voltage_V))) for r in runs)
    km_ra = nominal.Km_Nm_per_A / nominal.Ra_ohm
    # the torque scale of the effects' parameters: the fitted Coulomb level, but never below
    # the chapter-7 one — a nominal fit bent by a strong missing load can drive its Coulomb
    # terms near 0, and the effects' bounds (multiples of this scale) must still hold them
    fric = 0.5 * (nominal.coulomb_pos_Nm - nominal.coulomb_neg_Nm)
    fric = max(fric, friction_floor_Nm, 1e-6)
    res_v, masks_low, masks_tr, taus, thetas, omegas = [], [], [], [], [], []
    rip_tau, rip_theta, rip_omega = [], [], []
    # speed resolution: two counts over the 31 ms velocity filter
    w_min = 2.0 * ds.angle_quantum_rad / (_window(runs[0].dt_s, 0.031) * runs[0].dt_s)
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
        # for the ripple periodogram: every steady or slow moving sample (ripple shows most at
        # low speed); each period n then keeps the samples its frequency survives the filter at
        rip = (np.abs(w_meas) > w_min) & ~trans
        rip_tau.append(tau[rip])
        rip_theta.append(run.motor_angle_rad[rip])
        rip_omega.append(w_meas[rip])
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
    # torque residual against motor angle: whole cycles per revolution. For each n only the
    # samples where the ripple's frequency n·|θ̇|/2π passes the acceleration filter (61 ms
    # Savitzky–Golay, about 8 Hz) count, and n is ranked by the amplitude over its standard
    # error (a t statistic), so a period seen in fewer samples is not favoured by noise.
    n_max = int(min(48, ds.encoder_counts_per_rev // 8))
    amps, abs_, tstats = [], [], []
    r_tau = np.concatenate(rip_tau)
    r_th = np.concatenate(rip_theta)
    r_om = np.abs(np.concatenate(rip_omega))
    f_pass = 0.5 / (_window(runs[0].dt_s, 0.061) * runs[0].dt_s)
    for n in range(1, n_max + 1):
        m = n * r_om / (2.0 * math.pi) < f_pass
        if m.sum() < 50:
            amps.append(0.0)
            abs_.append((0.0, 0.0))
            tstats.append(0.0)
            continue
        th_n, tau_n = r_th[m], r_tau[m]
        basis = np.column_stack([np.sin(n * th_n), np.cos(n * th_n), np.ones_like(th_n)])
        coef, *_ = np.linalg.lstsq(basis, tau_n, rcond=None)
        resid = tau_n - basis @ coef
        # samples are correlated over the filter window: count independent ones
        n_eff = max(m.sum() / _window(runs[0].dt_s, 0.061), 3.0)
        se = float(np.std(resid)) * math.sqrt(2.0 / n_eff)
        amp = math.hypot(coef[0], coef[1])
        amps.append(amp)
        abs_.append((float(coef[0]), float(coef[1])))
        tstats.append(amp / max(se, 1e-12))
    if any(t > 0 for t in tstats):
        order = np.argsort(tstats)[::-1]
        best = int(order[0])
        ind["ripple_amplitude_rel"] = amps[best] / fric
        ind["ripple_cycles_per_rev"] = float(best + 1)
        ind["ripple_t_statistic"] = float(tstats[best])
        ind["ripple_peak_over_median"] = tstats[best] / max(float(np.median(tstats)), 1e-12)
        top = [int(k) for k in order[:4]]
        periods = tuple(k + 1 for k in top)
        # tau = drive − I·θ̈ − friction − TR·G is the missing *load* torque itself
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
        grav_ab = (float(coef[0]), float(coef[1]))  # a load torque, as the ripple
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
        speed_scale_rad_per_s=float(np.median(np.abs(om_all))) if om_all.size else 20.0,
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


def _speed_floor(ds: JointDataset, dt_s: float) -> float:
    """Speed resolution of the logs: two counts over the 31 ms velocity filter, rad/s."""
    return 2.0 * ds.angle_quantum_rad / (_window(dt_s, 0.031) * dt_s)


def _profile_candidate(
    fitter: _Fitter, z_bases: tuple[FloatArray, ...], cand: Candidate, hints: Hints
) -> list[tuple[float, FloatArray, int]]:
    """Every start of ``cand`` on every nominal base, scored by :meth:`_Fitter.profile`; the
    best per period (a period found from the data is a discrete choice), best first:
    (cost, z, period).

    Two bases: the nominal fit, and the chapter-7 table. The nominal fit has bent friction,
    inertia and TR·G to mimic the missing effect; the chapter-7 table measures friction at
    steady step speeds, which the low-speed effects (Stribeck, ripple, backlash) leave
    nearly alone, so an effect added to it often starts much closer to the truth."""
    best_by_period: dict[int, tuple[float, FloatArray, int]] = {}
    for z_eff, period in cand.starts(hints):
        for z_base in z_bases:
            cost, z = fitter.profile(z_base, z_eff, cand, hints, period)
            if period not in best_by_period or cost < best_by_period[period][0]:
                best_by_period[period] = (cost, z, period)
    if not best_by_period:  # pragma: no cover - every candidate has starts
        raise RuntimeError(f"candidate {cand.name} has no starting point")
    return sorted(best_by_period.values(), key=lambda f: f[0])


def _refit_candidate(
    fitter: _Fitter,
    staged: list[tuple[float, FloatArray, int]],
    cand: Candidate,
    hints: Hints,
    max_nfev: int,
) -> tuple[FloatArray, int]:
    """Least squares of everything (nominal + effect) from the best profiled start. With
    several periods on offer the effect alone is refitted first at the best two, and the
    better one goes on. Stick-slip makes the cost rough: the stage that fits the *fitted*
    runs best is kept."""
    k_nom = staged[0][1].size - len(cand.lower)
    cost0, z0, period = staged[0]
    if len(staged) > 1:
        tries = []
        for cost_s, z_s, n in staged[:2]:
            z_eff = fitter.fit_effect(
                z_s[:k_nom], z_s[k_nom:], cand, hints, n, max(4, max_nfev // 2)
            )
            z_one = np.concatenate([z_s[:k_nom], z_eff])
            c_one = fitter.cost(z_one, cand, hints, n)
            tries.append((c_one, z_one, n) if c_one < cost_s else (cost_s, z_s, n))
        cost0, z0, period = min(tries, key=lambda f: f[0])
    # An effect can be nearly collinear with a nominal term over the travel of the logs (a slope
    # load with TR·G, a Stribeck excess with stiction): the trust region then shrinks and the
    # iterations run out while the cost still falls. One restart (fresh Jacobian and trust
    # region) is allowed when that happened and the last round still gained.
    z_best, cost_best = z0, cost0
    for _ in range(2):
        z_all, _ = fitter.fit(z_best, cand, hints, period, max_nfev=max_nfev)
        cost_all = fitter.cost(z_all, cand, hints, period)
        gained = cost_all < 0.95 * cost_best
        if cost_all < cost_best:
            z_best, cost_best = z_all, cost_all
        if not (gained and fitter.last_status == 0):
            break
    return z_best, period


def _screen_ripple(
    fitter: _Fitter,
    nominal: JointParams,
    z_nom: FloatArray,
    hints: Hints,
    counts_per_rev: float,
    speed_floor_rad_per_s: float,
    z_bases: tuple[FloatArray, ...],
    keep: int = 3,
) -> tuple[Hints, dict[str, float]]:
    """Periods of ``position_ripple`` ranked by a linear screen, then by simulation.

    The ripple shows mostly at low speed, where it bends the trajectory and moves the stick
    positions (at speed its frequency n·θ̇/2π is filtered by the inertia and by any derivative
    of the encoder signal, so inverse dynamics sees little of it). The screen therefore works
    on the *angle*: the nominal simulation's angle residual on the fitted runs (restarted as
    the gap metric is) is regressed, for each whole number n of cycles per revolution, on the
    linearised joint's response to sin(n·θ) and cos(n·θ) of the measured angle
    (:func:`planner.sim.joint.linear_torque_response`); the residual-sum-of-squares drop ranks
    n, and the coefficients are the ripple torque's (a, b). The five best n and the two best of
    the torque periodogram are then scored by simulation (:meth:`_Fitter.profile`, on each of
    ``z_bases``, at that amplitude and larger ones); the best ``keep`` become the refit's
    starts. Costs one pass of a linear filter and a few dozen
    simulations, whatever the number of periods screened.
    """
    n_max = int(max(1, min(48, counts_per_rev // 8)))  # ≥ 8 counts per ripple cycle
    ks = np.arange(1, n_max + 1, dtype=np.float64)
    b_el = nominal.Km_Nm_per_A * nominal.Kb_V_s_per_rad / nominal.Ra_ohm
    packed = nominal.pack()
    ys, regs = [], []
    for prep, weight in zip(fitter.runs, fitter.weights, strict=True):
        run = prep.run
        y = run.motor_angle_rad - _simulate(nominal, packed, prep)
        speed, _ = _smooth(run.motor_angle_rad, run.dt_s)
        moving = np.abs(speed) > speed_floor_rad_per_s
        damping = b_el + np.where(
            speed > 0.0, nominal.viscous_pos_Nm_s_per_rad, nominal.viscous_neg_Nm_s_per_rad
        )
        phase = np.outer(run.motor_angle_rad, ks)
        q = run.motor_angle_rad / nominal.motor_rad_per_joint_unit
        torque = np.concatenate(
            [
                np.sin(phase),
                np.cos(phase),
                np.sin(q)[:, None],
                np.cos(q)[:, None],
                np.ones((q.size, 1)),
            ],
            axis=1,
        )
        resp = linear_torque_response(
            torque, moving, damping, nominal.inertia_kg_m2, run.dt_s, prep.starts
        )
        ys.append(weight * y[:: fitter.stride])
        regs.append(weight * resp[:: fitter.stride])
    y_all = np.concatenate(ys)
    r_all = np.concatenate(regs, axis=0)
    drops, coefs = [], []
    for j in range(n_max):
        x = r_all[:, [j, n_max + j]]
        coef, *_ = np.linalg.lstsq(x, y_all, rcond=None)
        drops.append(float(y_all @ (x @ coef)))
        coefs.append((-float(coef[0]), -float(coef[1])))  # drive torque → ripple load
    # the same regression against joint angle: the ``gravity`` effect's (a, b); with a constant
    # torque too, which TR·G would take (over a short travel cos q is nearly constant)
    x = r_all[:, 2 * n_max :]
    coef_g, *_ = np.linalg.lstsq(x, y_all, rcond=None)
    gravity_ab = (-float(coef_g[0]), -float(coef_g[1]))
    order = [int(k) for k in np.argsort(drops)[::-1]]
    # both estimates of a period's (a, b) are tried when both screens offer it
    offered = [(k + 1, coefs[k]) for k in order[:5]]
    offered += list(zip(hints.ripple_cycles_per_rev[:2], hints.ripple_ab_Nm[:2], strict=False))
    cand = CANDIDATES["position_ripple"]
    fr = hints.friction_Nm
    best_of: dict[int, tuple[float, FloatArray]] = {}
    for n, (a, b) in offered:
        z_ab = np.array([a, b]) / fr
        r = max(float(np.hypot(*z_ab)), 0.1)
        u = math.atan2(z_ab[1], z_ab[0])
        # the linear estimate underestimates a ripple that sticks the joint: larger ones too
        for scale in (1.0, 1.3, 1.7, 2.5):
            z_eff = scale * r * np.array([math.cos(u), math.sin(u)])
            for z_base in z_bases:
                cost, z = fitter.profile(z_base, z_eff, cand, hints, n)
                if n not in best_of or cost < best_of[n][0]:
                    best_of[n] = (cost, z)
    scored = sorted(((c, n, z[z_nom.size :]) for n, (c, z) in best_of.items()), key=lambda f: f[0])
    kept = scored[:keep]
    ind = {
        "ripple_screen_cycles_per_rev": float(kept[0][1]),
        "ripple_linear_screen_cycles_per_rev": float(order[0] + 1),
        "ripple_linear_screen_drop_share": drops[order[0]] / max(float(y_all @ y_all), 1e-30),
    }
    return (
        dataclasses.replace(
            hints,
            ripple_cycles_per_rev=tuple(n for _, n, _ in kept),
            ripple_ab_Nm=tuple((float(z[0]) * fr, float(z[1]) * fr) for _, _, z in kept),
            gravity_more_ab_Nm=(gravity_ab,),
        ),
        ind,
    )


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
    z_table = fitter.z_of(start) if ch7 is not None else None
    z_nom, _ = fitter.fit(fitter.z_of(start), None, None, 0, max_nfev=3 * max_nfev)
    # outlying runs down-weighted from here on (see _Fitter.reweight); the nominal
    # fit is polished under those weights, which also gives the Jacobian the profiles use
    fitter.reweight(fitter.params_of(z_nom, None, None, 0), 2.0 * q / math.sqrt(12.0))
    z_nom, _ = fitter.fit(z_nom, None, None, 0, max_nfev=max(4, max_nfev // 2))
    nominal = fitter.params_of(z_nom, None, None, 0)
    if fitter.last_jacobian is not None:
        fitter.set_nominal_jacobian(fitter.last_jacobian)
    bases = (z_nom, z_table) if z_table is not None else (z_nom,)
    regimes, indicators, hints, ranking = _diagnose(ds, ds.runs, nominal, scales.friction_Nm)
    if {"position_ripple", "gravity"} & set(names):
        hints, screen = _screen_ripple(
            fitter,
            nominal,
            z_nom,
            hints,
            ds.encoder_counts_per_rev,
            _speed_floor(ds, ds.runs[0].dt_s),
            bases,
        )
        indicators.update(screen)
    # Every candidate's starts are scored with the nominal part re-optimised to first order;
    # only the most promising get the full least-squares refit (the others keep their best
    # profiled start: a candidate that cannot beat them there will not be named).
    profiled = {name: _profile_candidate(fitter, bases, CANDIDATES[name], hints) for name in names}
    order = sorted(names, key=lambda n: profiled[n][0][0])
    fits: list[tuple[str, FloatArray, int, JointParams]] = []
    for name in names:
        cand = CANDIDATES[name]
        if name in order[:_FULL_REFITS]:
            z_fit, period = _refit_candidate(fitter, profiled[name], cand, hints, max_nfev)
        else:
            _, z_fit, period = profiled[name][0]
        fits.append((name, z_fit, period, fitter.params_of(z_fit, cand, hints, period)))
    # Nested models: the nominal structure is the candidates' with the effect removed, so it
    # must fit at least as well as from any candidate's nominal part. A candidate that "wins"
    # only because the nominal fit stopped in a worse basin is not a missing effect.
    cost_nom = fitter.cost(z_nom, None, hints, 0)
    for name, _, _, p_fit in sorted(fits, key=lambda f: _gap(f[3], held_runs))[:2]:
        # the candidate's nominal terms as they act (with Stribeck the stiction is tied to the
        # break-away level, not the free stiction parameter)
        z_from = fitter.z_of(p_fit)
        z_try, _ = fitter.fit(z_from, None, None, 0, max_nfev=max(4, max_nfev // 2))
        cost_try = fitter.cost(z_try, None, hints, 0)
        if cost_try < cost_nom:
            z_nom, cost_nom = z_try, cost_try
            notes.append(f"nominal refitted from the {name} fit's nominal part (lower fit cost)")
    nominal = fitter.params_of(z_nom, None, None, 0)
    gap0 = _gap(nominal, held_runs)
    results: list[CandidateResult] = []
    for name, _, _, p_fit in fits:
        cand = CANDIDATES[name]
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


@dataclass(frozen=True)
class LoadCheck:
    """The fitted load against the arm model's links at the locked configuration (SI).

    Attributes:
        inertia_fitted_kg_m2: fitted I_eq at the motor shaft.
        inertia_rotor_kg_m2: J_rotor (data set, else model).
        inertia_links_kg_m2: TR²·M_ii of the model's links, arm locked mid-travel.
        j_extra_implied_kg_m2: I_eq − J_rotor − TR²·M_ii (what J_extra would have to be).
        j_extra_written_kg_m2: the value written, max(implied, 0).
        gravity_fitted_Nm, gravity_model_Nm: TR·G fitted and from the model (None if the
            joint carries no gravity load).
        moving_mass_fitted_kg, moving_mass_model_kg: for a vertical screw, TR·G·(2π/lead)/g.
        warnings: plain sentences for the user (empty when data and model agree).
    """

    inertia_fitted_kg_m2: float
    inertia_rotor_kg_m2: float
    inertia_links_kg_m2: float
    j_extra_implied_kg_m2: float
    j_extra_written_kg_m2: float
    gravity_fitted_Nm: float | None
    gravity_model_Nm: float | None
    moving_mass_fitted_kg: float | None
    moving_mass_model_kg: float | None
    warnings: tuple[str, ...]

    def to_json(self) -> dict[str, JsonValue]:
        """The ``load_check`` entry of ``planner discrepancy --json``."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


_GRAVITY_TOLERANCE = 0.10  # fitted TR·G off the model's by more than this fraction: warn
_G = 9.80665


def load_check(
    result: DiscrepancyResult, ds: JointDataset, base_arm: str | Path = "trailer_arm"
) -> LoadCheck:
    """Compare the fitted I_eq (and TR·G) with what the arm model's links imply.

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
    p = result.corrected
    q_rest = np.array([0.5 * (j.lower.v + j.upper.v) for j in arm.joints])
    body = RigidBody(arm)
    n = joint.motor_rad_per_joint_unit
    links = float(body.mass_matrix(q_rest)[idx, idx]) / n**2
    j_rotor = ds.motor.J_rotor_kg_m2 or joint.motor.J_rotor_kg_m2.v
    implied = p.inertia_kg_m2 - j_rotor - links
    warnings: list[str] = []
    if implied < 0.0:
        warnings.append(
            f"the data imply a smaller load inertia than the model's links at the locked "
            f"configuration: fitted I_eq = {p.inertia_kg_m2:.6g} kg·m² at the motor, but "
            f"J_rotor {j_rotor:.6g} + TR²·M_ii {links:.6g} (links, arm mid-travel) = "
            f"{j_rotor + links:.6g} kg·m²; J_extra would be {implied:.4g} kg·m², written as 0 — "
            f"review the link masses/inertias of joints from {ds.joint} outwards"
        )
    g_model = float(body.gravity(q_rest)[idx]) / n
    g_fit: float | None = None
    mass_fit = mass_model = None
    if abs(g_model) > 1e-9 or abs(p.gravity_torque_Nm) > 1e-9:
        g_fit = p.gravity_torque_Nm
        if joint.transmission.kind == "ball_screw":
            mass_fit, mass_model = g_fit * n / _G, g_model * n / _G
        if abs(g_fit - g_model) > _GRAVITY_TOLERANCE * max(abs(g_model), 1e-9):
            mass = (
                f" (moving mass {mass_fit:.4g} kg fitted vs {mass_model:.4g} kg in the model)"
                if mass_fit is not None and mass_model is not None
                else ""
            )
            warnings.append(
                f"the fitted gravity torque TR·G = {g_fit:.5g} N·m differs from the model's "
                f"{g_model:.5g} N·m by {100 * (g_fit / g_model - 1):+.0f} %{mass}; the model file "
                "keeps the link masses — review them (and the payload) if the data are right"
            )
    return LoadCheck(
        inertia_fitted_kg_m2=p.inertia_kg_m2,
        inertia_rotor_kg_m2=j_rotor,
        inertia_links_kg_m2=links,
        j_extra_implied_kg_m2=implied,
        j_extra_written_kg_m2=max(implied, 0.0),
        gravity_fitted_Nm=g_fit,
        gravity_model_Nm=g_model if g_fit is not None else None,
        moving_mass_fitted_kg=mass_fit,
        moving_mass_model_kg=mass_model,
        warnings=tuple(warnings),
    )


def corrected_model_document(
    result: DiscrepancyResult, ds: JointDataset, base_arm: str | Path = "trailer_arm"
) -> dict[str, JsonValue]:
    """An arm-model document (``extends`` + ``overrides``) with the corrected joint.

    The joint's whole entry is replaced (the loader's dotted overrides cannot add the new
    ``effects`` key): friction from the fit, the data set's motor constants, ``J_extra_kg_m2``
    set so that J_rotor + J_extra + TR²·M_ii (arm locked mid-travel) equals the fitted I_eq —
    never below 0: when the data show less load inertia than the links, J_extra is 0 and
    :func:`load_check` says so — and the found effect's parameters under ``effects``.

    Raises:
        InputError: the base arm has no joint of the data set's name.
    """
    from planner.machines import load_arm

    check = load_check(result, ds, base_arm)
    arm = load_arm(base_arm)
    joint = arm.joint(ds.joint)
    src = f"fitted by planner discrepancy from {ds.path}"
    p = result.corrected
    j_rotor = check.inertia_rotor_kg_m2
    j_extra = check.j_extra_written_kg_m2
    m_ii_n2 = check.inertia_links_kg_m2
    entry = joint.model_dump(exclude_none=True)

    def qty(value: float, source: str) -> dict[str, JsonValue]:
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
    clipped = (
        " (negative: clipped to 0, see the warnings)" if check.j_extra_implied_kg_m2 < 0 else ""
    )
    entry["transmission"]["J_extra_kg_m2"] = qty(
        j_extra,
        f"{src}: fitted I_eq {p.inertia_kg_m2:.6g} kg·m² minus J_rotor minus TR²·M_ii "
        f"({m_ii_n2:.6g} kg·m², arm locked mid-travel){clipped}",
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
