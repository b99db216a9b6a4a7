"""Example joint-log data sets made by the project's own simulator (demo and tests).

:func:`make_example_dataset` writes a folder in the joint-log format: ten voltage steps (five per
sense, from just above the break-away voltage to about 7 V beyond it; start at rest, step on at
0.1 s, off at 62.5 % of the run), a slow triangle, a chirp (0.5 → 10 Hz) and random steps. The
voltage is logged with seeded noise and the angle is quantised by the encoder. The joint comes
from ``models/trailer_arm.yaml`` (table 7.1 friction), optionally perturbed at random and with
one hidden effect whose parameters are drawn at random within physically sensible ranges.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

from planner.errors import InputError
from planner.ident.logs import write_run
from planner.machines import load_arm
from planner.sim.joint import EFFECT_PARAMETERS, JointParams, simulate_joint

__all__ = ["ExampleDataset", "make_example_dataset", "random_effect_parameters"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ExampleDataset:
    """What was written: the folder, the true joint, and the hidden effect (None for none)."""

    path: Path
    params: JointParams
    effect: str | None
    effect_parameters: dict[str, float]


def random_effect_parameters(
    effect: str, params: JointParams, rng: np.random.Generator
) -> dict[str, float]:
    """Random SI parameters of ``effect`` for ``params``, large enough to matter.

    Ranges: Stribeck excess 30–60 % of the mean Coulomb level at 1–4 rad/s; ripple 15–35 % of
    Coulomb with 2–12 cycles/rev; backlash 0.4–1.2 rad at the motor; L/Ra 3–8 ms; joint-angle
    gravity 25–50 % of Coulomb; compliance resonance 8–20 Hz with damping ratio 0.05–0.15.
    """
    fc = 0.5 * (params.coulomb_pos_Nm - params.coulomb_neg_Nm)
    if effect == "stribeck":
        return {"excess_Nm": fc * rng.uniform(0.3, 0.6), "speed_rad_per_s": rng.uniform(1.0, 4.0)}
    if effect == "position_ripple":
        return {
            "amplitude_Nm": fc * rng.uniform(0.15, 0.35),
            "cycles_per_rev": float(rng.integers(2, 13)),
            "phase_rad": rng.uniform(0.0, 2.0 * math.pi),
        }
    if effect == "backlash":
        return {"gap_rad": rng.uniform(0.4, 1.2)}
    if effect == "armature_inductance":
        return {"inductance_H": params.Ra_ohm * rng.uniform(3e-3, 8e-3)}
    if effect == "gravity":
        return {
            "amplitude_Nm": fc * rng.uniform(0.25, 0.5),
            "phase_rad": rng.uniform(0.0, 2.0 * math.pi),
        }
    if effect == "joint_compliance":
        jm = params.motor_inertia_kg_m2
        j_red = jm * (params.inertia_kg_m2 - jm) / params.inertia_kg_m2
        w_n = 2.0 * math.pi * rng.uniform(8.0, 20.0)
        zeta = rng.uniform(0.05, 0.15)
        return {
            "stiffness_Nm_per_rad": j_red * w_n**2,
            "damping_Nm_s_per_rad": 2 * zeta * j_red * w_n,
        }
    raise InputError(f"unknown effect {effect!r}", f"known effects: {sorted(EFFECT_PARAMETERS)}")


def _break_voltages(p: JointParams) -> tuple[float, float]:
    """Smallest voltage that moves the joint from rest in each sense, V."""
    ra_km = p.Ra_ohm / p.Km_Nm_per_A
    # position-dependent load torques raise the break-away voltage wherever the joint rests
    extra = sum(
        float(p.effects[e]["amplitude_Nm"])
        for e in ("position_ripple", "gravity")
        if e in p.effects
    )
    up = (max(p.stiction_Nm, p.coulomb_pos_Nm) + p.gravity_torque_Nm + extra) * ra_km
    down = (p.gravity_torque_Nm - max(p.stiction_Nm, -p.coulomb_neg_Nm) - extra) * ra_km
    return up, down


def _voltage_programs(
    p: JointParams, dt: float, step_s: float, long_s: float, rng: np.random.Generator
) -> dict[str, FloatArray]:
    up, down = _break_voltages(p)
    span = 6.75
    centre = 0.5 * (up + down)
    half = 0.5 * (up - down)
    progs: dict[str, FloatArray] = {}
    n_step = round(step_s / dt) + 1
    t = np.arange(n_step) * dt
    on = (t >= 0.1 - 1e-9) & (t < 0.625 * step_s - 1e-9)
    for frac, tag in ((0.03, "025"), (0.1, "035"), (0.3, "050"), (0.6, "075"), (1.0, "100")):
        progs[f"step_p{tag}.csv"] = np.where(on, up + span * frac, 0.0)
        progs[f"step_n{tag}.csv"] = np.where(on, down - span * frac, 0.0)
    n_long = round(long_s / dt) + 1
    t = np.arange(n_long) * dt
    period = long_s / 2.0
    phase = (t / period) % 1.0
    tri = 4.0 * np.abs(phase - 0.5) - 1.0  # +1 → −1 → +1 per period
    progs["triangle.csv"] = centre - (half + 0.25 * span) * tri
    f0, f1 = 0.5, 10.0
    chirp_phase = 2.0 * math.pi * (f0 * t + 0.5 * (f1 - f0) / long_s * t**2)
    progs["chirp.csv"] = centre + (half + 0.5 * span) * np.sin(chirp_phase)
    rnd = np.empty(n_long)
    k = 0
    while k < n_long:
        hold = int(rng.uniform(0.2, 0.6) / dt)
        level = rng.uniform(-1.0, 1.0) * (half + 0.8 * span)
        rnd[k : k + hold] = 0.0 if rng.uniform() < 0.15 else centre + level
        k += hold
    progs["random_steps.csv"] = rnd
    return progs


def make_example_dataset(
    out_dir: str | Path,
    joint: str = "forearm",
    effect: str | None = None,
    seed: int = 7,
    *,
    perturb: bool = True,
    effect_parameters: Mapping[str, float] | None = None,
    step_run_s: float = 1.6,
    long_run_s: float = 8.0,
    voltage_noise_V: float = 0.02,
    dt_s: float = 1e-3,
) -> ExampleDataset:
    """Write a joint-log data set of ``joint`` of the trailer arm made by our simulator.

    Args:
        out_dir: folder to create (must not exist or be empty).
        joint: ``shoulder``, ``upper_arm`` or ``forearm``.
        effect: a name of :data:`planner.sim.joint.EFFECT_PARAMETERS` to hide in the data, or
            None.
        seed: seeds everything random (perturbation, effect parameters, programs, noise).
        perturb: scale friction by U(0.9, 1.1) and inertia by U(0.85, 1.15) at random; off, the
            joint has exactly table 7.1's friction and the model's inertia.
        effect_parameters: the effect's SI parameters (default: drawn at random).
        step_run_s, long_run_s: lengths of the step runs and of the long runs, s.
        voltage_noise_V: standard deviation of the logged-voltage noise, V.
        dt_s: sample period, s.

    Raises:
        InputError: an unknown joint or effect, or a folder that already holds files.
    """
    out = Path(out_dir)
    if out.exists() and any(out.iterdir()):
        raise InputError(f"{out} already exists and is not empty", "choose a new folder")
    rng = np.random.default_rng(seed)
    arm = load_arm("trailer_arm")
    params = JointParams.from_arm(arm, joint)
    if perturb:
        f = rng.uniform(0.9, 1.1, 5)
        params = params.replace(
            coulomb_pos_Nm=params.coulomb_pos_Nm * float(f[0]),
            coulomb_neg_Nm=params.coulomb_neg_Nm * float(f[1]),
            viscous_pos_Nm_s_per_rad=params.viscous_pos_Nm_s_per_rad * float(f[2]),
            viscous_neg_Nm_s_per_rad=params.viscous_neg_Nm_s_per_rad * float(f[3]),
            stiction_Nm=params.stiction_Nm * float(f[4]),
            inertia_kg_m2=params.inertia_kg_m2 * float(rng.uniform(0.85, 1.15)),
        )
    eff_pars: dict[str, float] = {}
    if effect is not None:
        eff_pars = (
            dict(effect_parameters)
            if effect_parameters is not None
            else random_effect_parameters(effect, params, rng)
        )
        changes: dict[str, object] = {"effects": {effect: eff_pars}}
        if effect == "stribeck":
            fc = 0.5 * (params.coulomb_pos_Nm - params.coulomb_neg_Nm)
            changes["stiction_Nm"] = max(params.stiction_Nm, fc + eff_pars["excess_Nm"])
        params = params.replace(**changes)
    progs = _voltage_programs(params, dt_s, step_run_s, long_run_s, rng)
    j = arm.joint(joint)
    travel = (j.upper.v - j.lower.v) * params.motor_rad_per_joint_unit
    centre = 0.5 * (j.upper.v + j.lower.v) * params.motor_rad_per_joint_unit
    out.mkdir(parents=True, exist_ok=True)
    for k, (name, volts) in enumerate(progs.items()):
        start = centre + rng.uniform(-0.25, 0.25) * travel
        res = simulate_joint(
            params,
            volts,
            dt_s,
            initial_angle_rad=float(start),
            voltage_noise_V=voltage_noise_V,
            seed=seed * 1000 + k,
        )
        write_run(out / name, res.time_s, res.voltage_measured_V, res.motor_angle_measured_rad)
    manifest = {
        "joint": joint,
        "description": (
            f"made by planner.ident.example (seed {seed}, hidden effect: {effect or 'none'}); "
            "single joint, others locked; voltage with noise, angle from the motor encoder"
        ),
        "motor": {
            "Km_Nm_per_A": round(params.Km_Nm_per_A, 6),
            "Kb_V_s_per_rad": round(params.Kb_V_s_per_rad, 6),
            "Ra_ohm": params.Ra_ohm,
            "J_rotor_kg_m2": float(f"{j.motor.J_rotor_kg_m2.v:.5g}"),
        },
        "transmission": {
            "kind": j.transmission.kind,
            "ratio": float(f"{params.motor_rad_per_joint_unit:.6g}"),
        },
        "encoder_counts_per_motor_rev": int(params.encoder_counts_per_rev),
        "sample_period_s": dt_s,
        "runs": list(progs),
    }
    (out / "dataset.yaml").write_text(yaml.safe_dump(manifest, sort_keys=False), encoding="utf-8")
    return ExampleDataset(out, params, effect, eff_pars)


# --------------------------------------------------------------------------- random cases

TRAILER_JOINTS: tuple[str, ...] = ("shoulder", "upper_arm", "forearm")
"""Joints of the trailer arm the random cases are drawn for."""

DETECTABILITY_MIN = 8.0
"""A hidden effect is drawn only if it moves the predicted motor angle by at least this many
times the measurement floor (see :func:`effect_detectability`)."""

_STEP_FRACTIONS = (0.25, 0.35, 0.5, 0.75, 1.0)
_G = 9.80665


@dataclass(frozen=True)
class RandomCase:
    """One random data set of the robustness sweep (made by :func:`draw_case`).

    Attributes:
        joint: trailer-arm joint.
        effect: the hidden effect, or None.
        seed: the seed it was drawn from.
        params: the true joint (motor constants, friction, inertia, the effect).
        effect_parameters: the hidden effect's SI parameters (empty for none).
        programs: voltage program of each run, file name → shape (n,), V (applied, noise-free).
        start_angles_rad: initial motor angle of each run, rad.
        voltage_noise_V: standard deviation of the logged-voltage noise, V.
        detectability: the effect's influence over the measurement floor (0 for none).
        draws: how many effect draws it took to pass the detectability criterion.
    """

    joint: str
    effect: str | None
    seed: int
    params: JointParams
    effect_parameters: dict[str, float]
    programs: dict[str, FloatArray]
    start_angles_rad: dict[str, float]
    voltage_noise_V: float
    detectability: float
    draws: int


def _format_programs(
    dt: float,
    step_s: float,
    long_s: float,
    rng: np.random.Generator,
    v_top: float,
) -> dict[str, FloatArray]:
    """The joint-log format's run set with its largest step at ``v_top``, V.

    Steps at 25/35/50/75/100 % of V_top in both senses (on at 0.1 s, off at 62.5 % of the
    run); a triangle of ±0.45·V_top, period half the run; a chirp of ±0.6·V_top from 0.2 to
    12 Hz; random steps (holds 0.05–0.6 s, levels within ±0.9·V_top, some at 0 V).
    """
    progs: dict[str, FloatArray] = {}
    n_step = round(step_s / dt) + 1
    t = np.arange(n_step) * dt
    on = (t >= 0.1 - 1e-9) & (t < 0.625 * step_s - 1e-9)
    for frac in _STEP_FRACTIONS:
        tag = f"{round(100 * frac):03d}"
        progs[f"step_p{tag}.csv"] = np.where(on, frac * v_top, 0.0)
        progs[f"step_n{tag}.csv"] = np.where(on, -frac * v_top, 0.0)
    n_long = round(long_s / dt) + 1
    t = np.arange(n_long) * dt
    phase = (t / (0.5 * long_s)) % 1.0
    tri = np.where(phase < 0.25, 4 * phase, np.where(phase < 0.75, 2 - 4 * phase, 4 * phase - 4))
    progs["triangle.csv"] = 0.45 * v_top * tri
    f0, f1 = 0.2, 12.0
    chirp_phase = 2.0 * math.pi * (f0 * t + 0.5 * (f1 - f0) / long_s * t**2)
    progs["chirp.csv"] = 0.6 * v_top * np.sin(chirp_phase)
    rnd = np.empty(n_long)
    k = 0
    while k < n_long:
        hold = max(1, int(rng.uniform(0.05, 0.6) / dt))
        rnd[k : k + hold] = 0.0 if rng.uniform() < 0.12 else rng.uniform(-0.9, 0.9) * v_top
        k += hold
    progs["random_steps.csv"] = rnd
    return progs


def _random_joint(joint: str, rng: np.random.Generator) -> JointParams:
    """Table 7.1's joint with motor constants and friction varied by ±25 % and the inertia of a
    random locked configuration and payload (0 to the 50 lb capacity), ±20 % for the links."""
    from planner.dynamics import RigidBody

    arm = load_arm("trailer_arm")
    names = [j.name for j in arm.joints]
    if joint not in names:
        raise InputError(f"trailer_arm has no joint {joint!r}", f"joints are {names}")
    idx = names.index(joint)
    base = JointParams.from_arm(arm, joint)
    q_rest = np.array([rng.uniform(j.lower.v, j.upper.v) for j in arm.joints])
    payload = float(rng.uniform(0.0, arm.payload.capacity_kg.v))
    body = RigidBody(arm, payload_kg=payload)
    ratio = base.motor_rad_per_joint_unit
    links = float(rng.uniform(0.8, 1.2))
    m_ii = float(body.mass_matrix(q_rest)[idx, idx]) * links
    g_i = float(body.gravity(q_rest)[idx]) * links
    j_motor = (base.rotor_inertia_kg_m2 or 0.0) * float(rng.uniform(0.8, 1.2))
    f = rng.uniform(0.75, 1.25, 7)
    km = base.Km_Nm_per_A * float(f[0])
    c_pos = base.coulomb_pos_Nm * float(f[2])
    c_neg = base.coulomb_neg_Nm * float(f[3])
    return base.replace(
        Km_Nm_per_A=km,
        Kb_V_s_per_rad=km * float(rng.uniform(0.97, 1.03)),  # SI: Kb ≈ Km for a DC motor
        Ra_ohm=base.Ra_ohm * float(f[1]),
        inertia_kg_m2=j_motor + m_ii / ratio**2,
        rotor_inertia_kg_m2=j_motor,
        coulomb_pos_Nm=c_pos,
        coulomb_neg_Nm=c_neg,
        viscous_pos_Nm_s_per_rad=base.viscous_pos_Nm_s_per_rad * float(f[4]),
        viscous_neg_Nm_s_per_rad=base.viscous_neg_Nm_s_per_rad * float(f[5]),
        stiction_Nm=0.5 * (c_pos - c_neg) * float(rng.uniform(0.95, 1.1)),
        gravity_torque_Nm=g_i / ratio,
        effects={},
    )


def _slope_gravity(joint: str, rng: np.random.Generator, ratio: float) -> dict[str, float]:
    """``gravity`` of the trailer parked on a slope of 1–10° in a random direction: the
    horizontal part of g acting on the links beyond the joint (pinocchio, arm locked at the
    middle of the other joints' travel, sampler mounted), at the motor shaft."""
    from planner.dynamics import RigidBody

    tilt = math.radians(float(rng.uniform(1.0, 10.0)))
    head = float(rng.uniform(0.0, 2.0 * math.pi))
    g_vec = [
        _G * math.sin(tilt) * math.cos(head),
        _G * math.sin(tilt) * math.sin(head),
        -_G * math.cos(tilt),
    ]
    arm = load_arm("trailer_arm", {"gravity_m_per_s2": {"value": g_vec, "source": "slope"}})
    names = [j.name for j in arm.joints]
    idx = names.index(joint)
    body = RigidBody(arm)
    q = np.array([0.5 * (j.lower.v + j.upper.v) for j in arm.joints])
    vals = []
    for qi in (0.0, 0.5 * math.pi):
        q[idx] = qi
        vals.append(float(body.gravity(q)[idx]) / ratio)
    b, a = vals  # τ(q) = a·sin q + b·cos q (+ the level-ground part, 0 for a vertical axis)
    return {"amplitude_Nm": math.hypot(a, b), "phase_rad": math.atan2(b, a)}


def _draw_effect(
    effect: str, p: JointParams, joint: str, rng: np.random.Generator, v_typ: float
) -> dict[str, float]:
    """Physically plausible parameters of ``effect`` (ranges in :func:`draw_case`)."""
    fc = 0.5 * (p.coulomb_pos_Nm - p.coulomb_neg_Nm)
    if effect == "stribeck":
        v_lo, v_hi = 1.0, max(1.5, 0.2 * v_typ)
        return {
            "excess_Nm": fc * float(rng.uniform(0.2, 0.8)),
            "speed_rad_per_s": float(math.exp(rng.uniform(math.log(v_lo), math.log(v_hi)))),
        }
    if effect == "position_ripple":
        return {
            "amplitude_Nm": fc * float(rng.uniform(0.1, 0.4)),
            "cycles_per_rev": float(rng.integers(1, 31)),
            "phase_rad": float(rng.uniform(0.0, 2.0 * math.pi)),
        }
    if effect == "backlash":
        return {"gap_rad": float(rng.uniform(0.05, 1.5))}
    if effect == "armature_inductance":
        return {"inductance_H": p.Ra_ohm * float(rng.uniform(0.5e-3, 10e-3))}
    if effect == "gravity":
        return _slope_gravity(joint, rng, p.motor_rad_per_joint_unit)
    if effect == "joint_compliance":
        jm = p.motor_inertia_kg_m2
        j_red = jm * (p.inertia_kg_m2 - jm) / p.inertia_kg_m2
        if joint == "shoulder":  # screw, nut and column, axial N/m → motor side
            k_axial = math.exp(rng.uniform(math.log(2e6), math.log(5e7)))
            k = k_axial / p.motor_rad_per_joint_unit**2
        else:  # harmonic drive flexspline, N·m/rad at the joint → motor side
            k = math.exp(rng.uniform(math.log(3e3), math.log(5e4))) / p.motor_rad_per_joint_unit**2
        zeta = float(rng.uniform(0.03, 0.2))
        return {"stiffness_Nm_per_rad": k, "damping_Nm_s_per_rad": 2 * zeta * math.sqrt(k * j_red)}
    raise InputError(f"unknown effect {effect!r}", f"known effects: {sorted(EFFECT_PARAMETERS)}")


def _with_effect(p: JointParams, effect: str, pars: Mapping[str, float]) -> JointParams:
    changes: dict[str, object] = {"effects": {effect: dict(pars)}}
    if effect == "stribeck":
        fc = 0.5 * (p.coulomb_pos_Nm - p.coulomb_neg_Nm)
        changes["stiction_Nm"] = max(p.stiction_Nm, fc + pars["excess_Nm"])
    return p.replace(**changes)


def effect_detectability(
    nominal: JointParams,
    with_effect: JointParams,
    programs: Mapping[str, FloatArray],
    starts: Mapping[str, float],
    dt_s: float,
    voltage_noise_V: float,
    horizon_s: float = 0.5,
) -> float:
    """How far an effect moves the predicted motor angle, over the measurement floor.

    Influence: the RMS over the runs (each weighted equally) of the motor-angle difference
    between the joint with the effect and the same joint without it, the latter restarted from
    the former's state every ``horizon_s`` (the prediction the discrepancy gap scores).
    Floor: the RMS quantisation error of one count, q/√12, combined with the RMS angle the
    logged-voltage noise moves the nominal joint by over the same horizon (its white noise of
    σ_V integrated through the motor's first-order response). Both are computed from the
    model, noise-free; the ratio is returned.
    """
    from planner.sim.joint import run_kernel_windows

    q = 2.0 * math.pi / nominal.encoder_counts_per_rev
    b = nominal.Km_Nm_per_A * nominal.Kb_V_s_per_rad / nominal.Ra_ohm
    # angle noise of a first-order joint driven by white voltage noise (sample-and-hold), over
    # the horizon: σ_θ² ≈ (Km/Ra·σ_V)²·dt·T / b² for T ≫ I/b
    sigma_volts = (nominal.Km_Nm_per_A / nominal.Ra_ohm) * voltage_noise_V
    sigma_angle = sigma_volts / b * math.sqrt(dt_s * horizon_s / 3.0)
    floor = math.hypot(q / math.sqrt(12.0), sigma_angle)
    packed_eff = with_effect.pack()
    packed_nom = nominal.pack()
    n_eff = with_effect.substeps_for(dt_s)
    n_nom = nominal.substeps_for(dt_s)
    rms = []
    for name, volts in programs.items():
        x0 = np.array([starts[name], 0.0, 0.0, starts[name], 0.0])
        n = volts.size
        step = max(1, round(horizon_s / dt_s))
        idx = np.arange(0, n, step, dtype=np.int64)
        truth = run_kernel_windows(packed_eff, volts, dt_s, n_eff, idx[:1], x0[None, :])
        x0s = np.column_stack(
            [truth[idx, 0], truth[idx, 1], np.zeros(idx.size), truth[idx, 0], truth[idx, 1]]
        )
        pred = run_kernel_windows(packed_nom, volts, dt_s, n_nom, idx, x0s)
        rms.append(float(np.sqrt(np.mean((pred[:, 0] - truth[:, 0]) ** 2))))
    return float(math.sqrt(np.mean(np.square(rms)))) / floor


def draw_case(
    joint: str,
    effect: str | None,
    seed: int,
    *,
    step_run_s: float = 1.6,
    long_run_s: float = 8.0,
    dt_s: float = 1e-3,
    min_detectability: float = DETECTABILITY_MIN,
    max_draws: int = 40,
) -> RandomCase:
    """Draw one random data set of the robustness sweep (seeded; nothing else random).

    The joint: table 7.1's with Km, Ra, each friction term and J_rotor varied by ±25 %
    (Kb = Km ± 3 %), load inertia and TR·G from pinocchio at a random locked configuration and
    payload (0–50 lb) with the link values ±20 %. The logged voltage carries white noise of
    σ = 10–40 mV; the encoder has 400 counts/rev. Effect ranges (physical first):

    - ``stribeck``: break-away 20–80 % above Coulomb; Stribeck speed log-uniform from 1 rad/s
      (twice the speed resolution of one count over the 31 ms velocity filter) to a fifth of
      the median steady step speed (above it the term is a Coulomb/viscous change).
    - ``position_ripple``: 10–40 % of Coulomb, 1–30 cycles per motor revolution, any phase.
    - ``backlash``: 0.05–1.5 rad at the motor (0.5–15 mrad at the joint).
    - ``armature_inductance``: L/Ra 0.5–10 ms.
    - ``gravity``: the trailer on a slope of 1–10° in any direction (pinocchio: the horizontal
      part of g on the links and sampler); not drawn for the shoulder, a vertical screw, whose
      load on a slope is constant (raises InputError).
    - ``joint_compliance``: harmonic drive 3·10³–5·10⁴ N·m/rad at the joint, or screw + column
      2·10⁶–5·10⁷ N/m; damping ratio 0.03–0.2.

    Each draw is kept only if :func:`effect_detectability` ≥ ``min_detectability`` (an effect
    below the noise and quantisation floor cannot be detected and is not drawn); up to
    ``max_draws`` draws.

    Raises:
        InputError: an unknown joint or effect, gravity on the shoulder, or no detectable draw.
    """
    if effect is not None and effect not in EFFECT_PARAMETERS:
        raise InputError(f"unknown effect {effect!r}", f"known: {sorted(EFFECT_PARAMETERS)}")
    if effect == "gravity" and joint == "shoulder":
        raise InputError(
            "gravity (periodic in joint angle) is not drawn for the shoulder",
            "a slope leaves the vertical screw's load constant: it is TR·G, already nominal",
        )
    codes = [*TRAILER_JOINTS, *sorted(EFFECT_PARAMETERS)]
    jcode = codes.index(joint) if joint in codes else -1
    ecode = codes.index(effect) if effect is not None else 99
    rng = np.random.default_rng([seed, jcode + 1, ecode + 1])
    nominal = _random_joint(joint, rng)
    noise = float(rng.uniform(0.01, 0.04))
    arm = load_arm("trailer_arm")
    j = arm.joint(joint)
    ratio = nominal.motor_rad_per_joint_unit
    lo, hi = j.lower.v * ratio, j.upper.v * ratio
    # V_top: the smallest step 1.15–2.4 × the larger break-away voltage (of the joint with its
    # effect: an experimenter steps above the dead band), below 80–95 % of the motor's V_max
    margin = float(rng.uniform(1.15, 2.4))
    v_cap = j.motor.V_max_V.v * float(rng.uniform(0.8, 0.95))
    prog_seed = int(rng.integers(0, 2**63))  # the same random-step program for every draw

    def programs_for(p: JointParams) -> tuple[dict[str, FloatArray], float]:
        up, down = _break_voltages(p)
        v_top = min(max(abs(up), abs(down)) / _STEP_FRACTIONS[0] * margin, v_cap)
        prog_rng = np.random.default_rng(prog_seed)
        progs = _format_programs(dt_s, step_run_s, long_run_s, prog_rng, v_top)
        return progs, v_top

    programs, v_top = programs_for(nominal)
    starts = {name: float(rng.uniform(lo, hi) * 0.5 + 0.25 * (lo + hi)) for name in programs}
    if effect is None:
        return RandomCase(joint, None, seed, nominal, {}, programs, starts, noise, 0.0, 0)
    b_tot = nominal.Km_Nm_per_A * nominal.Kb_V_s_per_rad / nominal.Ra_ohm
    km_ra = nominal.Km_Nm_per_A / nominal.Ra_ohm
    fc = 0.5 * (nominal.coulomb_pos_Nm - nominal.coulomb_neg_Nm)
    speeds = [max(km_ra * f * v_top - fc, 0.0) / b_tot for f in _STEP_FRACTIONS]
    v_typ = float(np.median(speeds))
    for draw in range(1, max_draws + 1):
        pars = _draw_effect(effect, nominal, joint, rng, v_typ)
        true = _with_effect(nominal, effect, pars)
        programs, _ = programs_for(true)
        det = effect_detectability(nominal, true, programs, starts, dt_s, noise)
        if det >= min_detectability:
            return RandomCase(joint, effect, seed, true, pars, programs, starts, noise, det, draw)
    raise InputError(
        f"no detectable {effect} on {joint} in {max_draws} draws (seed {seed})",
        f"lower min_detectability (now {min_detectability})",
    )


def write_case(case: RandomCase, out_dir: str | Path) -> ExampleDataset:
    """Write ``case`` as a joint-log data set folder (noise seeded from the case's seed).

    Raises:
        InputError: a folder that already holds files.
    """
    out = Path(out_dir)
    if out.exists() and any(out.iterdir()):
        raise InputError(f"{out} already exists and is not empty", "choose a new folder")
    out.mkdir(parents=True, exist_ok=True)
    p = case.params
    dt = 1e-3
    rng = np.random.default_rng([case.seed, 17])
    written = []
    for name, volts in case.programs.items():
        res = simulate_joint(
            p,
            volts,
            dt,
            initial_angle_rad=case.start_angles_rad[name],
            voltage_noise_V=case.voltage_noise_V,
            seed=int(rng.integers(0, 2**31)),
        )
        if np.ptp(res.motor_angle_measured_rad) <= 0.0:
            continue  # the joint never left its dead band: an experimenter drops the run
        written.append(name)
        write_run(out / name, res.time_s, res.voltage_measured_V, res.motor_angle_measured_rad)
    kind = "ball_screw" if case.joint == "shoulder" else "harmonic_drive"
    transmission: dict[str, object] = {"kind": kind}
    if kind == "ball_screw":
        transmission["lead_m_per_rev"] = float(f"{2.0 * math.pi / p.motor_rad_per_joint_unit:.6g}")
    else:
        transmission["ratio"] = float(f"{p.motor_rad_per_joint_unit:.6g}")
    manifest = {
        "joint": case.joint,
        "description": "random case of benchmarks/discrepancy_robustness.py",
        "motor": {
            "Km_Nm_per_A": round(p.Km_Nm_per_A, 6),
            "Kb_V_s_per_rad": round(p.Kb_V_s_per_rad, 6),
            "Ra_ohm": round(p.Ra_ohm, 6),
            "J_rotor_kg_m2": float(f"{p.rotor_inertia_kg_m2 or 0.0:.5g}"),
        },
        "transmission": transmission,
        "encoder_counts_per_motor_rev": int(p.encoder_counts_per_rev),
        "sample_period_s": dt,
        "runs": written,
    }
    (out / "dataset.yaml").write_text(yaml.safe_dump(manifest, sort_keys=False), encoding="utf-8")
    return ExampleDataset(out, p, case.effect, dict(case.effect_parameters))
