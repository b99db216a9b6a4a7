"""Fast simulator of one joint with the others locked: the seed's nominal model plus candidates.

Nominal model, at the motor shaft (6.31/6.32 with the friction law 7.11, SI)::

    I_eq·θ̈m + (η_v,s + Kb·Km/Ra)·θ̇m = (Km/Ra)·Va − TR·G − η_f,s        (moving in sense s)

with asymmetric Coulomb ``η_f,s`` (``coulomb_pos_Nm`` > 0, ``coulomb_neg_Nm`` < 0) and viscous
``η_v,s`` by sense of motion. At rest the joint is held by stiction: it stays exactly at rest
while |(Km/Ra)·Va − TR·G| ≤ ``stiction_Nm`` and breaks away in the sense of that torque when it
is exceeded. A velocity that crosses zero inside an integration substep stops the joint there;
the stiction test then decides whether it stays.

Optional effects (``JointParams.effects``, name → SI parameters; the names used by
``planner discrepancy`` and stored in ``Joint.effects`` of a model file):

- ``stribeck``: ``excess_Nm``, ``speed_rad_per_s`` — friction falls from Coulomb + excess at
  zero speed to Coulomb: η_f,s + s·excess·exp(−(θ̇m/speed)²).
- ``position_ripple``: ``amplitude_Nm``, ``cycles_per_rev``, ``phase_rad`` — load torque
  A·sin(n·θm + φ), periodic in motor angle (harmonic-drive ripple, cogging).
- ``backlash``: ``gap_rad`` — a dead zone of this total width (motor radians) between the motor
  (inertia ``rotor_inertia_kg_m2``) and the load (the rest of ``inertia_kg_m2``); contact is a
  stiff critically damped spring (150 Hz), i.e. a nearly rigid inelastic impact.
- ``armature_inductance``: ``inductance_H`` — La·di/dt = Va − Ra·i − Kb·θ̇m, τ = Km·i.
- ``gravity``: ``amplitude_Nm``, ``phase_rad`` — load torque A·sin(q + φ), q = θm / n the joint
  angle (e.g. the trailer parked on a slope).
- ``joint_compliance``: ``stiffness_Nm_per_rad``, ``damping_Nm_s_per_rad`` — a spring-damper
  (motor-side units) between the motor and the load inertia.

With backlash or compliance the friction stays at the motor shaft (where table 7.1 measured it)
and TR·G and ``gravity`` act on the load. The scheme is semi-implicit Euler with ``substeps`` per
sample: viscous and back-EMF damping implicit, current by its exact exponential, input voltage
held constant over each sample (zero-order hold).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import NDArray

from planner.errors import InputError
from planner.machines.schema import EFFECT_PARAMETERS, ArmModel

__all__ = [
    "EFFECT_PARAMETERS",
    "JointParams",
    "JointResponse",
    "quantise",
    "run_kernel",
    "run_kernel_windows",
    "simulate_joint",
]

FloatArray = NDArray[np.float64]

# EFFECT_PARAMETERS (imported above): parameter names (SI) of each effect, in the order the
# fitter uses; one table for the model schema, both simulators and the discrepancy workflow.

_CONTACT_HZ = 150.0  # backlash contact: stiff enough to look rigid at 1 kHz sampling
_N_PACK = 24
_STATE = 5  # θm, θ̇m, i, θL, θ̇L


@dataclass(frozen=True)
class JointParams:
    """Parameters of one joint at the motor shaft (SI).

    Attributes:
        Km_Nm_per_A, Kb_V_s_per_rad, Ra_ohm: motor constants (6.8, 6.9, 6.12).
        inertia_kg_m2: I_eq, all the inertia the motor moves (rotor + transmission + TR²·M_ii).
        coulomb_pos_Nm: Coulomb friction moving in the + sense (≥ 0).
        coulomb_neg_Nm: Coulomb friction moving in the − sense (≤ 0, signed as table 7.1).
        viscous_pos_Nm_s_per_rad, viscous_neg_Nm_s_per_rad: viscous friction by sense (≥ 0).
        stiction_Nm: static friction at rest (≥ 0).
        gravity_torque_Nm: constant load torque TR·G (> 0 pulls toward the − sense).
        rotor_inertia_kg_m2: the motor-side part of I_eq for backlash/compliance
            (default: a quarter of I_eq).
        motor_rad_per_joint_unit: 1/TR, for the joint angle of the ``gravity`` effect.
        encoder_counts_per_rev: encoder resolution, counts per motor revolution.
        effects: optional effects, name → {parameter: SI value} (see module docstring).
    """

    Km_Nm_per_A: float
    Kb_V_s_per_rad: float
    Ra_ohm: float
    inertia_kg_m2: float
    coulomb_pos_Nm: float
    coulomb_neg_Nm: float
    viscous_pos_Nm_s_per_rad: float
    viscous_neg_Nm_s_per_rad: float
    stiction_Nm: float
    gravity_torque_Nm: float = 0.0
    rotor_inertia_kg_m2: float | None = None
    motor_rad_per_joint_unit: float = 100.0
    encoder_counts_per_rev: float = 400.0
    effects: Mapping[str, Mapping[str, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("Km_Nm_per_A", "Kb_V_s_per_rad", "Ra_ohm", "inertia_kg_m2"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0.0):
                raise InputError(f"JointParams.{name} must be > 0, got {val}")
        signs = {
            "coulomb_pos_Nm": self.coulomb_pos_Nm >= 0.0,
            "coulomb_neg_Nm": self.coulomb_neg_Nm <= 0.0,
            "viscous_pos_Nm_s_per_rad": self.viscous_pos_Nm_s_per_rad >= 0.0,
            "viscous_neg_Nm_s_per_rad": self.viscous_neg_Nm_s_per_rad >= 0.0,
            "stiction_Nm": self.stiction_Nm >= 0.0,
        }
        for name, ok in signs.items():
            if not ok or not math.isfinite(getattr(self, name)):
                raise InputError(
                    f"JointParams.{name} has the wrong sign or is not finite: "
                    f"{getattr(self, name)}",
                    "coulomb_neg_Nm is ≤ 0 (table 7.1 signs); the others are ≥ 0",
                )
        for eff, pars in self.effects.items():
            if eff not in EFFECT_PARAMETERS:
                raise InputError(
                    f"unknown effect {eff!r}", f"known effects: {sorted(EFFECT_PARAMETERS)}"
                )
            missing = set(EFFECT_PARAMETERS[eff]) - set(pars)
            extra = set(pars) - set(EFFECT_PARAMETERS[eff])
            if missing or extra:
                raise InputError(
                    f"effect {eff!r} needs parameters {list(EFFECT_PARAMETERS[eff])}",
                    f"missing {sorted(missing)}, unknown {sorted(extra)}",
                )

    @classmethod
    def from_arm(
        cls,
        arm: ArmModel,
        joint: str,
        q_rest: FloatArray | None = None,
    ) -> JointParams:
        """The single-joint model of ``joint`` of ``arm`` with the other joints locked.

        I_eq = J_rotor + J_extra + TR²·M_ii(q_rest) and TR·G = TR·g_i(q_rest) from the arm's
        rigid-body model (pinocchio); friction (table 7.1) and ``effects`` from the joint.

        Args:
            arm: the arm description.
            joint: joint name.
            q_rest: where the arm is locked, joint units in joint order, shape (n,)
                (default: the middle of each joint's travel).
        """
        from planner.dynamics import RigidBody

        try:
            j = arm.joint(joint)
        except KeyError as exc:
            raise InputError(
                f"{arm.name} has no joint {joint!r}", f"joints are {[x.name for x in arm.joints]}"
            ) from exc
        idx = [x.name for x in arm.joints].index(joint)
        if q_rest is None:
            q_rest = np.array([0.5 * (x.lower.v + x.upper.v) for x in arm.joints])
        body = RigidBody(arm)
        n = j.motor_rad_per_joint_unit
        m_ii = float(body.mass_matrix(q_rest)[idx, idx])
        g_i = float(body.gravity(q_rest)[idx])
        fr = j.friction
        jm = j.motor.J_rotor_kg_m2.v + j.transmission.J_extra_kg_m2.v
        return cls(
            Km_Nm_per_A=j.motor.Km_Nm_per_A.v,
            Kb_V_s_per_rad=j.motor.Kb_V_s_per_rad.v,
            Ra_ohm=j.motor.Ra_ohm.v,
            inertia_kg_m2=jm + m_ii / n**2,
            coulomb_pos_Nm=fr.coulomb_pos_Nm.v,
            coulomb_neg_Nm=fr.coulomb_neg_Nm.v,
            viscous_pos_Nm_s_per_rad=fr.viscous_pos_Nm_s_per_rad.v,
            viscous_neg_Nm_s_per_rad=fr.viscous_neg_Nm_s_per_rad.v,
            stiction_Nm=fr.stiction_Nm.v,
            gravity_torque_Nm=g_i / n,
            rotor_inertia_kg_m2=jm,
            motor_rad_per_joint_unit=n,
            encoder_counts_per_rev=j.encoder_counts_per_rev.v,
            effects={k: {p: q.v for p, q in v.items()} for k, v in j.effects.items()},
        )

    def replace(self, **changes: object) -> JointParams:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    @property
    def motor_inertia_kg_m2(self) -> float:
        """Motor-side inertia of the two-body effects, kg·m² (clipped below I_eq)."""
        jm = self.rotor_inertia_kg_m2
        if jm is None or jm <= 0.0:
            jm = 0.25 * self.inertia_kg_m2
        return min(jm, 0.9 * self.inertia_kg_m2)

    def pack(self) -> FloatArray:
        """The flat parameter vector the compiled kernel reads, shape (24,)."""
        p = np.zeros(_N_PACK)
        p[0:11] = (
            self.Km_Nm_per_A,
            self.Kb_V_s_per_rad,
            self.Ra_ohm,
            0.0,
            self.inertia_kg_m2,
            self.coulomb_pos_Nm,
            self.coulomb_neg_Nm,
            self.viscous_pos_Nm_s_per_rad,
            self.viscous_neg_Nm_s_per_rad,
            self.stiction_Nm,
            self.gravity_torque_Nm,
        )
        p[18] = self.motor_rad_per_joint_unit
        p[19] = self.motor_inertia_kg_m2
        eff = self.effects
        if "armature_inductance" in eff:
            p[3] = max(float(eff["armature_inductance"]["inductance_H"]), 0.0)
        if "stribeck" in eff:
            p[11] = float(eff["stribeck"]["excess_Nm"])
            p[12] = max(float(eff["stribeck"]["speed_rad_per_s"]), 1e-9)
        if "position_ripple" in eff:
            r = eff["position_ripple"]
            p[13:16] = (float(r["amplitude_Nm"]), float(r["cycles_per_rev"]), float(r["phase_rad"]))
        if "gravity" in eff:
            p[16:18] = (float(eff["gravity"]["amplitude_Nm"]), float(eff["gravity"]["phase_rad"]))
        jm = p[19]
        j_red = jm * (self.inertia_kg_m2 - jm) / self.inertia_kg_m2
        if "joint_compliance" in eff:
            p[20] = max(float(eff["joint_compliance"]["stiffness_Nm_per_rad"]), 1e-9)
            p[21] = max(float(eff["joint_compliance"]["damping_Nm_s_per_rad"]), 0.0)
            p[23] = 1.0
        if "backlash" in eff:
            p[22] = max(float(eff["backlash"]["gap_rad"]), 0.0)
            if "joint_compliance" not in eff:
                w_c = 2.0 * math.pi * _CONTACT_HZ
                p[20] = j_red * w_c**2
                p[21] = 2.0 * j_red * w_c
            p[23] = 2.0
        return p

    def substeps_for(self, dt_s: float, minimum: int = 4) -> int:
        """Substeps per sample that keep the stiff parts (contact, spring, current) stable."""
        p = self.pack()
        n = minimum
        if p[23] > 0.0:
            jm = p[19]
            j_red = jm * (self.inertia_kg_m2 - jm) / self.inertia_kg_m2
            w_n = math.sqrt(p[20] / j_red)
            n = max(n, math.ceil(dt_s * w_n / 0.25), math.ceil(dt_s * p[21] / j_red / 0.5))
        return int(min(n, 256))


@dataclass(frozen=True)
class JointResponse:
    """A simulated run, every array shape (n,) at the sample times.

    Attributes:
        time_s: sample times from 0, s.
        voltage_V: applied armature voltage, held from each sample to the next, V.
        voltage_measured_V: the voltage as logged (applied + measurement noise), V.
        motor_angle_rad: true motor-shaft angle, rad.
        motor_angle_measured_rad: encoder reading (quantised to 2π/counts), rad.
        motor_velocity_rad_per_s: motor-shaft speed, rad/s.
        current_A: armature current just after the sample (with the sample's voltage), A.
        load_angle_rad: load-side angle in motor radians (equals the motor angle when rigid).
    """

    time_s: FloatArray
    voltage_V: FloatArray
    voltage_measured_V: FloatArray
    motor_angle_rad: FloatArray
    motor_angle_measured_rad: FloatArray
    motor_velocity_rad_per_s: FloatArray
    current_A: FloatArray
    load_angle_rad: FloatArray


@njit(cache=True, nogil=True)
def _kernel(
    volts: FloatArray,
    dt: float,
    n_sub: int,
    p: FloatArray,
    x0: FloatArray,
    out: FloatArray,
    xf: FloatArray,
) -> None:  # pragma: no cover - compiled
    km, kb, ra, la, jeq = p[0], p[1], p[2], p[3], p[4]
    fcp, fcn, bvp, bvn, fs, trg = p[5], p[6], p[7], p[8], p[9], p[10]
    sx, sv, r_a, r_n, r_ph, g_a, g_ph, ratio = (
        p[11],
        p[12],
        p[13],
        p[14],
        p[15],
        p[16],
        p[17],
        p[18],
    )
    k_c, c_c, gap = p[20], p[21], p[22]
    mode = int(p[23])
    two = mode != 0
    jm = p[19] if two else jeq
    jl = jeq - p[19]
    half = 0.5 * gap
    h = dt / n_sub
    decay = math.exp(-h * ra / la) if la > 0.0 else 0.0
    # loop invariants: the semi-implicit update's denominators by sense, reciprocals
    b_el = 0.0 if la > 0.0 else km * kb / ra
    inv_pos = 1.0 / (jm + h * (bvp + b_el))
    inv_neg = 1.0 / (jm + h * (bvn + b_el))
    inv_sv = 1.0 / sv if sx != 0.0 else 0.0
    inv_jl = 1.0 / jl if two else 0.0
    inv_ratio = 1.0 / ratio
    th, w, cur, thl, wl = x0[0], x0[1], x0[2], x0[3], x0[4]
    if not two:
        thl = th
        wl = w
    n = volts.shape[0]
    for k in range(n):
        vk = volts[k]
        out[k, 0] = th
        out[k, 1] = w
        out[k, 2] = cur if la > 0.0 else (vk - kb * w) / ra
        out[k, 3] = thl if two else th
        tau_v = km * vk / ra
        for _ in range(n_sub):
            if la > 0.0:
                i_inf = (vk - kb * w) / ra
                cur = i_inf + (cur - i_inf) * decay
                tau_m = km * cur
            else:
                tau_m = tau_v
            load = 0.0
            if r_a != 0.0:
                load += r_a * math.sin(r_n * th + r_ph)
            tc = 0.0
            if two:
                d = th - thl
                contact = True
                e = d
                if gap > 0.0:
                    if d > half:
                        e = d - half
                    elif d < -half:
                        e = d + half
                    else:
                        e = 0.0
                        contact = False
                tc = k_c * e
                if contact:
                    tc += c_c * (w - wl)
                load += tc
            else:
                load += trg
                if g_a != 0.0:
                    load += g_a * math.sin(th * inv_ratio + g_ph)
            drive = tau_m - load
            if w == 0.0:
                if drive > fs:
                    sgn = 1.0
                elif drive < -fs:
                    sgn = -1.0
                else:
                    sgn = 0.0
            else:
                sgn = 1.0 if w > 0.0 else -1.0
            if sgn != 0.0:
                if sgn > 0.0:
                    fr = fcp
                    inv = inv_pos
                else:
                    fr = fcn
                    inv = inv_neg
                if sx != 0.0:
                    x = w * inv_sv
                    fr += sgn * sx * math.exp(-x * x)
                w_new = (jm * w + h * (drive - fr)) * inv
                if w_new * sgn <= 0.0:
                    frac = w / (w - w_new) if w != 0.0 else 0.0
                    th += 0.5 * w * frac * h
                    w = 0.0
                else:
                    th += h * w_new
                    w = w_new
            if two:
                gl = trg
                if g_a != 0.0:
                    gl += g_a * math.sin(thl * inv_ratio + g_ph)
                wl += h * (tc - gl) * inv_jl
                thl += h * wl
    xf[0] = th
    xf[1] = w
    xf[2] = cur
    xf[3] = thl if two else th
    xf[4] = wl if two else w


@njit(cache=True, nogil=True)
def _kernel_windows(
    volts: FloatArray,
    dt: float,
    n_sub: int,
    p: FloatArray,
    starts: NDArray[np.int64],
    x0s: FloatArray,
    out: FloatArray,
) -> None:  # pragma: no cover - compiled
    n = volts.shape[0]
    x = x0s[0].copy()
    xf = np.empty(5)
    for w in range(starts.shape[0]):
        a = starts[w]
        b = starts[w + 1] if w + 1 < starts.shape[0] else n
        if w > 0:
            # observed states from the measurement, hidden ones carried over
            x[2] = xf[2]
            x[3] = x0s[w, 0] + (xf[3] - xf[0])
            x[4] = x0s[w, 1] + (xf[4] - xf[1])
            x[0] = x0s[w, 0]
            x[1] = x0s[w, 1]
        _kernel(volts[a:b], dt, n_sub, p, x, out[a:b], xf)


def run_kernel_windows(
    packed: FloatArray,
    voltage_V: FloatArray,
    dt_s: float,
    substeps: int,
    starts: NDArray[np.int64],
    x0s: FloatArray,
) -> FloatArray:
    """Like :func:`run_kernel`, restarted at each index of ``starts`` (shape (m,), ascending,
    from 0) with the motor angle and speed of ``x0s`` (shape (m, 5): θm, θ̇m, i, θL, θ̇L; row 0
    is the whole initial state). The hidden states (current, load minus motor angle and speed)
    carry over from the end of the previous window. Returns shape (n, 4) as ``run_kernel``."""
    out = np.empty((voltage_V.shape[0], 4))
    _kernel_windows(
        np.ascontiguousarray(voltage_V, dtype=np.float64),
        dt_s,
        substeps,
        packed,
        np.ascontiguousarray(starts, dtype=np.int64),
        np.ascontiguousarray(x0s, dtype=np.float64),
        out,
    )
    return out


def _initial_state(angle_rad: float, velocity_rad_per_s: float, current_A: float) -> FloatArray:
    return np.array([angle_rad, velocity_rad_per_s, current_A, angle_rad, velocity_rad_per_s])


def run_kernel(
    packed: FloatArray,
    voltage_V: FloatArray,
    dt_s: float,
    substeps: int,
    x0: FloatArray,
) -> FloatArray:
    """Low-level entry for fitters: states at the samples, shape (n, 4).

    Columns: motor angle (rad), motor speed (rad/s), current (A), load angle (motor rad).
    ``packed`` comes from :meth:`JointParams.pack` (it may be edited in place by a fitter).
    """
    out = np.empty((voltage_V.shape[0], 4))
    volts = np.ascontiguousarray(voltage_V, dtype=np.float64)
    _kernel(volts, dt_s, substeps, packed, np.asarray(x0, dtype=np.float64), out, np.empty(5))
    return out


def simulate_joint(
    params: JointParams,
    voltage_V: FloatArray | list[float],
    dt_s: float,
    *,
    initial_angle_rad: float = 0.0,
    initial_velocity_rad_per_s: float = 0.0,
    initial_current_A: float = 0.0,
    substeps: int | None = None,
    voltage_noise_V: float = 0.0,
    seed: int | None = None,
) -> JointResponse:
    """Simulate one joint driven by a voltage time series.

    Args:
        params: the joint (and its optional effects).
        voltage_V: applied armature voltage at each sample, shape (n,), V; held constant until
            the next sample.
        dt_s: sample period, s.
        initial_angle_rad, initial_velocity_rad_per_s: motor-shaft state at t = 0.
        initial_current_A: armature current at t = 0 (used with ``armature_inductance``).
        substeps: integration substeps per sample (default: enough for the stiff parts, ≥ 4).
        voltage_noise_V: standard deviation of the noise added to the *logged* voltage, V.
        seed: seed of that noise (required when ``voltage_noise_V`` > 0).

    Raises:
        InputError: a bad time step, voltage series or noise without a seed.
    """
    v = np.asarray(voltage_V, dtype=float).reshape(-1)
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise InputError(f"dt_s must be > 0, got {dt_s}")
    if v.size < 1 or not np.all(np.isfinite(v)):
        raise InputError("voltage_V must be a non-empty series of finite numbers")
    n_sub = params.substeps_for(dt_s) if substeps is None else int(substeps)
    if n_sub < 1:
        raise InputError(f"substeps must be ≥ 1, got {substeps}")
    x0 = _initial_state(initial_angle_rad, initial_velocity_rad_per_s, initial_current_A)
    out = run_kernel(params.pack(), v, dt_s, n_sub, x0)
    if voltage_noise_V > 0.0:
        if seed is None:
            raise InputError("voltage_noise_V needs a seed (runs must be reproducible)")
        v_meas = v + np.random.default_rng(seed).normal(0.0, voltage_noise_V, v.size)
    else:
        v_meas = v.copy()
    return JointResponse(
        time_s=np.arange(v.size, dtype=np.float64) * dt_s,
        voltage_V=v,
        voltage_measured_V=v_meas,
        motor_angle_rad=out[:, 0].copy(),
        motor_angle_measured_rad=quantise(out[:, 0], params.encoder_counts_per_rev),
        motor_velocity_rad_per_s=out[:, 1].copy(),
        current_A=out[:, 2].copy(),
        load_angle_rad=out[:, 3].copy(),
    )


def quantise(angle_rad: FloatArray, counts_per_rev: float) -> FloatArray:
    """Encoder reading of a motor angle: whole counts of 2π/counts_per_rev, rad, same shape."""
    q = 2.0 * math.pi / counts_per_rev
    return np.floor(np.asarray(angle_rad) / q + 1e-9) * q
