"""Identification and an honest discrepancy verdict on described logs (issue 12).

1. **Split three ways** (:func:`split_runs`): runs the description assigns (``role``) keep their
   role; the others are ordered by content (length, peak input, sign — never by name) and dealt
   to fit, select and test. With too few runs the long fit runs are cut in time (the last third of
   each is the selection set). ``gap_before``/``gap_after`` are measured on test runs that neither
   the fit nor the selection saw.
2. **Nominal fit**: the IDIM bounded QP (:mod:`planner.ident.idim`) on the fit runs starts an
   output-error refinement (``scipy.optimize.least_squares``) of the same structure on the gap
   metric; the start or the refinement is kept by the selection runs' gap. A run in which the
   joint never moves bounds the break-away from below (the largest force it held) and is fitted
   and scored like any other. A parameter left on a bound is reported.
3. **Gap metric**: open loop — RMS position error of the simulation restarted from the measured
   position and speed every :data:`HORIZON_S` (the first window takes its speed from the data, so a
   run recorded mid-motion starts moving; a restart next to a step of the input is moved before
   it, where the filtered speed is not smeared); closed loop — RMS error of the drive force the
   simulated closed loop commands from the reference (the controller's output sees the plant;
   the position it tracks hardly does). Each run weighs the same.
4. **Noise floor** (:func:`noise_floor`): the gap the nominal model itself scores on logs it
   generated under the measured noise — encoder quantisation at a random sub-count offset, the
   logged input's white noise (estimated from its sample-to-sample differences), in closed loop
   the drive's unlogged noise (:func:`_drive_noise_std`) — and the spread between repeated runs
   when the logs hold repeats. It is a distribution: :data:`FLOOR_REPLICATES` parametric-bootstrap
   replicates (new noise on the fit runs, the nominal refitted from itself, new noise on the
   test runs, simulated finer than the evaluator: a continuous rig).
5. **Candidates** (:data:`planner.ident.models.EFFECTS`): each added to the nominal fit, started at
   its starts, refitted (nominal part too) on the fit runs and scored on the fit and selection
   runs together (an effect only some runs excite may miss the selection runs):
   ln(gap/gap_nominal) + 0.05 per parameter (among a candidate's fits the select runs choose).
   Nested models: when a leading candidate's nominal part, refitted alone, fits the fit and the
   select runs better than the nominal fit, it becomes the nominal and the candidates are
   rescored. The selection done, the nominal model and the best candidate are refitted on the
   fit and select runs together, and judged on the test runs.
6. **Verdict**: ``none`` when the nominal test gap is at most the floor's :data:`FLOOR_LEVEL`
   prediction bound (:class:`NoiseFloor`: the floor is a distribution of bootstrap replicates;
   the bound at least :data:`FLOOR_MARGIN` × its median);
   the effect when the selected candidate has a negative score, removes at least a quarter of the
   gap on the fit and selection runs, and removes as much of the test gap (and more than the
   noise moves a gap: :func:`_named_test_ratio`); otherwise ``unexplained``,
   with the regimes where the residual lives and what was tried.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from planner.errors import DatasetError, InputError
from planner.ident.description import LogRun, LogSet
from planner.ident.evaluation import (
    HORIZON_S,
    _Evaluator,
    _fit,
    _loop,
    _prepare,
    _Prepared,
    _Space,
)
from planner.ident.idim import IdimResult, derivatives, idim
from planner.ident.models import (
    EFFECTS,
    Scales,
    model_document,
    params_from_mapping,
    ringing_screen,
)
from planner.ident.noise_floor import (
    FLOOR_LEVEL,
    FLOOR_MARGIN,
    FLOOR_REPLICATES,
    NoiseFloor,
    noise_floor,
)
from planner.ident.plant import PlantParams
from planner.ident.resonance import resonance_screen

__all__ = [
    "FLOOR_LEVEL",
    "FLOOR_MARGIN",
    "FLOOR_REPLICATES",
    "HORIZON_S",
    "Identification",
    "NoiseFloor",
    "Verdict",
    "diagnose_logset",
    "identify_logset",
    "noise_floor",
    "split_runs",
]

FloatArray = NDArray[np.float64]

_PENALTY = 0.05
_MIN_GAIN = 0.75
_RESIDUAL_POINTS = 6000
_SCALE_APART = math.log(1.35)
"""Two starts of an effect are at another scale when their scale parameter (a log) differs by
more than this (assumed: below the ×1.6 spacing of the starts' grids, above rounding)."""
_NESTED_TRIES = 3
"""Leading candidates whose nominal part is refitted as a nominal (assumed: one more than the
two that missed 7/03's better nominal; each costs a nominal fit)."""


# --------------------------------------------------------------------------- split


def split_runs(ls: LogSet) -> tuple[tuple[LogRun, ...], tuple[LogRun, ...], tuple[LogRun, ...]]:
    """(fit, select, test) runs (see the module docstring).

    Raises:
        DatasetError: nothing left to fit or to test.
    """
    fixed: dict[str, list[LogRun]] = {"fit": [], "select": [], "test": []}
    auto: list[LogRun] = []
    for r in ls.runs:
        if r.role in fixed:
            fixed[r.role].append(r)
        else:
            auto.append(r)

    def key(r: LogRun) -> tuple[int, float, float]:
        peak = float(np.max(np.abs(r.force)))
        return (r.n, round(peak, 6), float(np.sign(np.mean(r.force))))

    pattern = ("fit", "select", "fit", "test")
    for k, r in enumerate(sorted(auto, key=key)):
        fixed[pattern[k % 4]].append(r)
    if not fixed["test"] and len(fixed["fit"]) > 2:
        fixed["test"].append(fixed["fit"].pop())
    if not fixed["select"] and len(fixed["fit"]) > 2:
        fixed["select"].append(fixed["fit"].pop())
    if not fixed["select"] or not fixed["test"]:
        # too few runs: cut the fit runs in time (last third: selection; before it: test if
        # none was given), so that each set still spans whole runs' worth of regimes
        cut_fit: list[LogRun] = []
        for r in fixed["fit"]:
            n = r.n
            if n < 600:
                cut_fit.append(r)
                continue
            if not fixed["test"]:
                a, b = int(n * 0.5), int(n * 0.75)
                cut_fit.append(r.segment(0, a, f"{r.name}[fit]", "fit"))
                fixed["select"].append(r.segment(a, b, f"{r.name}[select]", "select"))
                fixed["test"].append(r.segment(b, n, f"{r.name}[test]", "test"))
            else:
                a = int(n * 2 / 3)
                cut_fit.append(r.segment(0, a, f"{r.name}[fit]", "fit"))
                fixed["select"].append(r.segment(a, n, f"{r.name}[select]", "select"))
        fixed["fit"] = cut_fit
    if not fixed["fit"] or not fixed["test"] or not fixed["select"]:
        raise DatasetError(
            str(ls.path),
            f"cannot split {len(ls.runs)} run(s) into fit, select and test sets",
            "give at least three runs, or longer runs (≥ 600 samples)",
        )
    return tuple(fixed["fit"]), tuple(fixed["select"]), tuple(fixed["test"])


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class Identification:
    """``planner identify`` on a description: IDIM (both structures) and the refined model.

    Attributes:
        symmetric, asymmetric: the IDIM fits on every run that moves.
        refined: the asymmetric model refined by output error on the fit runs (None if not run).
        model: the model reported (the refined one when it scores better on the selection runs).
        kind: revolute or prismatic.
        at_bound: parameters the fit left on a bound.
        notes: plain sentences.
    """

    dataset: str
    joint: str
    kind: str
    symmetric: IdimResult
    asymmetric: IdimResult
    model: PlantParams
    at_bound: tuple[str, ...]
    notes: tuple[str, ...]
    elapsed_s: float

    def load_side(self) -> dict[str, float]:
        """Load-side values of a prismatic joint (kg, N, N·s/m); the offset is the symmetric
        structure's (the asymmetric one's Coulomb levels carry it)."""
        a = self.asymmetric
        return {
            "mass_kg": a.get("mass"),
            "coulomb_pos_N": a.get("coulomb_pos"),
            "coulomb_neg_N": a.get("coulomb_neg"),
            "viscous_pos_N_s_per_m": a.get("viscous_pos"),
            "viscous_neg_N_s_per_m": a.get("viscous_neg"),
            "offset_N": self.symmetric.get("offset"),
            "mass_symmetric_kg": self.symmetric.get("mass"),
            "viscous_symmetric_N_s_per_m": self.symmetric.get("viscous"),
            "coulomb_symmetric_N": self.symmetric.get("coulomb"),
        }

    def to_json(self) -> dict[str, object]:
        """The ``planner identify --json`` document of a description."""
        doc: dict[str, object] = {
            "dataset": self.dataset,
            "joint": self.joint,
            "kind": self.kind,
            "method": "IDIM (zero-phase Butterworth, central differences, parallel decimation) "
            "as a bounded QP (OSQP), then output-error refinement",
            "idim_symmetric": self.symmetric.to_json(),
            "idim_asymmetric": self.asymmetric.to_json(),
            "model": model_document(self.model, self.kind == "prismatic"),
            "at_bound": list(self.at_bound),
            "notes": list(self.notes),
            "elapsed_s": self.elapsed_s,
        }
        if self.kind == "prismatic":
            doc["load_side"] = self.load_side()
        return doc


@dataclass(frozen=True)
class CandidateFit:
    """One candidate refitted and scored."""

    name: str
    n_params: int
    select_gap: float
    test_gap: float
    fit_gap: float
    score: float
    parameters: dict[str, float]
    params: PlantParams
    at_bound: tuple[str, ...]


@dataclass(frozen=True)
class Verdict:
    """The discrepancy workflow's answer on a description (see the module docstring)."""

    dataset: str
    joint: str
    kind: str
    verdict: str
    missing_effect: str
    gap_metric: str
    gap_unit: str
    gap_before: float
    gap_after: float
    noise_floor: float
    noise_parts: dict[str, float]
    noise: NoiseFloor
    nominal: PlantParams
    corrected: PlantParams
    candidates: tuple[CandidateFit, ...]
    fit_runs: tuple[str, ...]
    select_runs: tuple[str, ...]
    test_runs: tuple[str, ...]
    per_run: dict[str, dict[str, float]]
    regimes: tuple[dict[str, float | str], ...]
    identification: Identification
    reference_gap: float | None
    reference_per_run: dict[str, float] | None
    reference_model: str | None
    at_bound: tuple[str, ...]
    elapsed_s: float
    notes: tuple[str, ...] = field(default_factory=tuple)

    def to_json(self) -> dict[str, object]:
        """The ``planner discrepancy --json`` document of a description."""
        prismatic = self.kind == "prismatic"
        doc: dict[str, object] = {
            "dataset": self.dataset,
            "joint": self.joint,
            "missing_effect": self.missing_effect,
            "verdict": self.verdict,
            "gap_metric": self.gap_metric,
            "gap_unit": self.gap_unit,
            "gap_before": self.gap_before,
            "gap_after": self.gap_after,
            "gap_ratio": self.gap_after / self.gap_before if self.gap_before > 0 else None,
            "noise_floor": self.noise_floor,
            "noise_floor_parts": self.noise_parts,
            "noise_floor_bound": self.noise.bound,
            "noise_floor_level": self.noise.level,
            "noise_floor_log_sd": self.noise.log_sd,
            "noise_floor_replicates": list(self.noise.replicates),
            "parameters": model_document(self.corrected, prismatic),
            "nominal_parameters": model_document(self.nominal, prismatic),
            "candidates": [
                {
                    "name": c.name,
                    "n_params": c.n_params,
                    "held_out_gap": c.select_gap,
                    "select_gap": c.select_gap,
                    "test_gap": c.test_gap,
                    "fit_gap": c.fit_gap,
                    "score": c.score,
                    "parameters": c.parameters,
                    "at_bound": list(c.at_bound),
                }
                for c in self.candidates
            ],
            "diagnosis": {"regimes": list(self.regimes)},
            "fit_runs": list(self.fit_runs),
            "select_runs": list(self.select_runs),
            "held_out_runs": list(self.test_runs),
            "test_runs": list(self.test_runs),
            "per_run": self.per_run,
            "reference_gap": self.reference_gap,
            "reference_per_run": self.reference_per_run,
            "reference_model": self.reference_model,
            "identify": self.identification.to_json(),
            "at_bound": list(self.at_bound),
            "selection": (
                f"score = ln(gap / nominal gap on the fit and select runs) + {_PENALTY} per "
                "parameter; an effect "
                f"is named if its score < 0, its gap there ≤ {_MIN_GAIN} × the nominal's and its "
                "test gap falls too; 'none' only when the nominal test gap ≤ noise_floor_bound, "
                f"the one-sided {self.noise.level:.0%} prediction bound of the floor's "
                f"{len(self.noise.replicates)} bootstrap replicates (log-normal, Student t), "
                f"at least {FLOOR_MARGIN} × noise_floor (their median)"
            ),
            "elapsed_s": self.elapsed_s,
            "notes": list(self.notes),
        }
        if prismatic:
            doc["load_side"] = self.identification.load_side()
        return doc


# --------------------------------------------------------------------------- workflow


def _moving(run: LogRun, quantum: float) -> bool:
    return float(np.ptp(run.position)) > 2.5 * quantum


def _scales(ls: LogSet, ident: IdimResult, runs: tuple[LogRun, ...], mass: float) -> Scales:
    fc = 0.5 * (ident.get("coulomb_pos") + ident.get("coulomb_neg"))
    peak = max(float(np.max(np.abs(r.force))) for r in runs)
    fv = 0.5 * (ident.get("viscous_pos") + ident.get("viscous_neg"))
    speeds = []
    for r in runs:
        v = (
            np.abs(np.gradient(derivatives(r.position, r.dt_s, ident.cutoff_hz).q, r.dt_s))
            if r.n > 30
            else np.zeros(1)
        )
        mv = v[v > ls.position_quantum * ident.cutoff_hz]
        if mv.size:
            speeds.append(float(np.median(mv)))
    speed = float(np.median(speeds)) if speeds else ls.position_quantum / runs[0].dt_s
    force = max(fc, 0.02 * peak, 1e-9)
    visc = max(fv + ls.back_emf_damping, force / max(speed, 1e-12) * 0.1)
    travel = max(
        float(np.ptp(np.concatenate([r.position for r in runs]))), 10 * ls.position_quantum
    )
    frac = motor_mass = None
    if ls.motor is not None and ls.motor.J_rotor_kg_m2 is not None:
        n = ls.motor_rad_per_joint_unit
        motor_mass = n * n * ls.motor.J_rotor_kg_m2
        frac = float(np.clip(motor_mass / mass, 0.01, 0.9))
    return Scales(
        force=force,
        viscous=visc,
        mass=mass,
        speed=max(speed, 1e-12),
        force_peak=max(peak, 1e-9),
        quantum=ls.position_quantum,
        travel=travel,
        f_dyn_hz=ident.f_dyn_hz,
        sample_hz=1.0 / runs[0].dt_s,
        motor_fraction=frac,
        revolute=ls.kind == "revolute",
        back_emf=ls.back_emf_damping > 0.0,
        motor_mass=motor_mass,
        mass_start=mass,
    )


def _saturation_idim(
    ls: LogSet, runs: tuple[LogRun, ...], sym: IdimResult
) -> tuple[PlantParams, float] | None:
    """IDIM of a drive that clips its force at a limit L: the logged force clipped at ±L is the
    applied one. L is scanned (a geometric grid from a fifth of the largest logged force to it,
    then a finer one about the best) and the L whose asymmetric fit leaves the least residual
    is returned with that fit's model, or None when the largest force fits best (no clip)."""
    moving = tuple(r for r in runs if _moving(r, ls.position_quantum))
    if not moving:
        return None
    peak = max(float(np.max(np.abs(r.force))) for r in moving)
    off = sym.get("offset")

    def fit_at(lim: float) -> IdimResult:
        clipped = tuple(dataclasses.replace(r, force=np.clip(r.force, -lim, lim)) for r in moving)
        return idim(ls, clipped, "asymmetric", f_dyn_hz=sym.f_dyn_hz, offset=off)

    try:
        grid = peak * np.geomspace(0.2, 1.0, 17)
        errs = [fit_at(float(x)).rms_error for x in grid]
        k = int(np.argmin(errs))
        if k == grid.size - 1:
            return None
        lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
        fine = np.geomspace(lo, hi, 9)
        fits = [fit_at(float(x)) for x in fine]
    except DatasetError:
        return None
    j = int(np.argmin([f.rms_error for f in fits]))
    best = fits[j]
    return _start_model(ls, best, 0.0, off), float(fine[j])


def _applied_peak(ls: LogSet, runs: tuple[LogRun, ...], a: IdimResult) -> float | None:
    """The force the measured motion shows the drive delivering, at its 99.5th percentile
    (|M·q̈ + Fv,s·q̇ + Fc,s·sign(q̇) + back-EMF + offset| on the IDIM's filtered states), or None
    without runs long enough to filter."""
    peaks = []
    for r in runs:
        if r.n < 200 or not _moving(r, ls.position_quantum):
            continue
        sg = derivatives(r.position, r.dt_s, a.cutoff_hz)
        v = sg.dq
        pos = v > 0
        f = (
            a.get("mass") * sg.ddq
            + np.where(pos, a.get("viscous_pos") * v, a.get("viscous_neg") * v)
            + np.where(pos, a.get("coulomb_pos"), -a.get("coulomb_neg"))
            * (np.abs(v) > ls.position_quantum * a.cutoff_hz)
            + ls.back_emf_damping * v
            + a.get("offset")
        )
        border = max(20, round(1.0 / (a.cutoff_hz * r.dt_s)))
        if r.n > 4 * border:
            peaks.append(np.abs(f[border:-border]))
    if not peaks:
        return None
    return float(np.percentile(np.concatenate(peaks), 99.5))


def _ripple_screen(
    ls: LogSet, runs: tuple[LogRun, ...], a: IdimResult, keep: int = 3
) -> tuple[tuple[float, float, float], ...]:
    """Periods of a force periodic in position, from the IDIM force residual.

    For each whole number c of cycles per motor revolution (up to one cycle per 8 counts, at most
    48), the residual of the moving samples whose ripple frequency c·|q̇|/rev passes the
    derivative filter is regressed on sin/cos of 2π·c·q/rev; c is ranked by the amplitude over its
    standard error (samples correlated over the filter's time scale counted once). Returns
    (c, a, b) of the best ``keep`` with a t statistic above 4, best first."""
    rev = 2.0 * math.pi / ls.motor_rad_per_joint_unit
    c_max = int(max(1, min(48, rev / ls.position_quantum / 8.0)))
    cut = a.cutoff_hz
    qs, rs, vs = [], [], []
    for r in runs:
        if r.n < 200 or not _moving(r, ls.position_quantum):
            continue
        sg = derivatives(r.position, r.dt_s, cut)
        v = sg.dq
        pos = v > 0
        phi = np.column_stack(
            [sg.ddq, np.where(pos, v, 0.0), np.where(pos, 0.0, v), pos * 1.0, -1.0 * (~pos)]
        )
        theta = np.array(
            [
                a.get("mass"),
                a.get("viscous_pos"),
                a.get("viscous_neg"),
                a.get("coulomb_pos"),
                a.get("coulomb_neg"),
            ]
        )
        res = r.force - ls.back_emf_damping * v - phi @ theta
        ok = np.abs(v) > ls.position_quantum * cut
        border = max(50, round(2.0 / (cut * r.dt_s)))
        ok[:border] = False
        ok[-border:] = False
        qs.append(sg.q[ok])
        rs.append(res[ok])
        vs.append(np.abs(v[ok]))
    if not qs:
        return ()
    q_all, r_all, v_all = np.concatenate(qs), np.concatenate(rs), np.concatenate(vs)
    n_corr = max(1.0, 1.0 / (cut * runs[0].dt_s))
    found = []
    for c in range(1, c_max + 1):
        m = c * v_all / rev < 0.5 * cut
        if m.sum() < 100:
            continue
        x = 2.0 * math.pi * c * q_all[m] / rev
        basis = np.column_stack([np.sin(x), np.cos(x), np.ones_like(x)])
        coef, *_ = np.linalg.lstsq(basis, r_all[m], rcond=None)
        resid = r_all[m] - basis @ coef
        se = float(np.std(resid)) * math.sqrt(2.0 / max(m.sum() / n_corr, 3.0))
        t = math.hypot(coef[0], coef[1]) / max(se, 1e-300)
        found.append((t, float(c), float(coef[0]), float(coef[1])))
    found.sort(reverse=True)
    return tuple((c, a_, b_) for t, c, a_, b_ in found[:keep] if t > 4.0)


def _start_model(
    ls: LogSet, a: IdimResult, stiction_min: float, offset: float = 0.0
) -> PlantParams:
    # break-away at each sense's own Coulomb level unless the data show more (the fit raises it)
    fc_lo = max(min(a.get("coulomb_pos"), a.get("coulomb_neg")), 0.0)
    return PlantParams(
        mass=max(a.get("mass"), 1e-12),
        coulomb_pos=max(a.get("coulomb_pos"), 0.0),
        coulomb_neg=max(a.get("coulomb_neg"), 0.0),
        viscous_pos=max(a.get("viscous_pos"), 0.0),
        viscous_neg=max(a.get("viscous_neg"), 0.0),
        stiction=max(fc_lo, stiction_min),
        offset=offset,
        back_emf_damping=ls.back_emf_damping,
    )


def _stuck_bound(
    ls: LogSet, runs: tuple[LogRun, ...], offset: float = 0.0
) -> tuple[float, list[str]]:
    """The largest force the friction held in a run that never moved, and those runs' names.

    What the friction holds is the drive force less the constant load (``offset``: gravity on a
    vertical screw, a drive offset), not the drive force itself: a screw held up by a holding
    voltage bears its weight on the drive, not on the friction."""
    bound, names = 0.0, []
    for r in runs:
        if not _moving(r, ls.position_quantum):
            bound = max(bound, float(np.max(np.abs(r.force - offset))))
            names.append(r.name)
    return bound, names


def _regimes(
    ls: LogSet, ev: _Evaluator, p: PlantParams, preps: tuple[_Prepared, ...], cutoff_hz: float
) -> tuple[dict[str, float | str], ...]:
    """Where the nominal residual lives: rest/low speed and reversals, steady speed,
    acceleration transients, and pulses (when logged)."""
    masks: dict[str, list[NDArray[np.bool_]]] = {
        k: [] for k in ("low_speed_reversal", "steady_speed", "accelerating", "pulses")
    }
    errs = []
    for pr in preps:
        run = pr.run
        e = ev.error(p, pr)
        s = derivatives(run.position, run.dt_s, cutoff_hz) if run.n > 30 else None
        v = s.dq if s is not None else np.zeros(run.n)
        a = s.ddq if s is not None else np.zeros(run.n)
        ref = max(float(np.percentile(np.abs(v), 95)), 1e-30)
        low = np.abs(v) < 0.1 * ref
        acc = (np.abs(a) > 0.2 * max(float(np.percentile(np.abs(a), 95)), 1e-30)) & ~low
        pulses = np.zeros(run.n, dtype=bool)
        if run.pulses is not None:
            edges = np.flatnonzero(
                np.abs(np.diff(run.pulses)) > 0.1 * max(float(np.ptp(run.pulses)), 1e-30)
            )
            span = max(1, round(0.05 / run.dt_s))
            for k in edges:
                pulses[k : k + span] = True
        masks["low_speed_reversal"].append(low & ~pulses)
        masks["accelerating"].append(acc & ~pulses)
        masks["steady_speed"].append(~low & ~acc & ~pulses)
        masks["pulses"].append(pulses)
        errs.append(e)
    e_all = np.concatenate(errs)
    total = float(np.sum(e_all**2)) or 1e-30
    out: list[dict[str, float | str]] = []
    for name, ms in masks.items():
        m = np.concatenate(ms)
        if not m.any():
            continue
        out.append(
            {
                "regime": name,
                "share_of_samples": float(m.mean()),
                "share_of_residual": float(np.sum(e_all[m] ** 2) / total),
                "rms_residual": float(np.sqrt(np.mean(e_all[m] ** 2))),
            }
        )
    return tuple(out)


def _identify(ls: LogSet, fit: tuple[LogRun, ...]) -> tuple[IdimResult, IdimResult, list[str]]:
    notes = []
    moving = tuple(r for r in fit if _moving(r, ls.position_quantum))
    if not moving:
        raise DatasetError(
            str(ls.path), "no fit run moves the joint", "add runs above the break-away force"
        )
    sym = idim(ls, moving, "symmetric")
    asym = idim(ls, moving, "asymmetric", f_dyn_hz=sym.f_dyn_hz)
    for res in (sym, asym):
        if res.at_bound:
            notes.append(f"IDIM ({res.structure}) ended on a bound: {', '.join(res.at_bound)}")
    return sym, asym, notes


def _nominal_idim(ls: LogSet, fit: tuple[LogRun, ...], sym: IdimResult) -> IdimResult:
    """The simulation's start: asymmetric friction about the symmetric structure's offset.

    While the joint moves, a constant load (gravity on a vertical screw, a drive offset) and an
    asymmetry of the Coulomb levels are one and the same; at rest they are not (the break-away
    levels sit about the load). The offset the symmetric structure finds is kept, and the
    asymmetric levels are fitted about it — so a load larger than the friction (which would drive
    one Coulomb level below 0 without an offset) stays a load."""
    moving = tuple(r for r in fit if _moving(r, ls.position_quantum))
    return idim(ls, moving, "asymmetric", f_dyn_hz=sym.f_dyn_hz, offset=sym.get("offset"))


def _refine_nominal(
    ev: _Evaluator,
    space: _Space,
    start: PlantParams,
    sym: IdimResult,
    preps: tuple[_Prepared, ...],
    max_nfev: int,
) -> FloatArray:
    """The output-error refinement of the nominal model from its IDIM start.

    In closed loop the cost is rough (the loop answers each stick and slip of the joint, through
    a quantised reading), and a start can end in a poor local minimum: on a clean held-out EMPS
    set the asymmetric IDIM start ended at a fit-run gap of 4.2 N, the symmetric IDIM's levels
    (the nested structure, both senses alike) at 1.8 N, near what a fit from the true
    parameters reaches. So in closed loop both start the fit, and the lower cost on the fit
    runs is kept (one structure, one cost: no selection between models)."""
    z0 = space.z_of(start)
    z_ref = _fit(ev, space, z0, preps, max_nfev)
    if ev.loop is None:
        return z_ref
    fc = max(sym.get("coulomb"), 0.0)
    fv = max(sym.get("viscous"), 0.0)
    alike = start.replace(
        coulomb_pos=fc,
        coulomb_neg=fc,
        viscous_pos=fv,
        viscous_neg=fv,
        stiction=max(fc, start.stiction),
    )
    z_alike = _fit(ev, space, space.clip(space.z_of(alike)), preps, max_nfev)
    if ev.gap(space.params(z_alike), preps) < ev.gap(space.params(z_ref), preps):
        return z_alike
    return z_ref


def identify_logset(ls: LogSet, *, refine: bool = True, max_nfev: int = 30) -> Identification:
    """``planner identify`` on a description: IDIM on every moving run (symmetric and
    asymmetric structures), then the output-error refinement when ``refine``."""
    t0 = time.perf_counter()
    # runs the description keeps for testing are not fitted (they judge the fit elsewhere)
    runs = tuple(r for r in ls.runs if r.role != "test") or ls.runs
    sym, asym, notes = _identify(ls, runs)
    if len(runs) < len(ls.runs):
        notes.append(
            "fitted on "
            + ", ".join(r.name for r in runs)
            + " (the runs with role test are left for planner discrepancy)"
        )
    bound, stuck = _stuck_bound(ls, runs, sym.get("offset"))
    if stuck:
        notes.append(
            f"runs that never moved bound the break-away at ≥ {bound:.4g} {ls.force_unit}: "
            + ", ".join(stuck)
        )
    nom = _nominal_idim(ls, runs, sym)
    model = _start_model(ls, nom, bound, sym.get("offset"))
    at: list[str] = [f"idim.{n}" for n in nom.at_bound]
    if refine:
        cutoff = asym.cutoff_hz
        res = ls.position_quantum * cutoff
        loop = _loop(ls)
        ev = _Evaluator(ls, loop, cutoff)
        preps = tuple(
            _prepare(ls, r, cutoff, res, _RESIDUAL_POINTS // max(len(runs), 1)) for r in runs
        )
        sc = _scales(ls, asym, runs, model.mass)
        space = _Space(model, sc, bound)
        z = _fit(ev, space, space.z_of(model), preps, max_nfev)
        refined = space.params(z)
        if ev.gap(refined, preps) < ev.gap(model, preps):
            notes.append("output-error refinement kept (lower gap than the IDIM start)")
            model = refined
            at = space.on_bound(z)
    return Identification(
        dataset=str(ls.path),
        joint=ls.joint,
        kind=ls.kind,
        symmetric=sym,
        asymmetric=asym,
        model=model,
        at_bound=tuple(at),
        notes=tuple(notes),
        elapsed_s=time.perf_counter() - t0,
    )


def _named_test_ratio(nf: NoiseFloor) -> float:
    """The largest test-gap ratio (after/before) with which an effect is named.

    The effect must hold out of sample what it must show on the fit and select runs (remove a
    quarter of the gap, :data:`_MIN_GAIN`): an effect that removes a quarter in-sample and a few
    per cent on the test runs fitted the fit runs' noise, not a missing term. And the fall must
    exceed what the noise alone moves a ratio of two gaps: each gap's log spread is the floor
    replicates' ``log_sd``, so the ratio's is √2 of it, taken at the floor's one-sided level."""
    from scipy.stats import norm

    z = float(norm.ppf(nf.level))
    return min(_MIN_GAIN, math.exp(-z * math.sqrt(2.0) * nf.log_sd))


def _metric(ls: LogSet) -> tuple[str, str]:
    if ls.closed_loop:
        return (
            "RMS error of the drive force commanded by the simulated closed loop (the "
            "description's controller, from the reference and the logged excitation), "
            f"low-passed at the IDIM band, {ls.force_unit}; each test run weighted equally",
            ls.force_unit,
        )
    holds = {r.hold or ls.input_hold for r in ls.runs}
    between = (
        "held or interpolated (each run's hold)"
        if len(holds) > 1
        else ("interpolated linearly" if holds == {"linear"} else "held")
    )
    return (
        f"RMS position error, {ls.position_unit} at the joint, of the simulation restarted from "
        f"the measured position and speed every {HORIZON_S} s, the input {between} between "
        f"samples (input.hold {ls.input_hold}); each test run weighted equally",
        ls.position_unit,
    )


def diagnose_logset(
    ls: LogSet,
    *,
    score_model: PlantParams | None = None,
    score_model_name: str | None = None,
    candidates: tuple[str, ...] | None = None,
    max_nfev: int = 12,
) -> Verdict:
    """Run the whole workflow on a loaded description (see the module docstring).

    Raises:
        DatasetError: the runs cannot be split or none of the fit runs moves.
        InputError: an unknown candidate name.
    """
    t0 = time.perf_counter()
    names = tuple(EFFECTS) if candidates is None else candidates
    for n in names:
        if n not in EFFECTS:
            raise InputError(f"unknown candidate {n!r}", f"known: {sorted(EFFECTS)}")
    notes: list[str] = []
    fit, sel, test = split_runs(ls)
    sym, asym, id_notes = _identify(ls, fit)
    notes += id_notes
    bound, stuck = _stuck_bound(ls, fit, sym.get("offset"))
    if stuck:
        notes.append(
            f"fit runs that never moved bound the break-away at ≥ {bound:.4g} {ls.force_unit}: "
            + ", ".join(stuck)
        )
    cutoff = asym.cutoff_hz
    resolution = ls.position_quantum * cutoff
    loop = _loop(ls)
    ev = _Evaluator(ls, loop, cutoff)
    if loop is None and ls.controller is not None:
        notes.append("a controller is described but not every run has a reference: open loop")

    def prep(rs: tuple[LogRun, ...]) -> tuple[_Prepared, ...]:
        return tuple(
            _prepare(ls, r, cutoff, resolution, _RESIDUAL_POINTS // max(len(rs), 1)) for r in rs
        )

    p_fit, p_sel, p_test = prep(fit), prep(sel), prep(test)
    nom_idim = _nominal_idim(ls, fit, sym)
    start = _start_model(ls, nom_idim, bound, sym.get("offset"))
    sc = dataclasses.replace(
        _scales(ls, asym, fit, start.mass),
        motor_rev=2.0 * math.pi / ls.motor_rad_per_joint_unit,
        ripple=_ripple_screen(ls, fit, asym),
        applied_peak=_applied_peak(ls, fit, nom_idim),
        back_emf_damping=ls.back_emf_damping,
    )
    if ls.closed_loop:
        # in closed loop a step's ringing is the loop's pole: the two-body resonance is read
        # from the frequency response of the plant, drive force to position
        fv = 0.5 * (asym.get("viscous_pos") + asym.get("viscous_neg"))
        sc = dataclasses.replace(
            sc,
            resonance=tuple(
                (x.frequency_hz, x.damping_ratio, x.motor_fraction, x.mass)
                for x in resonance_screen(
                    [(r.position, r.force) for r in fit],
                    fit[0].dt_s,
                    start.mass,
                    max(fv, 0.0),
                    sym.f_dyn_hz,
                    damping_motor=ls.back_emf_damping,
                    sensor_on_motor=ls.position_side == "motor",
                )
            ),
        )
    else:
        # the oscillation after the input's steps: the compliance's starts solve for the spring
        # and damper that ring so
        sc = dataclasses.replace(
            sc,
            ringing=ringing_screen(
                [(r.position, r.force) for r in fit], fit[0].dt_s, sc.mass / max(sc.viscous, 1e-12)
            ),
        )
    space = _Space(start, sc, bound)
    z_start = space.z_of(start)
    z_ref = _refine_nominal(ev, space, start, sym, p_fit, 2 * max_nfev)
    refined = space.params(z_ref)
    if ev.gap(refined, p_sel) <= ev.gap(start, p_sel):
        nominal, z_nom = refined, z_ref
    else:
        nominal, z_nom = start, z_start
        notes.append("the IDIM start scored better on the selection runs than its refinement")
    if ls.nominal_model:
        # the description's own nominal model is a second start; the selection runs decide
        described = params_from_mapping(
            dict(ls.nominal_model), f"{ls.path}: nominal_model", ls.back_emf_damping
        ).replace(effects={})
        space_d = _Space(described, sc, bound)
        z_d = _fit(ev, space_d, space_d.z_of(described), p_fit, 2 * max_nfev)
        from_described = space_d.params(z_d)
        if ev.gap(from_described, p_sel) < ev.gap(nominal, p_sel):
            nominal, z_nom, space = from_described, z_d, space_d
            notes.append("the fit from the description's nominal_model scored best on selection")
    at_nom = space.on_bound(z_nom)
    # the candidates start from the nominal fit and from the IDIM start: the output-error fit
    # bends its terms to mimic a missing effect (a clipped drive read as friction), the inverse
    # model on measured states much less
    z_bases = (z_nom, space.z_of(start))
    # candidates are judged on the fit and select runs together: an effect that only some runs
    # excite (a drive limit reached in the large steps) may miss the select runs altogether;
    # the per-parameter penalty and the confirmation on the test runs guard the in-sample part
    p_judge = p_fit + p_sel
    gap_judge0 = ev.gap(nominal, p_judge)
    results: list[CandidateFit] = []
    judged: dict[str, float] = {}
    fitted_z: dict[str, tuple[_Space, FloatArray]] = {}
    for name in names:
        eff = EFFECTS[name]
        if not eff.applies(sc):
            continue
        sp_e = _Space(nominal, sc, bound, eff)
        scored = []
        if name == "saturation":
            # the clipped drive's own inverse model: IDIM with the logged force clipped at
            # each trial limit (the motion shows what the drive gave), the limit kept that
            # leaves the least residual; its mass, friction and limit start the fit together
            found = _saturation_idim(ls, fit, sym)
            if found is not None:
                m_sat, lim = found
                z_b = sp_e.z_of(m_sat)
                ratio = m_sat.mass / sc.mass
                z = sp_e.clip(np.concatenate([z_b, [lim / (sc.force_peak * ratio)]]))
                r = ev.residual(sp_e.params(z), p_fit)
                scored.append((float(r @ r), z))
        if eff.idim_terms is not None:
            # an effect linear in (some of) its parameters: the inverse model with its columns
            # fits the nominal part and the effect together on measured states
            moving = tuple(r for r in fit if _moving(r, ls.position_quantum))
            for cols, to_z in eff.idim_terms(sc):
                a_e = idim(
                    ls, moving, "asymmetric", cols, f_dyn_hz=sym.f_dyn_hz, offset=sym.get("offset")
                )
                m_e = _start_model(ls, a_e, bound, sym.get("offset"))
                z = sp_e.clip(np.concatenate([sp_e.z_of(m_e), to_z(a_e, sc)]))
                r = ev.residual(sp_e.params(z), p_fit)
                scored.append((float(r @ r), z))
        on_nominal = []
        # the effect's starts see the mass of the nominal they join, as the fit does
        # (the compliance's starts from the ringing split it into two bodies)
        here = dataclasses.replace(sc, mass=nominal.mass)
        for z_e in eff.starts(here):
            z = sp_e.clip(np.concatenate([z_nom, z_e]))
            r = ev.residual(sp_e.params(z), p_fit)
            on_nominal.append((float(r @ r), z))
        measured: list[tuple[float, FloatArray]] = []
        for m_s in eff.measured_starts(here) if eff.measured_starts is not None else []:
            # a start that measured the mass too joins both nominal fits with that mass
            bases = [z_nom]
            if m_s.mass is not None:
                k_m = sp_e.z_of(nominal.replace(mass=m_s.mass))[0]
                bases = [np.concatenate([[k_m], z_b[1:]]) for z_b in z_bases]
            for z_b in bases:
                z = sp_e.clip(np.concatenate([z_b, m_s.z]))
                r = ev.residual(sp_e.params(z), p_fit)
                measured.append((float(r @ r), z))
        measured.sort(key=lambda t: t[0])
        on_nominal += measured
        on_nominal.sort(key=lambda t: t[0])
        scored += on_nominal
        # the best few effect starts again on the IDIM nominal (each start costs a simulation)
        for _, z_n in on_nominal[:3]:
            z = sp_e.clip(np.concatenate([z_bases[1], z_n[len(z_nom) :]]))
            r = ev.residual(sp_e.params(z), p_fit)
            scored.append((float(r @ r), z))
        scored.sort(key=lambda t: t[0])
        # an effect of several parameters (two bodies, a period) has a rough cost: the two best
        # starts are refitted and the better fit kept
        tries = scored[: 2 if eff.n_params(sc) >= 3 else 1]
        if eff.scale_index is not None and len(tries) == 2:
            # the second try at another scale of the effect (another resonance, another gap):
            # the two best starts are mostly neighbours in the same valley
            k0 = len(z_nom) + eff.scale_index
            other = [t for t in scored if abs(t[1][k0] - tries[0][1][k0]) > _SCALE_APART]
            if other:
                tries = [tries[0], other[0]]
        if measured and all(t is not measured[0] for t in tries):
            # the best start measured from the data (the ringing's pole) is refitted too: a
            # lightly damped resonance's cost is narrow, a start a little off ranks low
            tries = [*tries, measured[0]]
        # the fit kept is the one the select runs prefer: in-sample, the fit with more room
        # to bend (a dead zone and a refitted nominal part) always looks better
        z_fit = min(
            (_fit(ev, sp_e, z0, p_fit, max_nfev) for _, z0 in tries),
            key=lambda z1: ev.gap(sp_e.params(z1), p_sel),
        )
        fitted_z[name] = (sp_e, z_fit)
        p_c = sp_e.params(z_fit)
        g_sel = ev.gap(p_c, p_sel)
        g_judge = ev.gap(p_c, p_judge)
        judged[name] = g_judge
        k = eff.n_params(sc)
        results.append(
            CandidateFit(
                name=name,
                n_params=k,
                select_gap=g_sel,
                test_gap=ev.gap(p_c, p_test),
                fit_gap=ev.gap(p_c, p_fit),
                score=math.log(max(g_judge, 1e-300) / max(gap_judge0, 1e-300)) + _PENALTY * k,
                parameters=dict(p_c.effects[name]),
                params=p_c,
                at_bound=tuple(sp_e.on_bound(z_fit)),
            )
        )
    results.sort(key=lambda c: c.score)
    # Nested models: each candidate holds the nominal structure (its effect at zero). When the
    # nominal part of a leading candidate (the candidate without its effect), refitted as a
    # nominal model, fits the fit runs and the select runs better than the nominal fit, that
    # fit stopped short of its optimum and the effect would be credited with what the nominal
    # structure does alone: the better nominal is kept and every candidate is scored against
    # it. Better on the select runs too: in-sample alone, a refit always finds something.
    better = False
    g_fit0, g_sel0 = ev.gap(nominal, p_fit), ev.gap(nominal, p_sel)
    # The three leading candidates (was two): which candidate ranks second is fragile
    # (a better-fitted compliance took drive_lag's place on 7/03 and the better nominal was
    # missed); each kept nominal fits both run sets better, so more tries cannot make it worse.
    for c in [c for c in results if c.score < 0.0][:_NESTED_TRIES]:
        z0 = space.clip(space.z_of(c.params.replace(effects={})))
        z1 = _fit(ev, space, z0, p_fit, 2 * max_nfev)
        p1 = space.params(z1)
        g1_fit, g1_sel = ev.gap(p1, p_fit), ev.gap(p1, p_sel)
        if g1_fit < g_fit0 and g1_sel < g_sel0:
            nominal, z_nom, better = p1, z1, True
            g_fit0, g_sel0, gap_judge0 = g1_fit, g1_sel, ev.gap(p1, p_judge)
    if better:
        notes.append(
            "a candidate's nominal part, refitted alone, fitted better than the nominal fit: "
            "the nominal was refitted from it and the candidates scored against it"
        )
        results = sorted(
            (
                dataclasses.replace(
                    c,
                    score=math.log(max(judged[c.name], 1e-300) / max(gap_judge0, 1e-300))
                    + _PENALTY * c.n_params,
                )
                for c in results
            ),
            key=lambda c: c.score,
        )
        at_nom = space.on_bound(z_nom)
    # The selection done, the nominal model and the selected candidate are refitted on the fit
    # and select runs together (all the data not kept for the test), from their fits.
    p_all = p_fit + p_sel

    def refit_all(sp_r: _Space, z_r: FloatArray) -> PlantParams:
        # kept only if it fits the fit and select runs better than the fit-runs' model
        before = sp_r.params(z_r)
        after = sp_r.params(_fit(ev, sp_r, z_r, p_all, max_nfev))
        return after if ev.gap(after, p_all) <= ev.gap(before, p_all) else before

    nominal = refit_all(space, z_nom)
    if results:
        sp_c, z_c = fitted_z[results[0].name]
        p_c = refit_all(sp_c, z_c)
        results[0] = dataclasses.replace(
            results[0],
            params=p_c,
            parameters=dict(p_c.effects[results[0].name]),
            test_gap=ev.gap(p_c, p_test),
        )
    gap0_runs = ev.gaps(nominal, p_test)
    gap0 = float(math.sqrt(np.mean(np.square(gap0_runs))))

    def refit_nominal(runs: tuple[LogRun, ...]) -> PlantParams:
        # the output-error refinement again on synthetic runs, started from the model that made
        # them: the replicate holds the estimate's spread under the noise, not the failures of
        # a start (those the real fit shows as a gap above the floor, and the nested-model
        # check and the candidates answer them). Refitting by the whole procedure instead (the
        # IDIM starts, the choice on select, the refit on both) was measured: on a
        # clean closed-loop set its replicates' log sd was 0.57-0.78 (a bound 4x the floor's
        # median), a floor that would hide clear effects, so the procedure's starts are made
        # better instead (:func:`_refine_nominal`)
        s_sym = idim(ls, tuple(r for r in runs if _moving(r, ls.position_quantum)), "symmetric")
        s_bound, _ = _stuck_bound(ls, runs, s_sym.get("offset"))
        s_space = _Space(nominal, sc, s_bound)
        s_preps = tuple(
            _prepare(ls, r, cutoff, resolution, _RESIDUAL_POINTS // max(len(runs), 1)) for r in runs
        )
        z0 = s_space.clip(s_space.z_of(nominal))
        return s_space.params(_fit(ev, s_space, z0, s_preps, 2 * max_nfev))

    nf = noise_floor(
        ls,
        ev,
        nominal,
        p_test,
        cutoff,
        resolution,
        refit=(p_all, refit_nominal),
        noise_models=tuple(c.params for c in results[:2]),
    )
    chosen = results[0] if results else None
    verdict, corrected, gap1 = "unexplained", nominal, gap0
    floor = nf.floor
    if gap0 <= nf.bound:
        verdict = "none"
    elif (
        chosen is not None
        and chosen.score < 0.0
        and math.exp(chosen.score - _PENALTY * chosen.n_params) <= _MIN_GAIN
        and chosen.test_gap <= _named_test_ratio(nf) * gap0
    ):
        verdict, corrected, gap1 = chosen.name, chosen.params, chosen.test_gap
    regimes = _regimes(ls, ev, nominal, p_test, cutoff)
    if verdict == "unexplained":
        where = max(
            regimes,
            key=lambda r: float(r["share_of_residual"]) / max(float(r["share_of_samples"]), 1e-9),
        )
        tried = ", ".join(f"{c.name} ({c.score:+.2f})" for c in results) or "no candidate"
        notes.append(
            f"unexplained: the nominal test gap {gap0:.4g} {_metric(ls)[1]} is "
            f"{gap0 / max(floor, 1e-300):.1f}× the noise floor (its {nf.level:.0%} bound: "
            f"{nf.bound / max(floor, 1e-300):.2f}×); the residual is densest in "
            f"{where['regime']} ({100 * float(where['share_of_residual']):.0f} % of it in "
            f"{100 * float(where['share_of_samples']):.0f} % of the samples); tried: {tried}"
        )
        if chosen is not None and chosen.score < 0.0 and chosen.test_gap >= gap0:
            notes.append(f"{chosen.name} helped the selection runs but not the test runs")
        elif (
            chosen is not None
            and chosen.score < 0.0
            and math.exp(chosen.score - _PENALTY * chosen.n_params) <= _MIN_GAIN
        ):
            notes.append(
                f"{chosen.name} removed {100 * (1 - chosen.test_gap / max(gap0, 1e-300)):.0f} % "
                f"of the test gap; a named effect must remove at least "
                f"{100 * (1 - _named_test_ratio(nf)):.0f} % (the share it must remove on the "
                "fit and select runs, and more than the noise moves a gap)"
            )
    gap1_runs = ev.gaps(corrected, p_test)
    per_run = {
        pr.run.name: {"gap_before": g0, "gap_after": g1}
        for pr, g0, g1 in zip(p_test, gap0_runs, gap1_runs, strict=True)
    }
    ref_gap = ref_runs = None
    if score_model is not None:
        rg = ev.gaps(score_model, p_test)
        ref_gap = float(math.sqrt(np.mean(np.square(rg))))
        ref_runs = {pr.run.name: g for pr, g in zip(p_test, rg, strict=True)}
        for name, g in ref_runs.items():
            per_run[name]["reference_gap"] = g
    ident = Identification(
        dataset=str(ls.path),
        joint=ls.joint,
        kind=ls.kind,
        symmetric=sym,
        asymmetric=asym,
        model=nominal,
        at_bound=tuple(at_nom),
        notes=tuple(id_notes),
        elapsed_s=0.0,
    )
    metric, unit = _metric(ls)
    if at_nom:
        notes.append(f"the nominal fit ended on a bound: {', '.join(at_nom)}")
    return Verdict(
        dataset=str(ls.path),
        joint=ls.joint,
        kind=ls.kind,
        verdict=verdict,
        missing_effect=verdict,
        gap_metric=metric,
        gap_unit=unit,
        gap_before=gap0,
        gap_after=gap1,
        noise_floor=floor,
        noise_parts=nf.parts,
        noise=nf,
        nominal=nominal,
        corrected=corrected,
        candidates=tuple(results),
        fit_runs=tuple(r.name for r in fit),
        select_runs=tuple(r.name for r in sel),
        test_runs=tuple(r.name for r in test),
        per_run=per_run,
        regimes=regimes,
        identification=ident,
        reference_gap=ref_gap,
        reference_per_run=ref_runs,
        reference_model=score_model_name,
        at_bound=tuple(at_nom),
        elapsed_s=time.perf_counter() - t0,
        notes=tuple(notes),
    )
