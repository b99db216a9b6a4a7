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
        table = np.column_stack([res.time_s, res.voltage_measured_V, res.motor_angle_measured_rad])
        np.savetxt(
            out / name,
            table,
            delimiter=",",
            fmt=("%.4f", "%.4f", "%.6f"),
            header="time_s,voltage_V,motor_angle_rad",
            comments="",
        )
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
