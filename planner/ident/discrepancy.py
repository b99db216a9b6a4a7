"""The old-format discrepancy API: :func:`diagnose_dataset` on a :class:`JointDataset`, the
arm-model checks (:func:`load_check`) and the corrected model (:func:`corrected_model_document`).

One data set has one answer: :func:`diagnose_dataset` reads the data set as a description
(:func:`planner.ident.description.logset_of_dataset`) and runs the one workflow,
:func:`planner.ident.verdict.diagnose_logset` (fit / select / test split, noise floor, candidates
of :mod:`planner.ident.models`), as ``planner discrepancy`` does; the answer is given back in the
arm model's motor-side units and the effect names of :mod:`planner.ident.effects`
(:data:`EFFECT_OF_CANDIDATE`). :func:`simulate_run` is the motor-side prediction the plots show.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from pydantic import JsonValue
from scipy.signal import savgol_filter

from planner.errors import InputError
from planner.ident.bridge import as_discrepancy_result, joint_params_of
from planner.ident.description import logset_of_dataset
from planner.ident.discrepancy_result import CandidateResult, DiscrepancyResult, RegimeStat
from planner.ident.logs import JointDataset, Run
from planner.ident.verdict import diagnose_logset
from planner.sim.joint import JointParams, run_kernel_windows

__all__ = [
    "EFFECT_OF_CANDIDATE",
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
]

FloatArray = NDArray[np.float64]

HORIZON_S = 0.5
"""Prediction horizon of :func:`simulate_run`, s: it restarts from the measured state this often."""
GAP_METRIC = (
    "RMS position error, rad at the joint, of the simulation restarted from the measured "
    f"position and speed every {HORIZON_S} s; each test run weighted equally"
)
EFFECT_OF_CANDIDATE = {
    "stribeck": "stribeck",
    "position_ripple": "position_ripple",
    "backlash": "backlash",
    "armature_inductance": "drive_lag",
    "gravity": "gravity",
    "joint_compliance": "compliance",
}
"""Each old-format effect name (:data:`planner.ident.effects.EFFECT_NAMES`, the arm model's
``effects`` keys) → the workflow's candidate (:data:`planner.ident.models.EFFECTS`) that fits it
(a drive lag on a voltage drive is the armature's L/Ra pole)."""
_CANDIDATE_OF_EFFECT = {v: k for k, v in EFFECT_OF_CANDIDATE.items()}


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


# --------------------------------------------------------------------------- workflow


def _base_params(ds: JointDataset, model: JointParams | None) -> JointParams:
    """The motor-side joint the answer is written into: ``model`` with the data set's motor
    constants (or, without a model, the data set's motor alone)."""
    m = ds.motor
    jm = m.J_rotor_kg_m2
    if model is None:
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
            motor_rad_per_joint_unit=ds.motor_rad_per_joint_unit or 1.0,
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


def diagnose_dataset(
    ds: JointDataset,
    model: JointParams | None = None,
    *,
    candidates: tuple[str, ...] | None = None,
    max_nfev: int = 12,
) -> DiscrepancyResult:
    """The discrepancy workflow on an old-format data set: the same answer as ``planner
    discrepancy`` (:func:`planner.ident.verdict.diagnose_logset`), in motor-side units.

    Args:
        ds: the data set.
        model: the arm model's joint the answer is written into (e.g. ``JointParams.from_arm``;
            its motor constants are replaced by the data set's); it does not start the fit, which
            starts from the data (IDIM). None: the data set's motor alone.
        candidates: old-format effect names to try (:data:`EFFECT_OF_CANDIDATE`; default: all).
        max_nfev: least-squares iterations per fit (each costs one simulation per parameter).

    Raises:
        DatasetError: the runs cannot be split, or none of the fit runs moves.
        InputError: an unknown candidate name.
    """
    names = tuple(EFFECT_OF_CANDIDATE) if candidates is None else candidates
    for name in names:
        if name not in EFFECT_OF_CANDIDATE:
            raise InputError(f"unknown candidate {name!r}", f"known: {sorted(EFFECT_OF_CANDIDATE)}")
    v = diagnose_logset(
        logset_of_dataset(ds),
        candidates=tuple(EFFECT_OF_CANDIDATE[name] for name in names),
        max_nfev=max_nfev,
    )
    base = _base_params(ds, model)
    res, _ = as_discrepancy_result(v, ds, base)
    n = ds.motor_rad_per_joint_unit or 1.0
    results = []
    for rank, c in enumerate(v.candidates, start=1):
        jp, _ = joint_params_of(c.params, res.nominal, n)
        old = _CANDIDATE_OF_EFFECT[c.name]
        results.append(
            CandidateResult(
                name=old,
                n_params=c.n_params,
                held_out_gap=c.test_gap,
                fit_gap=c.fit_gap,
                score=c.score,
                diagnosis_rank=rank,
                parameters=dict(jp.effects.get(old, {})),
                params=jp,
            )
        )
    named = _CANDIDATE_OF_EFFECT.get(v.verdict, v.verdict)
    return dataclasses.replace(
        res,
        missing_effect=named,
        candidates=tuple(results),
        ranking=tuple(c.name for c in results),
        indicators={"noise_floor": v.noise_floor, "noise_floor_bound": v.noise.bound},
        notes=v.notes,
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
