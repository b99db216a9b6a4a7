"""Held-out cases: a rig, one hidden effect (or none), the sensing conditions and the runs.

A case is drawn from a seeded generator: the rig's unit values (:func:`heldout.rigs.draw_rig`),
the effect's parameters from the ranges below, the sample period, the encoder, the noise, the
file and column names. The ranges are chosen so the effect is physically plausible for the rig
and visible above the encoder and input noise of the runs (otherwise ``none`` would be the right
answer); they are not chosen from the project's candidates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import profiles as pr
from .rigs import Rig, draw_rig, gravity_of_shoulder
from .sim import Controller, Friction, Plant, Sensor

__all__ = ["ACCEPTED", "CASE_TABLE", "Case", "RunPlan", "draw_case", "draw_cases"]

FloatArray = NDArray[np.float64]

# (effect, rig, input kind, closed loop)
CASE_TABLE: list[tuple[str, str, str, bool]] = [
    ("none", "forearm", "voltage", False),
    ("none", "emps", "force", True),
    ("none", "upper_arm", "current", True),
    ("stribeck", "forearm", "voltage", False),
    ("stribeck", "upper_arm", "current", True),
    ("asymmetric_friction", "upper_arm", "voltage", False),
    ("asymmetric_friction", "emps", "force", True),
    ("speed_dependent_viscous", "emps", "force", True),
    ("input_offset", "emps", "force", True),
    ("input_offset", "forearm", "voltage", False),
    ("gain_error", "upper_arm", "voltage", False),
    ("drive_saturation", "forearm", "voltage", False),
    ("drive_saturation", "direct", "torque", True),
    ("backlash", "forearm", "voltage", False),
    ("backlash", "upper_arm", "current", True),
    ("joint_compliance", "upper_arm", "voltage", False),
    ("joint_compliance", "emps", "force", True),
    ("gravity", "forearm", "voltage", False),
    ("gravity", "shoulder", "voltage", False),
    ("torque_ripple", "forearm", "voltage", False),
    ("armature_inductance", "upper_arm", "voltage", False),
    ("armature_inductance", "forearm", "voltage", True),
]

# Names a tool may give for each hidden effect. Beyond the effect's own names, an answer is
# accepted only where the data cannot tell them apart (justified in README.md, "Equivalences"):
# - an input offset and a constant gravity force are one constant force on the joint; the
#   issue's nominal inverse model already holds "+ offset", so ``none`` is right for them;
# - asymmetric Coulomb friction is symmetric Coulomb + a constant force while moving, and the
#   break-away levels shift the same way; the nominal model is sense-dependent
#   (Fv±, Fc±), so ``none`` is right there too. Where the viscous asymmetry is hidden under a
#   voltage drive's back-EMF damping (``asymmetric_friction`` on a voltage rig) an offset is
#   the same model.
ACCEPTED: dict[str, tuple[str, ...]] = {
    "none": ("none",),
    "stribeck": ("stribeck",),
    "asymmetric_friction": ("asymmetric_friction", "none"),
    "speed_dependent_viscous": ("speed_viscous", "speed_dependent_viscous", "quadratic_viscous"),
    "input_offset": ("input_offset", "offset", "none"),
    "gain_error": ("input_gain", "gain_error", "drive_gain"),
    "drive_saturation": ("saturation", "drive_saturation"),
    "backlash": ("backlash",),
    "joint_compliance": ("compliance", "joint_compliance"),
    "gravity": ("gravity",),
    "torque_ripple": ("position_ripple", "torque_ripple", "ripple"),
    "armature_inductance": ("armature_inductance", "inductance"),
}
_ACCEPTED_EXTRA: dict[tuple[str, str], tuple[str, ...]] = {
    ("gravity", "shoulder"): ("input_offset", "offset", "none"),  # constant: an offset
    ("asymmetric_friction", "upper_arm"): ("input_offset", "offset"),  # Fv asymmetry invisible
}
# On a voltage drive the only lag between the logged voltage and the torque is the armature's
# L/R: a tool's first-order "drive lag" there is the inductance under another name.
_ACCEPTED_BY_DRIVE: dict[tuple[str, str], tuple[str, ...]] = {
    ("armature_inductance", "voltage"): ("drive_lag",),
}


@dataclass
class RunPlan:
    """One run to simulate and write.

    Attributes:
        file: operator-style file name (``.csv`` or ``.mat``).
        kind: what the run is (for the reader of truth.json).
        n: samples simulated, including the ``record_from`` not written.
        record_from: first written sample (> 0: the recording starts mid-motion).
        command: open-loop command, or the pulses added to the controller output, shape (n,), V.
        reference: closed-loop reference offsets from the start position, shape (n,), sensor
            units, or ``None``.
        theta0_rad: initial motor angle.
        time0_s: clock at the first simulated sample.
    """

    file: str
    kind: str
    n: int
    record_from: int
    command: FloatArray | None
    reference: FloatArray | None
    theta0_rad: float
    time0_s: float


@dataclass
class Case:
    """One held-out data set (see the module doc). Units as in :mod:`heldout.sim`."""

    name: str
    effect: str
    rig: Rig
    plant: Plant
    sensor: Sensor
    sample_period_s: float
    input_kind: str
    drive_gain: float  # the description's (nominal) gain: V/V, A/V, N·m/V or N/V
    saturation: float  # the description's limit, V
    controller: Controller | None
    runs: list[RunPlan]
    input_noise: float
    drive_noise: float
    substep_s: float
    position_unit: str  # rad, deg, counts, m, mm
    input_unit: str  # the logged command's unit: V, or A (a current command logged in amperes)
    columns: dict[str, str]
    extra_columns: list[str]
    effect_params: dict[str, float]
    accepted: tuple[str, ...]
    conditions: list[str] = field(default_factory=list)


_COLUMN_SCHEMES = [
    {"time": "t", "input": "u", "position": "q", "reference": "qref"},
    {"time": "Time", "input": "Ua_cmd", "position": "enc", "reference": "ref"},
    {"time": "time_sec", "input": "drive_in", "position": "theta_m", "reference": "theta_ref"},
    {"time": "ts", "input": "DAC0", "position": "ENC1", "reference": "SETPT"},
]
_EXTRA = ["temp_C", "sample", "i_meas_A", "aux1"]


def _file_namer(rng: np.random.Generator, joint: str) -> Any:
    scheme = int(rng.integers(0, 4))
    day = f"2026-{int(rng.integers(1, 12)):02d}-{int(rng.integers(1, 28)):02d}"
    op = str(rng.choice(["jk", "mb", "ops", "rig2"]))

    def name(k: int, label: str, ext: str) -> str:
        if scheme == 0:
            return f"{day}_{joint}_{k:02d}_{label}.{ext}"
        if scheme == 1:
            return f"T{k + 1}-{label}.{ext}"
        if scheme == 2:
            return f"{op}_{label}_take{k % 3 + 1}_{k:02d}.{ext}"
        return f"RUN{100 + 7 * k:04d}.{ext}"

    return name


def _friction(rig: Rig) -> Friction:
    return Friction.symmetric(rig.coulomb_Nm, rig.viscous_Nm_s_per_rad)


def _torque_per_command(rig: Rig, kind: str, gain: float) -> float:
    """Motor torque per command volt at rest (N·m/V)."""
    if kind == "voltage":
        return rig.Km / rig.Ra * gain
    if kind == "current":
        return rig.Km * gain
    return gain / rig.ratio


def draw_case(index: int, rng: np.random.Generator) -> Case:
    """Case ``index`` of :data:`CASE_TABLE` with parameters from ``rng``."""
    effect, rig_name, kind, closed = CASE_TABLE[index]
    rig = draw_rig(rig_name, rng)
    n_ratio = rig.ratio
    conditions: list[str] = []
    ts = float(rng.choice([0.001, 0.002]))
    if ts == 0.002:
        conditions.append("2 ms sampling")
    # drive: the description's gain and limit (assumed, typical of each drive kind)
    if kind == "voltage":
        gain, sat = 1.0, 24.0  # the 24 V supply
        conditions.append("24 V supply")
    elif kind == "current":
        gain, sat = float(rng.uniform(1.5, 2.5)), 10.0  # ±10 V ↔ ±15–25 A (E-0644 peak 22 A)
        conditions.append("current drive")
    elif kind == "force":
        gain, sat = 35.15 * float(rng.uniform(0.9, 1.1)), 10.0  # EMPS gtau
    else:
        gain, sat = float(rng.uniform(0.25, 0.4)), 10.0  # assumed: 2.5–4 N·m servo
        conditions.append("torque drive")
    if closed:
        conditions.append("closed loop")
    b0 = _torque_per_command(rig, kind, gain)
    fr = _friction(rig)
    plant = Plant(
        ratio=n_ratio,
        J_motor_kg_m2=rig.J_rotor,
        J_load_kg_m2=rig.J_load,
        friction_motor=fr,
        friction_load=Friction(),
        input_kind=kind,
        drive_gain=gain,
        Km_Nm_per_A=rig.Km,
        Kb_V_s_per_rad=rig.Kb,
        Ra_ohm=rig.Ra,
    )
    if rig_name == "shoulder":  # SEED joint 1: the vertical screw carries the load's weight
        plant = replace(plant, gravity="constant", gravity_Nm=gravity_of_shoulder(rig))
    substep = 1e-4
    params: dict[str, float] = {}
    accel_frac = 0.3
    speed_max = rig.spec.speed_max_rad_per_s
    kd_emf = rig.Km * rig.Kb / rig.Ra if kind == "voltage" else 0.0
    sign = float(rng.choice([-1.0, 1.0]))

    def split(load_share: float) -> tuple[Friction, Friction]:
        fm = Friction.symmetric(
            fr.coulomb_pos_Nm * (1 - load_share), fr.viscous_pos_Nm_s_per_rad * (1 - load_share)
        )
        fl = Friction.symmetric(
            fr.coulomb_pos_Nm * load_share, fr.viscous_pos_Nm_s_per_rad * load_share
        )
        return fm, fl

    if effect == "stribeck":
        fs = rig.coulomb_Nm * rng.uniform(1.4, 2.0)
        ws = speed_max * rng.uniform(0.02, 0.08)
        delta = float(rng.choice([1.0, 2.0]))
        plant = replace(
            plant,
            friction_motor=replace(
                fr,
                static_pos_Nm=fs,
                static_neg_Nm=fs,
                stribeck_speed_rad_per_s=ws,
                stribeck_exponent=delta,
            ),
        )
        params = {
            "static_Nm": fs,
            "coulomb_Nm": rig.coulomb_Nm,
            "stribeck_speed_rad_per_s": ws,
            "exponent": delta,
        }
    elif effect == "asymmetric_friction":
        a = rng.uniform(0.2, 0.4) * sign
        b = rng.uniform(0.3, 0.6) * float(rng.choice([-1.0, 1.0]))
        fv = rig.viscous_Nm_s_per_rad
        if rig_name == "emps":
            fv = fr.viscous_pos_Nm_s_per_rad
        f_asym = Friction(
            rig.coulomb_Nm * (1 + a), rig.coulomb_Nm * (1 - a), fv * (1 + b), fv * (1 - b)
        )
        plant = replace(plant, friction_motor=f_asym)
        params = {
            "coulomb_pos_Nm": f_asym.coulomb_pos_Nm,
            "coulomb_neg_Nm": f_asym.coulomb_neg_Nm,
            "viscous_pos_Nm_s_per_rad": f_asym.viscous_pos_Nm_s_per_rad,
            "viscous_neg_Nm_s_per_rad": f_asym.viscous_neg_Nm_s_per_rad,
        }
    elif effect == "speed_dependent_viscous":
        r = rng.uniform(0.8, 1.5)
        fq = r * (rig.viscous_Nm_s_per_rad + kd_emf) / speed_max
        plant = replace(plant, friction_motor=replace(fr, quadratic_Nm_s2_per_rad2=fq))
        params = {"quadratic_Nm_s2_per_rad2": fq, "share_at_speed_max": r}
    elif effect == "input_offset":
        off = rng.uniform(0.3, 0.6) * rig.coulomb_Nm / b0 * sign
        plant = replace(plant, input_offset=off)
        params = {"offset_V": off, "offset_over_coulomb": abs(off) * b0 / rig.coulomb_Nm}
    elif effect == "gain_error":
        eps = rng.uniform(0.25, 0.4)
        plant = replace(plant, drive_gain=gain * (1 + eps))
        params = {"gain_error": eps}
    elif effect == "drive_saturation":
        lim = rng.uniform(0.55, 0.75) * sat
        plant = replace(plant, drive_limit=lim)
        params = {"drive_limit_V": lim, "described_limit_V": sat}
        accel_frac = 0.9
    elif effect == "backlash":
        play_load = math.radians(rng.uniform(0.15, 0.6))
        fm, fl = split(rng.uniform(0.5, 0.8))
        jm, jl = rig.J_rotor, rig.J_load
        wc = 2 * math.pi * rng.uniform(150.0, 300.0)
        jred = jm * jl / (jm + jl)
        k = wc**2 * jred
        c = 2 * rng.uniform(0.2, 0.5) * wc * jred
        plant = replace(
            plant,
            coupling="backlash",
            backlash_rad=play_load * n_ratio,
            stiffness_Nm_per_rad=k,
            damping_Nm_s_per_rad=c,
            friction_motor=fm,
            friction_load=fl,
        )
        params = {
            "play_load_rad": play_load,
            "play_motor_rad": play_load * n_ratio,
            "contact_hz": wc / 2 / math.pi,
        }
        substep = min(substep, 0.08 / wc)
        conditions.append("motor-side encoder")
    elif effect == "joint_compliance":
        fn = rng.uniform(15.0, 30.0) if rig_name == "emps" else rng.uniform(8.0, 20.0)
        zeta = rng.uniform(0.03, 0.1)
        fm, fl = split(rng.uniform(0.3, 0.7))
        jm, jl = rig.J_rotor, rig.J_load
        jred = jm * jl / (jm + jl)
        wn = 2 * math.pi * fn
        plant = replace(
            plant,
            coupling="spring",
            stiffness_Nm_per_rad=wn**2 * jred,
            damping_Nm_s_per_rad=2 * zeta * wn * jred,
            friction_motor=fm,
            friction_load=fl,
        )
        params = {
            "natural_hz": fn,
            "damping_ratio": zeta,
            "stiffness_motor_Nm_per_rad": wn**2 * jred,
        }
        substep = min(substep, 0.05 / wn)
        conditions.append("motor-side encoder")
    elif effect == "gravity":
        if rig_name == "shoulder":
            params = {
                "gravity_motor_Nm": plant.gravity_Nm,
                "coulomb_Nm": rig.coulomb_Nm,
                "kind": 0.0,
            }
            if plant.gravity_Nm > rig.coulomb_Nm:
                conditions.append("back-drives at zero input")
        else:
            g = rng.uniform(0.5, 0.9) * rig.coulomb_Nm
            phi = rng.uniform(0, 2 * math.pi)
            plant = replace(plant, gravity="cosine", gravity_Nm=g, gravity_phase_rad=phi)
            params = {"gravity_motor_Nm": g, "phase_rad": phi, "kind": 1.0}
        conditions.append("one sense held by gravity")
    elif effect == "torque_ripple":
        amp = rng.uniform(0.3, 0.6) * rig.coulomb_Nm
        ncyc = float(rng.choice([2.0, 3.0, 4.0, 6.0]))
        plant = replace(
            plant,
            ripple_Nm=amp,
            ripple_cycles_per_rev=ncyc,
            ripple_phase_rad=rng.uniform(0, 2 * math.pi),
        )
        params = {"amplitude_Nm": amp, "cycles_per_motor_rev": ncyc}
    elif effect == "armature_inductance":
        tau_m = rig.J_total * rig.Ra / (rig.Km * rig.Kb)
        tau_e = max(rng.uniform(0.2, 0.4) * tau_m, 3 * ts)
        plant = replace(plant, La_H=tau_e * rig.Ra)
        params = {"La_H": tau_e * rig.Ra, "tau_e_s": tau_e, "tau_m_s": tau_m}
        substep = min(substep, tau_e / 20)
    elif effect != "none":
        raise ValueError(f"unknown effect {effect}")

    # sensing
    cpr = int(rng.choice([2000, 2000, 2000, 1000, 4096]))
    if cpr == 2000:
        conditions.append("2000-count encoder")
    prismatic = rig.spec.kind == "prismatic"
    side = "motor"
    if effect == "stribeck" and not closed:
        side = "load"  # a joint encoder: 2^17 counts per joint turn
        cpr = 2**17
        conditions.append("load-side encoder")
    if closed:
        unit = "m" if prismatic else "rad"
    elif prismatic:
        unit = str(rng.choice(["m", "mm"]))
    elif side == "load":
        unit = "rad"
    else:
        unit = str(rng.choice(["rad", "rad", "deg", "counts"]))
    if rig_name == "direct":  # a direct drive carries a fine encoder (assumed: 16–17 bit)
        cpr = 2**16 if cpr in (1000, 2000) else 2**17
        conditions = [c for c in conditions if c != "2000-count encoder"]
    report = "joint" if (prismatic or side == "load") else "motor"
    sensor = Sensor(counts_per_rev=cpr, side=side, report=report)

    controller = None
    if closed:
        wn = 2 * math.pi * rng.uniform(4.0, 10.0)
        zeta = rng.uniform(0.6, 0.9)
        scale = n_ratio if report == "joint" else 1.0  # gains on joint units: kv·N
        kv = 2 * zeta * wn * rig.J_total / b0 * scale
        # commissioning: one encoder count through the speed estimate may move the output by
        # at most 5 % of its range (assumed), else the loop buzzes: detune (not below 2 Hz)
        quantum = 2 * math.pi / cpr / (n_ratio if report == "joint" else 1.0)
        est = str(rng.choice(["two_sample_average", "backward_difference"]))
        chatter = kv * quantum / (ts * (2.0 if est == "two_sample_average" else 1.0))
        if chatter > 0.05 * sat:
            wn = max(wn * 0.05 * sat / chatter, 2 * math.pi * 2.0)
            kv = 2 * zeta * wn * rig.J_total / b0 * scale
        kp = wn / (2 * zeta)
        controller = Controller(
            kp=float(kp),
            kv=float(kv),
            output_limit=sat,
            speed_estimate=est,
        )

    namer = _file_namer(rng, rig.spec.joint)
    runs = (
        _closed_runs(rng, rig, ts, b0, sat, accel_frac, speed_max, namer, report)
        if closed
        else _open_runs(rng, rig, plant, ts, b0, sat, effect, namer, kind)
    )
    if any(r.record_from > 0 for r in runs):
        conditions.append("recording starts mid-motion")
    conditions.append("operator-named files")
    noise = float(rng.uniform(0.005, 0.03)) if not closed else 0.0
    drive_noise = float(rng.uniform(0.0005, 0.002) * sat) if closed else 0.0
    cols = dict(_COLUMN_SCHEMES[int(rng.integers(0, len(_COLUMN_SCHEMES)))])
    extra = [str(x) for x in rng.choice(_EXTRA, size=int(rng.integers(0, 3)), replace=False)]
    accepted = ACCEPTED[effect] + _ACCEPTED_EXTRA.get((effect, rig_name), ())
    accepted += _ACCEPTED_BY_DRIVE.get((effect, kind), ())
    return Case(
        name=f"{index:02d}_{effect}_{rig_name}_{kind}{'_cl' if closed else ''}",
        effect=effect,
        rig=rig,
        plant=plant,
        sensor=sensor,
        sample_period_s=ts,
        input_kind=kind,
        drive_gain=gain,
        saturation=sat,
        controller=controller,
        runs=runs,
        input_noise=noise,
        drive_noise=drive_noise,
        substep_s=substep,
        position_unit=unit,
        input_unit=str(rng.choice(["V", "A"])) if kind == "current" else "V",
        columns=cols,
        extra_columns=extra,
        effect_params={k: float(v) for k, v in params.items()},
        accepted=accepted,
        conditions=conditions,
    )


def _break_away_V(plant: Plant, b0: float) -> float:
    """Command at which the joint leaves rest (no gravity), V."""
    fs = plant.friction_motor.plus(plant.friction_load).static(1.0)
    return fs / b0


def _open_runs(
    rng: np.random.Generator,
    rig: Rig,
    plant: Plant,
    ts: float,
    b0: float,
    sat: float,
    effect: str,
    namer: Any,
    kind: str,
) -> list[RunPlan]:
    vb = _break_away_V(plant, b0)
    vmax = 0.95 * sat
    hold = 0.0
    if plant.gravity == "constant":  # the operator's holding voltage (SEED: needed at rest)
        hold = plant.gravity_Nm / b0
    fc = rig.coulomb_Nm / b0
    if effect == "stribeck":  # between the Coulomb and the break-away level: stuck from rest
        below = fc + rng.uniform(0.3, 0.7) * (vb - fc)
    else:
        below = rng.uniform(0.6, 0.9) * vb
    ext = ["csv", "csv", "mat"]

    def n_of(d: float) -> int:
        return round(d / ts)

    theta = lambda: float(rng.uniform(-30.0, 30.0))  # noqa: E731  (absolute after homing)
    plans: list[tuple[str, str, FloatArray, int]] = []
    s = float(rng.choice([-1.0, 1.0]))
    levels = [
        s * below,
        -s * min(1.6 * vb, vmax),
        s * min(3.0 * vb, vmax),
        -s * min(5.0 * vb, vmax),
        s * vmax,
    ]
    labels = ["lowstep", "step", "step", "step", "fullV"]
    for k, (lv, lab) in enumerate(zip(levels, labels, strict=True)):
        n = n_of(1.5)
        u = pr.step(n, ts, lv, 0.1, 1.0)
        rec = n_of(0.4) if k == 3 else 0  # this one was started late: recording mid-motion
        plans.append((lab, "step", u, rec))
    stair = [a * vb for a in (1.5, 3.0, 4.5, 6.0, 3.0, 0.0, -2.0, -4.0, -6.0, -3.0)]
    stair = [float(np.clip(x, -vmax, vmax)) for x in stair]
    n = n_of(0.1 + 0.5 * len(stair) + 0.3)
    plans.append(("stairs", "staircase", pr.staircase(n, ts, stair, 0.5), 0))
    n = n_of(4.0)
    plans.append(("slowtri", "triangle", pr.triangle(n, ts, min(8.0 * vb, vmax), 4.0), 0))
    plans.append(("sweep", "chirp", pr.chirp(n, ts, min(3.0 * vb, vmax), 0.3, 12.0), 0))
    n = n_of(5.0)
    plans.append(
        (
            "rnd",
            "random_steps",
            pr.random_steps(n, ts, rng, min(6.0 * vb, vmax), (0.15, 0.6)),
            n_of(1.0),
        )
    )
    order = rng.permutation(len(plans))
    out = []
    for j, i in enumerate(order):
        lab, kd, u, rec = plans[int(i)]
        out.append(
            RunPlan(
                file=namer(j, lab, str(rng.choice(ext))),
                kind=kd,
                n=u.size,
                record_from=rec,
                command=np.clip(u + hold, -sat, sat),
                reference=None,
                theta0_rad=theta(),
                time0_s=float(rng.choice([0.0, 0.0, rng.uniform(1.0, 600.0)])),
            )
        )
    return out


def _closed_runs(
    rng: np.random.Generator,
    rig: Rig,
    ts: float,
    b0: float,
    sat: float,
    accel_frac: float,
    speed_max: float,
    namer: Any,
    report: str,
) -> list[RunPlan]:
    scale = 1.0 / rig.ratio if report == "joint" else 1.0  # motor rad → report units
    accel = accel_frac * b0 * sat / rig.J_total
    ext = ["csv", "csv", "mat"]

    def n_of(d: float) -> int:
        return round(d / ts)

    def dist(v: float) -> float:
        return (v * v / accel + v * rng.uniform(0.4, 0.8)) * float(rng.choice([-1.0, 1.0]))

    plans: list[tuple[str, str, FloatArray, FloatArray | None, int]] = []
    for k, frac in enumerate((0.3, 0.6, 1.0)):
        v = frac * speed_max
        n = n_of(4.0)
        ref = pr.trapezoid_moves(n, ts, dist(v), v, accel, 0.3) * scale
        plans.append((f"trap{k + 1}", "trapezoid", ref, None, n_of(0.9) if k == 1 else 0))
    n = n_of(3.0)
    d = 0.25 * speed_max * float(rng.uniform(0.5, 1.0))
    ref = pr.staircase(n, ts, [d, 2 * d, 3 * d, 2 * d, 0.0], 0.5) * scale
    plans.append(("posstep", "reference_steps", ref, None, 0))
    f = float(rng.uniform(0.5, 1.5))
    amp = 0.5 * speed_max / (2 * math.pi * f)
    plans.append(("sine", "sine", pr.sine(n, ts, amp, f) * scale, None, 0))
    n = n_of(5.0)
    v = 0.6 * speed_max
    ref = pr.trapezoid_moves(n, ts, dist(v), v, accel, 0.3) * scale
    pul = pr.pulses(n, ts, rng, rng.uniform(0.2, 0.4) * sat, rng.uniform(0.01, 0.03), 0.4)
    plans.append(("pulses", "trapezoid_pulses", ref, pul, n_of(0.5)))
    n = n_of(3.0)
    plans.append(("creep", "slow_ramp", pr.ramp(n, ts, 0.05 * speed_max) * scale, None, 0))
    order = rng.permutation(len(plans))
    out = []
    for j, i in enumerate(order):
        lab, kd, ref, pul, rec = plans[int(i)]
        out.append(
            RunPlan(
                file=namer(j, lab, str(rng.choice(ext))),
                kind=kd,
                n=ref.size,
                record_from=rec,
                command=pul,
                reference=ref,
                theta0_rad=float(rng.uniform(-30.0, 30.0)),
                time0_s=0.0,
            )
        )
    return out


def draw_cases(seed: int, indices: list[int] | None = None) -> list[Case]:
    """The cases of :data:`CASE_TABLE` (or ``indices`` of it), each from its own stream of
    ``seed`` so that a subset draws the same parameters as the whole sweep."""
    idx = list(range(len(CASE_TABLE))) if indices is None else indices
    return [draw_case(i, np.random.default_rng([seed, i])) for i in idx]
