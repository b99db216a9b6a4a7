"""Forward simulator of a whole arm: every joint at once, motors, transmissions, friction, loads.

The model (seed 6.7–6.32, 7.11; SI, joint units m|rad in the order of ``ArmModel.joints``)::

    La·di/dt = V − Ra·i − Kb·θ̇m                          (6.7–6.9, per motor; La = 0: algebraic)
    (M(q) + diag(η·n²·Jm))·q̈ + C(q, q̇)·q̇ + g(q)
        = n·η·(Km·i − f(θ̇m)) + τ_ext(t, q, q̇) + J(q)ᵀ·F_tool(t, p, ṗ)

with θm = n·q the motor angle (n motor rad per joint unit, 1/TR), Jm = J_rotor + J_extra (the
reflected inertia (J_rotor + J_extra)·n² of 6.29), η the transmission efficiency (as
``ActuatorSet``), M, C, g from pinocchio (``planner.dynamics.RigidBody``), and f the friction at
the motor shaft (7.11): ``coulomb_s + viscous_s·θ̇m`` while moving in sense s.

Stick–slip. A joint at rest is *locked*: the others move under the constrained dynamics (the
locked joint gets an infinite reflected inertia in pinocchio's ABA, i.e. q̈ = 0 exactly) and the
friction torque that holds it is computed from the inverse dynamics. It stays exactly at rest
while that holding torque, at the motor, is within its breakaway torque, and breaks away in the
sense of the torque when it exceeds it. The breakaway torque in a sense is
``max(stiction, |coulomb_s|)``: with the seed's stiction (the mean of the two Coulomb values),
table 7.1 has senses where stiction is below the sliding friction (joint 2 moving −, joint 3
moving +); a joint released there with a drive between the two would decelerate at once, so
the only consistent answer is that it stays stuck — which is also how 7.4 reads the dead band
per sense (V_A = Ra·η_f,s/Km). A moving joint whose velocity crosses zero inside a step is
stopped at the crossing (the step is split there); the stiction test then decides whether it
stays stuck or reverses. Travel limits (not for continuous joints) are hard end stops: a joint
that reaches one stops there (its kinetic energy is booked as ``impact_J``) and stays until its
drive pulls it away.

Integrator. Fixed substeps ``h`` (``dt_s``), trapezoidal (Crank–Nicolson) in the stiff linear
parts — back-EMF and viscous damping, the armature current — with the rigid-body terms (M at
the predicted midpoint q + h/2·q̇, Coriolis, gravity, loads) frozen over the substep. Each
substep is one ABA call: with u the mid-step velocity and w = (q̇⁺ − q̇)/h,
(M + diag(η n² Jm + h/2·D))·w = n η (Km V_e/Ra_e − c_s) + τ_ext − D·q̇ − C q̇ − g, where
Ra_e = Ra + 2La/h, V_e = V + 2La·i/h, D = η n² (Km Kb/Ra_e + b_s). Then q⁺ = q + h·u. The
default ``dt_s`` is the smallest of 1 ms, a fifth of the fastest mechanical time constant
I_eq/(b + Km·Kb/Ra) at mid-travel, and half the fastest electrical one La/Ra: the scheme's phase
error is about (h/τ)²/12 ≈ 0.3 % per time constant, and it is A-stable. Stiff contact models in
``tool_force`` are evaluated explicitly once per substep: pass a smaller ``dt_s`` when
h·√(k/m_eff) is not small.

Effects (``Joint.effects``, :class:`ArmEffects`; the equations of :mod:`planner.sim.joint`).
``stribeck`` adds s·excess·exp(−(θ̇m/speed)²) to the sliding friction (evaluated at the
substep's starting speed) and raises the breakaway torque to max(stiction, |c_s| + excess);
``position_ripple`` is a load A·sin(k·θm + φ) at the motor, averaged over each substep's travel
(so a ripple faster than the substep averages out rather than aliasing); ``gravity`` a load
n·A·sin(q + φ) at the joint; ``armature_inductance`` is the motor's La. ``backlash`` and
``joint_compliance`` make the joint two bodies: the rotor (Jm, with the friction, the ripple and
its own angle θm, which the encoder reads) and the link side (the joint q in the rigid body,
gravity and the joint-angle load on it), coupled by the torque τc = k·e + c·(θ̇m − n·q̇) of the
deflection e = θm − n·q less the half gap (zero, and no damping, inside the gap; backlash alone
has the critically damped 150 Hz contact of planner.sim.joint), which reaches the link as n·η·τc.
The rotor is advanced as in the single-joint kernel (semi-implicit Euler, current by its exact
exponential) with τc of the substep's start; the default ``dt_s`` keeps ω_n·h ≤ 0.25 and
c·h/J_red ≤ 0.5 for the coupling and ≥ 4 substeps per ripple period at the no-load speed. The
ledger books the ripple and joint-angle loads as ``external_work_J`` and what the coupling
stores and dissipates as ``transmission_J``; with a two-body joint the explicit coupling
leaves a residual of order h (≈ 0.5 % of the energy in at the default step). A link side that
reaches an end stop is held there until the coupling pulls it away.

Engines. The equations above run in one of two engines that agree to rounding: the Python
engine (``_Engine``, pinocchio's ABA per substep: any arm, any load) — the reference — and
the compiled one (:mod:`planner.sim.arm_kernel`, numba), which runs a whole ``run_voltage`` or
``track`` in one kernel with the rigid-body terms from the seed's closed forms (PRR trailer
arm B.22–B.24, PPR auger arm 8.11–8.13) and is chosen by default where it applies: a bundled
structure, no ``tool_force``, and an ``external_load`` that is None or a
:class:`TabulatedLoad` (a declared form the kernel evaluates without calling Python).

Controller (:meth:`ArmSimulator.track`). Sampled at ``rate_hz`` with a zero-order hold; per tick
V = V_ff + kp·(q_ref − q_enc) + kd·(q̇_ref − q̇_enc), clipped to ±V_max. q_enc is the quantised
encoder (whole counts of 2π/counts_per_rev at the motor), q̇_enc its backward difference through
a first-order low-pass (with ``filter_reference_velocity``, q̇_ref goes through the same
estimator, so the derivative term is the filtered rate of the position error). V_ff is the
inverse model (``RigidBody.rnea`` + ``ActuatorSet.voltage_for``, with the expected loads along
the reference) at the middle of the hold interval.
Gains derived from the model when not given: per joint, the motor-side plant I_eq·θ̈ + B·θ̇ =
(Km/Ra)·V with I_eq = Jm + M_ii/n² (mean over the reference) and B = b + Km·Kb/Ra gets a closed
loop of natural frequency ω_n = 2π·``bandwidth_hz`` and damping ``damping_ratio``:
Kp = ω_n²·I_eq·Ra/Km, Kd = max(0, 2ζω_n·I_eq − B)·Ra/Km (per motor radian; ×n per joint unit).
"""

from __future__ import annotations

import itertools
import math
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from planner.dynamics import ActuatorSet, RigidBody
from planner.dynamics.closed_form import closed_form_params
from planner.errors import InputError
from planner.machines.schema import ArmModel
from planner.sim import arm_kernel as _kern
from planner.sim.joint import EFFECT_PARAMETERS

__all__ = [
    "ArmEffects",
    "ArmReference",
    "ArmSimulator",
    "ControllerConfig",
    "ControllerGains",
    "EnergyLedger",
    "ExternalLoad",
    "LoadTerm",
    "SimEvent",
    "SimResult",
    "TabulatedLoad",
    "ToolForce",
    "closed_form_packed",
]

FloatArray = NDArray[np.float64]

ExternalLoad = Callable[[float, FloatArray, FloatArray], FloatArray | Sequence[float]]
"""``load(t_s, q, qd) -> (n,)``: joint-side force/torque (N|N·m) the environment applies to the
joints, positive along +q. ``q`` (n,) m|rad, ``qd`` (n,) m/s|rad/s."""

ToolForce = Callable[[float, FloatArray, FloatArray], FloatArray | Sequence[float]]
"""``force(t_s, p_tool_in_base_m, v_tool_in_base_m_per_s) -> (3,)``: force (N, base axes) the
environment applies on the tool tip; it reaches the joints as Jᵀ·F."""

_LOCK_FACTOR = 1e12  # reflected inertia of a locked joint, relative to the largest M_ii
_EPS_T = 1e-12


_CONTACT_HZ = 150.0  # backlash contact stiffness, as planner.sim.joint: nearly rigid at 1 kHz


@dataclass(frozen=True)
class ArmEffects:
    """The extra effects of ``Joint.effects`` of every joint, as arrays (n,) in joint order.

    The names and SI parameters are those of :data:`planner.sim.joint.EFFECT_PARAMETERS`, and
    the equations those of the single-joint kernel there (motor-side torques, N·m; a joint
    without an effect has 0 in its columns):

    - ``stribeck``: friction s·(|c_s| + excess·exp(−(θ̇m/speed)²)) + b_s·θ̇m while moving in
      sense s; breaking away from rest needs max(stiction, |c_s| + excess).
    - ``position_ripple``: load A·sin(k·θm + φ) at the motor, θm = n·q the motor angle.
    - ``gravity``: load A·sin(q + φ) at the motor (n·A·sin(q + φ) at the joint), q the joint
      position in joint units.
    - ``armature_inductance``: La of the motor (replaces ``Motor.La_H``).
    - ``backlash`` (dead zone of total width ``gap_rad``, motor radians) and
      ``joint_compliance`` (spring ``stiffness`` N·m/rad and damper N·m·s/rad, motor side):
      the joint becomes two bodies — the rotor side (J_rotor + J_extra, with the friction)
      and the link side — coupled by the spring–damper (backlash alone: a critically damped
      150 Hz contact), see :class:`ArmSimulator`.

    Attributes:
        names: joint names.
        by_joint: the effects of each joint, name → {parameter: SI value}.
        stribeck_excess_Nm, stribeck_speed_rad_per_s: Stribeck excess and speed (speed 1 where
            absent, never used).
        ripple_amplitude_Nm, ripple_cycles_per_rev, ripple_phase_rad: position ripple.
        gravity_amplitude_Nm, gravity_phase_rad: joint-angle-periodic load.
        inductance_H: NaN where the joint has no ``armature_inductance``.
        backlash_gap_rad: dead-zone width, motor rad (0: none).
        compliance: joints with ``joint_compliance``, bool.
    """

    names: tuple[str, ...]
    by_joint: tuple[dict[str, dict[str, float]], ...]
    stribeck_excess_Nm: FloatArray
    stribeck_speed_rad_per_s: FloatArray
    ripple_amplitude_Nm: FloatArray
    ripple_cycles_per_rev: FloatArray
    ripple_phase_rad: FloatArray
    gravity_amplitude_Nm: FloatArray
    gravity_phase_rad: FloatArray
    inductance_H: FloatArray
    backlash_gap_rad: FloatArray
    compliance: NDArray[np.bool_]

    @classmethod
    def from_arm(cls, arm: ArmModel) -> ArmEffects:
        """Read and check ``Joint.effects`` of every joint.

        Raises:
            InputError: an unknown effect, missing or unknown parameters, a non-finite or
                vector value, or a value of the wrong sign — naming the joint and the effect.
        """
        n = len(arm.joints)
        cols = {
            k: np.zeros(n)
            for k in (
                "sx",
                "sv",
                "ra",
                "rn",
                "rp",
                "ga",
                "gp",
                "gap",
            )
        }
        cols["sv"][:] = 1.0
        ind = np.full(n, np.nan)
        comp = np.zeros(n, dtype=bool)
        by_joint: list[dict[str, dict[str, float]]] = []
        for k, j in enumerate(arm.joints):
            effs: dict[str, dict[str, float]] = {}
            for name, pars in j.effects.items():
                where = f"joints.{j.name}.effects.{name}"
                if name not in EFFECT_PARAMETERS:
                    raise InputError(
                        f"{where}: unknown effect {name!r} of joint {j.name}",
                        f"known effects: {', '.join(sorted(EFFECT_PARAMETERS))}",
                    )
                want = EFFECT_PARAMETERS[name]
                missing = [p for p in want if p not in pars]
                extra = sorted(set(pars) - set(want))
                if missing or extra:
                    raise InputError(
                        f"{where}: effect {name!r} of joint {j.name} needs parameters "
                        f"{list(want)}; missing {missing}, unknown {extra}",
                        "write the parameters planner discrepancy names (SI)",
                    )
                vals: dict[str, float] = {}
                for p in want:
                    raw = pars[p].value
                    if isinstance(raw, list) or not math.isfinite(float(raw)):
                        raise InputError(
                            f"{where}.{p} of joint {j.name} must be one finite number, got {raw!r}"
                        )
                    vals[p] = float(raw)
                effs[name] = vals
            for name, need in (
                ("stribeck", ("excess_Nm", "speed_rad_per_s")),
                ("backlash", ("gap_rad",)),
                ("armature_inductance", ("inductance_H",)),
                ("joint_compliance", ("damping_Nm_s_per_rad",)),
            ):
                for p in need:
                    if name in effs and effs[name][p] < 0.0:
                        raise InputError(
                            f"joints.{j.name}.effects.{name}.{p} of joint {j.name} must be ≥ 0, "
                            f"got {effs[name][p]}"
                        )
            for name, p in (
                ("stribeck", "speed_rad_per_s"),
                ("joint_compliance", "stiffness_Nm_per_rad"),
            ):
                if name in effs and not effs[name][p] > 0.0:
                    raise InputError(
                        f"joints.{j.name}.effects.{name}.{p} of joint {j.name} must be > 0, "
                        f"got {effs[name][p]}"
                    )
            if "stribeck" in effs:
                cols["sx"][k] = effs["stribeck"]["excess_Nm"]
                cols["sv"][k] = effs["stribeck"]["speed_rad_per_s"]
            if "position_ripple" in effs:
                r = effs["position_ripple"]
                cols["ra"][k] = r["amplitude_Nm"]
                cols["rn"][k] = r["cycles_per_rev"]
                cols["rp"][k] = r["phase_rad"]
            if "gravity" in effs:
                cols["ga"][k] = effs["gravity"]["amplitude_Nm"]
                cols["gp"][k] = effs["gravity"]["phase_rad"]
            if "armature_inductance" in effs:
                ind[k] = effs["armature_inductance"]["inductance_H"]
            if "backlash" in effs:
                cols["gap"][k] = effs["backlash"]["gap_rad"]
            comp[k] = "joint_compliance" in effs
            by_joint.append(effs)
        return cls(
            names=tuple(j.name for j in arm.joints),
            by_joint=tuple(by_joint),
            stribeck_excess_Nm=cols["sx"],
            stribeck_speed_rad_per_s=cols["sv"],
            ripple_amplitude_Nm=cols["ra"],
            ripple_cycles_per_rev=cols["rn"],
            ripple_phase_rad=cols["rp"],
            gravity_amplitude_Nm=cols["ga"],
            gravity_phase_rad=cols["gp"],
            inductance_H=ind,
            backlash_gap_rad=cols["gap"],
            compliance=comp,
        )

    @property
    def any(self) -> bool:
        """True when some joint has an effect."""
        return any(bool(e) for e in self.by_joint)

    @property
    def two_body(self) -> NDArray[np.bool_]:
        """Joints simulated as two bodies (backlash or compliance), (n,) bool."""
        has_backlash = np.array(["backlash" in e for e in self.by_joint], dtype=bool)
        return np.asarray(has_backlash | self.compliance, dtype=bool)

    def with_inductance(self, La_H: FloatArray) -> FloatArray:
        """The armature inductance to simulate, (n,), H: the effect's where given, else
        ``La_H`` (the motors' catalogue values)."""
        return np.where(
            np.isnan(self.inductance_H), np.asarray(La_H, dtype=float), self.inductance_H
        )

    def stribeck_Nm(self, speed_rad_per_s: FloatArray) -> FloatArray:
        """Stribeck part of the sliding friction, sign(θ̇m)·excess·exp(−(θ̇m/speed)²), N·m at the
        motor, same shape as the motor speed (…, n); 0 at rest."""
        w = np.asarray(speed_rad_per_s, dtype=float)
        return (
            np.sign(w)
            * self.stribeck_excess_Nm
            * np.exp(-((w / self.stribeck_speed_rad_per_s) ** 2))
        )

    def ripple_Nm(self, motor_angle_rad: FloatArray) -> FloatArray:
        """Position ripple A·sin(k·θm + φ), N·m at the motor, shape of θm (…, n)."""
        th = np.asarray(motor_angle_rad, dtype=float)
        return self.ripple_amplitude_Nm * np.sin(
            self.ripple_cycles_per_rev * th + self.ripple_phase_rad
        )

    def gravity_Nm(self, q: FloatArray) -> FloatArray:
        """Joint-angle load A·sin(q + φ), N·m at the motor, shape of q (…, n) (joint units)."""
        qq = np.asarray(q, dtype=float)
        return self.gravity_amplitude_Nm * np.sin(qq + self.gravity_phase_rad)

    def motor_load_Nm(
        self, q: FloatArray, qd: FloatArray, n: FloatArray, efficiency: FloatArray
    ) -> FloatArray:
        """Extra torque (…, n), N·m at the motor, the effects ask of a motor moving rigidly at
        q, q̇ (…, n) joint units: Stribeck excess + ripple + joint-angle load / η (``n`` motor
        rad per joint unit and ``efficiency``, (n,))."""
        qq = np.asarray(q, dtype=float)
        w = np.asarray(qd, dtype=float) * n
        return np.asarray(
            self.stribeck_Nm(w) + self.ripple_Nm(qq * n) + self.gravity_Nm(qq) / efficiency,
            dtype=float,
        )

    def coupling(
        self, motor_inertia_kg_m2: FloatArray, link_inertia_kg_m2: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Stiffness (N·m/rad) and damping (N·m·s/rad) of the two-body coupling, motor side,
        (n,) each: the compliance's where given, else the backlash contact — a critically
        damped 150 Hz spring on the reduced inertia Jm·JL/(Jm + JL) (as planner.sim.joint) —
        and 0 for rigid joints. Inertias (n,), kg·m², motor side."""
        jm = np.asarray(motor_inertia_kg_m2, dtype=float)
        jl = np.asarray(link_inertia_kg_m2, dtype=float)
        j_red = jm * jl / np.maximum(jm + jl, 1e-300)
        w_c = 2.0 * math.pi * _CONTACT_HZ
        k = np.zeros(len(self.names))
        c = np.zeros(len(self.names))
        for i, e in enumerate(self.by_joint):
            if "joint_compliance" in e:
                k[i] = e["joint_compliance"]["stiffness_Nm_per_rad"]
                c[i] = e["joint_compliance"]["damping_Nm_s_per_rad"]
            elif "backlash" in e:
                k[i] = j_red[i] * w_c**2
                c[i] = 2.0 * j_red[i] * w_c
        return k, c


def _pwl(x: float, xs: tuple[float, ...], ys: tuple[float, ...]) -> float:
    """Piecewise-linear through (xs, ys), held constant beyond the ends (as the kernel's)."""
    if x <= xs[0]:
        return ys[0]
    if x >= xs[-1]:
        return ys[-1]
    i = 0
    while xs[i + 1] <= x:
        i += 1
    return ys[i] + (x - xs[i]) * (ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i])


def _pwl_array(x: FloatArray, xs: tuple[float, ...], ys: tuple[float, ...]) -> FloatArray:
    """:func:`_pwl` for an array of x (same formula, so the same numbers to rounding)."""
    xa, ya = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    if xa.size < 2:
        return np.full(x.shape, ya[0])
    i = np.clip(np.searchsorted(xa, x, side="right") - 1, 0, xa.size - 2)
    y = ya[i] + (x - xa[i]) * (ya[i + 1] - ya[i]) / (xa[i + 1] - xa[i])
    return np.where(x <= xa[0], ya[0], np.where(x >= xa[-1], ya[-1], y))


@dataclass(frozen=True)
class LoadTerm:
    """One term of a :class:`TabulatedLoad`: ``out[joint] += gain · P · S · R`` with

    - P = the piecewise-linear function through (``position_knots``, ``position_values``) of
      ``q[position_joint]`` (joint units), constant beyond the end knots; 1 without knots;
    - S = tanh(q̇[velocity_joint] / ``velocity_scale``) (a smoothed sign of the motion, scale
      in joint units per s); 1 when ``velocity_scale`` is None. With ``velocity_sense`` ±1 the
      term acts only while s·q̇ > 0 (e.g. soil that resists the tool going in, not out);
    - R = the piecewise-linear function through (``time_knots_s``, ``time_values``) of the
      time, s; 1 without knots.

    Attributes:
        joint: index of the joint the force/torque acts on (joint order).
        gain: amplitude, N|N·m, signed along +q.
    """

    joint: int
    gain: float
    position_joint: int = 0
    position_knots: tuple[float, ...] = ()
    position_values: tuple[float, ...] = ()
    velocity_joint: int = 0
    velocity_scale: float | None = None
    velocity_sense: float = 0.0
    time_knots_s: tuple[float, ...] = ()
    time_values: tuple[float, ...] = ()


@dataclass(frozen=True)
class TabulatedLoad:
    """An ``ExternalLoad`` in a declared form: a sum of :class:`LoadTerm` s, each a gain times
    piecewise-linear functions of one joint position and of time and a smoothed sign of one
    joint velocity. It is a callable ``load(t_s, q, qd) -> (n,)`` like any external load (the
    Python engine calls it), and its form lets the compiled engine evaluate it itself, with
    no call back into Python per substep (see :class:`ArmSimulator`).

    Attributes:
        dof: number of joints n.
        terms: the terms.

    Raises:
        InputError: a joint index out of range, knots that are not strictly increasing or do
            not match their values, non-finite numbers, a scale ≤ 0 or a sense not in
            {−1, 0, 1}.
    """

    dof: int
    terms: tuple[LoadTerm, ...]

    def __post_init__(self) -> None:
        n = int(self.dof)
        for k, term in enumerate(self.terms):
            where = f"TabulatedLoad.terms[{k}]"
            for name in ("joint", "position_joint", "velocity_joint"):
                idx = getattr(term, name)
                if not 0 <= int(idx) < n:
                    raise InputError(f"{where}.{name} = {idx} is not a joint index 0…{n - 1}")
            for kn, vn in (("position_knots", "position_values"), ("time_knots_s", "time_values")):
                xs, ys = getattr(term, kn), getattr(term, vn)
                if len(xs) != len(ys):
                    raise InputError(f"{where}: {kn} and {vn} must have the same length")
                if not all(math.isfinite(float(v)) for v in (*xs, *ys)):
                    raise InputError(f"{where}: {kn} and {vn} must be finite numbers")
                if any(b <= a for a, b in itertools.pairwise(xs)):
                    raise InputError(f"{where}.{kn} must be strictly increasing")
            if not math.isfinite(float(term.gain)):
                raise InputError(f"{where}.gain must be a finite number, got {term.gain}")
            sc = term.velocity_scale
            if sc is not None and not (math.isfinite(float(sc)) and sc > 0.0):
                raise InputError(f"{where}.velocity_scale must be > 0 (or None), got {sc}")
            if term.velocity_sense not in (-1.0, 0.0, 1.0):
                raise InputError(
                    f"{where}.velocity_sense must be -1, 0 or 1, got {term.velocity_sense}"
                )

    def __call__(self, t_s: float, q: FloatArray, qd: FloatArray) -> FloatArray:
        """Joint-side loads (n,), N|N·m, at time t_s (s) and state q, qd (n,)."""
        out = [0.0] * self.dof
        for term in self.terms:
            f = term.gain
            if term.position_knots:
                f *= _pwl(float(q[term.position_joint]), term.position_knots, term.position_values)
            if term.velocity_scale is not None:
                v = float(qd[term.velocity_joint])
                s = term.velocity_sense
                f = 0.0 if s != 0.0 and s * v <= 0.0 else f * math.tanh(v / term.velocity_scale)
            if term.time_knots_s:
                f *= _pwl(float(t_s), term.time_knots_s, term.time_values)
            out[term.joint] += f
        return np.array(out)

    def evaluate(self, t_s: FloatArray, q: FloatArray, qd: FloatArray) -> FloatArray:
        """The loads along a series: times (K,), s, states (K, n) → (K, n), N|N·m."""
        t = np.asarray(t_s, dtype=float).reshape(-1)
        out = np.zeros((t.size, self.dof))
        for term in self.terms:
            f = np.full(t.size, float(term.gain))
            if term.position_knots:
                x = q[:, term.position_joint]
                f = f * _pwl_array(x, term.position_knots, term.position_values)
            if term.velocity_scale is not None:
                v = qd[:, term.velocity_joint]
                s = term.velocity_sense
                off = (s * v <= 0.0) if s != 0.0 else np.zeros(t.size, dtype=bool)
                f = np.where(off, 0.0, f * np.tanh(v / term.velocity_scale))
            if term.time_knots_s:
                f = f * _pwl_array(t, term.time_knots_s, term.time_values)
            out[:, term.joint] += f
        return out

    def packed(self) -> tuple[NDArray[np.int64], FloatArray, FloatArray, FloatArray]:
        """The form as the compiled kernel reads it: integer rows (m, 7) [joint, position
        joint, velocity joint, position knots offset, count, time knots offset, count], float
        rows (m, 3) [gain, velocity scale (0: none), sense], knots and values concatenated."""
        li = np.zeros((len(self.terms), 7), dtype=np.int64)
        lf = np.zeros((len(self.terms), 3))
        xs: list[float] = []
        ys: list[float] = []
        for k, term in enumerate(self.terms):
            li[k, :3] = (term.joint, term.position_joint, term.velocity_joint)
            li[k, 3:5] = (len(xs), len(term.position_knots))
            xs += [float(v) for v in term.position_knots]
            ys += [float(v) for v in term.position_values]
            li[k, 5:7] = (len(xs), len(term.time_knots_s))
            xs += [float(v) for v in term.time_knots_s]
            ys += [float(v) for v in term.time_values]
            sc = term.velocity_scale
            lf[k] = (term.gain, 0.0 if sc is None else sc, term.velocity_sense)
        return li, lf, np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)


def _as_2d(x: object, name: str, rows: int, cols: int) -> FloatArray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 1 and cols == 1:
        a = a[:, None]
    if a.shape != (rows, cols):
        raise InputError(f"{name} must have shape ({rows}, {cols}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be finite numbers")
    return a


@dataclass(frozen=True)
class ArmReference:
    """A joint-space reference to track, sampled at increasing times.

    Attributes:
        time_s: sample times, shape (T,), s, strictly increasing.
        q: positions, shape (T, n), m|rad.
        qd: velocities, shape (T, n), m/s|rad/s.
        qdd: accelerations, shape (T, n), m/s²|rad/s².
        voltage_ff_V: optional feedforward voltage per sample, shape (T, n), V (e.g. a plan's
            own voltages); None: the simulator computes it from the inverse model.
    """

    time_s: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    voltage_ff_V: FloatArray | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.time_s, dtype=float).reshape(-1)
        if t.size < 1 or not np.all(np.isfinite(t)):
            raise InputError("ArmReference.time_s must be a non-empty series of finite times")
        if t.size > 1 and not np.all(np.diff(t) > 0.0):
            raise InputError("ArmReference.time_s must be strictly increasing")
        q = np.asarray(self.q, dtype=float)
        if q.ndim != 2 or q.shape[0] != t.size:
            raise InputError(f"ArmReference.q must have shape ({t.size}, n), got {q.shape}")
        n = q.shape[1]
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "q", _as_2d(q, "ArmReference.q", t.size, n))
        object.__setattr__(self, "qd", _as_2d(self.qd, "ArmReference.qd", t.size, n))
        object.__setattr__(self, "qdd", _as_2d(self.qdd, "ArmReference.qdd", t.size, n))
        if self.voltage_ff_V is not None:
            v = _as_2d(self.voltage_ff_V, "ArmReference.voltage_ff_V", t.size, n)
            object.__setattr__(self, "voltage_ff_V", v)

    @property
    def dof(self) -> int:
        """Number of joints."""
        return int(self.q.shape[1])

    @classmethod
    def hold(cls, q: FloatArray | Sequence[float], duration_s: float) -> ArmReference:
        """A reference that holds ``q`` (n,), m|rad, still for ``duration_s``."""
        qv = np.asarray(q, dtype=float).reshape(1, -1)
        z = np.zeros_like(qv)
        return cls(
            time_s=np.array([0.0, float(duration_s)]),
            q=np.vstack([qv, qv]),
            qd=np.vstack([z, z]),
            qdd=np.vstack([z, z]),
        )

    def sample(self, t_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Reference at times ``t_s`` (K,): q, qd, qdd each (K, n).

        Cubic Hermite in q (from qd) and in qd (from qdd), linear in qdd. Before the first
        sample it is the first sample; after the last it holds the last position at rest.
        """
        t = np.asarray(t_s, dtype=float)
        T = self.time_s
        if T.size == 1:
            k = t.size
            return (
                np.repeat(self.q, k, axis=0),
                np.zeros((k, self.dof)),
                np.zeros((k, self.dof)),
            )
        tc = np.clip(t, T[0], T[-1])
        j = np.clip(np.searchsorted(T, tc, side="right") - 1, 0, T.size - 2)
        dt = (T[j + 1] - T[j])[:, None]
        s = ((tc - T[j])[:, None]) / dt
        h00 = 2 * s**3 - 3 * s**2 + 1
        h10 = s**3 - 2 * s**2 + s
        h01 = -2 * s**3 + 3 * s**2
        h11 = s**3 - s**2
        q = (
            h00 * self.q[j]
            + h10 * dt * self.qd[j]
            + h01 * self.q[j + 1]
            + h11 * dt * self.qd[j + 1]
        )
        qd = (
            h00 * self.qd[j]
            + h10 * dt * self.qdd[j]
            + h01 * self.qd[j + 1]
            + h11 * dt * self.qdd[j + 1]
        )
        qdd = (1 - s) * self.qdd[j] + s * self.qdd[j + 1]
        after = (t > T[-1])[:, None]
        before = (t < T[0])[:, None]
        q = np.where(after, self.q[-1], np.where(before, self.q[0], q))
        qd = np.where(after, 0.0, np.where(before, self.qd[0], qd))
        qdd = np.where(after | before, 0.0, qdd)
        return q, qd, qdd


@dataclass(frozen=True)
class ControllerConfig:
    """The joint controller run inside :meth:`ArmSimulator.track`.

    Attributes:
        rate_hz: control rate (zero-order hold of the voltage), Hz.
        kp: proportional gains, V per joint unit (V/m | V/rad), shape (n,); None: derived.
        kd: derivative gains, V·s per joint unit, shape (n,); None: derived.
        feedforward: add the inverse-model voltage along the reference.
        load_feedforward: include ``external_load`` / ``tool_force`` evaluated along the
            reference in that feedforward (a controller that knows the expected soil load).
        bandwidth_hz: closed-loop natural frequency of the derived gains, Hz (None: rate/100,
            10 Hz at 1 kHz: well inside the sampling and velocity-filter lags, and small enough
            that one encoder count of velocity noise moves the voltage by about a volt).
        damping_ratio: closed-loop damping ratio of the derived gains (0.7: the least
            derivative gain, hence encoder noise, for a well-damped response).
        velocity_filter_hz: cut-off of the low-pass on the encoder's backward difference, Hz
            (None: 2 × bandwidth; one count per 1 ms tick is 15.7 rad/s at the motor, so the
            filter is what keeps the derivative term from chattering the voltage).
        quantised_encoder: read whole encoder counts (False: the exact motor angle).
        filter_reference_velocity: pass the reference through the same velocity estimator
            (backward difference + low-pass) before the derivative term compares it with the
            encoder's estimate, so the derivative acts on the filtered rate of the position
            error and the estimator's lag does not read as a tracking error while the plan
            accelerates (False: compare with the reference velocity itself).
    """

    rate_hz: float = 1000.0
    kp: Sequence[float] | None = None
    kd: Sequence[float] | None = None
    feedforward: bool = True
    load_feedforward: bool = True
    bandwidth_hz: float | None = None
    damping_ratio: float = 0.7
    velocity_filter_hz: float | None = None
    quantised_encoder: bool = True
    filter_reference_velocity: bool = False


@dataclass(frozen=True)
class ControllerGains:
    """The gains a tracking run used (derived or given), each shape (n,).

    Attributes:
        kp_V_per_unit: V per m|rad of joint error.
        kd_V_s_per_unit: V·s per m|rad of joint velocity error.
        inertia_motor_kg_m2: the I_eq the derivation used (motor side).
        bandwidth_hz, velocity_filter_hz: scalars, Hz.
    """

    kp_V_per_unit: FloatArray
    kd_V_s_per_unit: FloatArray
    inertia_motor_kg_m2: FloatArray
    bandwidth_hz: float
    velocity_filter_hz: float


@dataclass(frozen=True)
class EnergyLedger:
    """Where the energy of a run went, per joint (n,) unless said otherwise, J.

    ``electrical_in_J + external_work_J = copper_J + magnetic_J + conversion_J + friction_J +
    transmission_J + impact_J + (kinetic_end_J − kinetic_start_J) + (potential_end_J −
    potential_start_J)`` up to the integrator's error (:attr:`residual_J`). ``conversion_J`` is
    (Kb − Km)·i·θ̇m: a motor whose catalogue Km and Kb differ is not quite lossless.
    Kinetic energy includes the rotors' ½·Jm·θ̇m²; kinetic/potential/impact/residual are totals.
    """

    electrical_in_J: FloatArray
    copper_J: FloatArray
    magnetic_J: FloatArray
    conversion_J: FloatArray
    friction_J: FloatArray
    transmission_J: FloatArray
    external_work_J: FloatArray
    impact_J: float
    kinetic_start_J: float
    kinetic_end_J: float
    potential_start_J: float
    potential_end_J: float

    @property
    def residual_J(self) -> float:
        """Energy in minus energy accounted for, J (0 for an exact integrator)."""
        inflow = float(np.sum(self.electrical_in_J) + np.sum(self.external_work_J))
        out = float(
            np.sum(self.copper_J)
            + np.sum(self.magnetic_J)
            + np.sum(self.conversion_J)
            + np.sum(self.friction_J)
            + np.sum(self.transmission_J)
        )
        out += self.impact_J + self.kinetic_end_J - self.kinetic_start_J
        out += self.potential_end_J - self.potential_start_J
        return inflow - out


@dataclass(frozen=True)
class SimEvent:
    """A change of the friction regime: ``kind`` is "stick", "breakaway" or "limit".

    Attributes:
        time_s: when, s (inside a step: at the crossing).
        joint: joint index; joint_name: its name.
        kind: "stick" (velocity crossed zero and stiction held), "breakaway" (stiction
            exceeded), "limit" (hit an end stop).
    """

    time_s: float
    joint: int
    joint_name: str
    kind: str


@dataclass(frozen=True)
class SimResult:
    """Time series of a simulated run, sample k at ``time_s[k]``; (T, n) in joint order.

    Attributes:
        time_s: sample times, (T,), s.
        q, qd: joint positions (m|rad) and velocities (m/s|rad/s) at the samples.
        motor_angle_rad: θm, motor radians: n·q (zero at q = 0), or for a two-body joint
            (backlash, compliance) the rotor's own angle.
        encoder_counts: whole encoder counts floor(θm / (2π/counts_per_rev)), int64.
        current_A: armature current averaged over [t_k, t_{k+1}) (the last sample: the
            current at that instant), A; Σ V·i·Δt is the electrical energy.
        voltage_V: terminal voltage applied (held) over [t_k, t_{k+1}), V.
        p_tool_in_base_m: tool-tip position, (T, 3), m, base axes.
        stuck: joint held by stiction (or an end stop) at the sample, bool.
        current_abs_max_A: largest |i| inside [t_k, t_{k+1}), A.
        current_sq_mean_A2: mean of i² over [t_k, t_{k+1}), A² (for RMS current).
        saturated: the controller clipped the voltage at ±V_max (False in open loop).
        q_ref, p_ref_in_base_m, tool_error_m: tracking runs only — the reference at the samples
            (T, n), its tool tip (T, 3) and |p − p_ref| (T,), m; None in open loop.
        events: stick, breakaway and end-stop events in time order.
        energy: the energy ledger of the whole run.
        joint_names: names, in order.
        dt_s: integration substep used, s.
        gains: the controller gains (tracking runs), else None.
        motor_speed_rad_per_s: rotor speeds θ̇m (T, n), rad/s (n·q̇ for rigid joints; the
            rotor's own speed for two-body joints, see :class:`ArmEffects`).
    """

    time_s: FloatArray
    q: FloatArray
    qd: FloatArray
    motor_angle_rad: FloatArray
    encoder_counts: NDArray[np.int64]
    current_A: FloatArray
    voltage_V: FloatArray
    p_tool_in_base_m: FloatArray
    stuck: NDArray[np.bool_]
    current_abs_max_A: FloatArray
    current_sq_mean_A2: FloatArray
    saturated: NDArray[np.bool_]
    events: tuple[SimEvent, ...]
    energy: EnergyLedger
    joint_names: tuple[str, ...]
    dt_s: float
    q_ref: FloatArray | None = None
    p_ref_in_base_m: FloatArray | None = None
    tool_error_m: FloatArray | None = None
    gains: ControllerGains | None = None
    motor_speed_rad_per_s: FloatArray | None = None

    def rms_current_A(self, start_s: float | None = None, end_s: float | None = None) -> FloatArray:
        """RMS armature current over [start_s, end_s] (default: the whole run), (n,), A."""
        t = self.time_s
        if t.size < 2:
            return np.abs(self.current_A[0]).astype(float)
        dt = np.diff(t)
        lo = t[0] if start_s is None else start_s
        hi = t[-1] if end_s is None else end_s
        sel = (t[:-1] >= lo - 1e-12) & (t[1:] <= hi + 1e-12)
        if not np.any(sel):
            raise InputError(f"no samples between {lo} s and {hi} s")
        w = dt[sel][:, None]
        return np.sqrt(np.sum(self.current_sq_mean_A2[:-1][sel] * w, axis=0) / np.sum(w))

    @property
    def max_tool_error_m(self) -> float:
        """Largest tool-tip tracking error, m (nan in open loop)."""
        if self.tool_error_m is None:
            return float("nan")
        return float(np.max(self.tool_error_m))

    def events_of(self, joint: int, kind: str | None = None) -> list[SimEvent]:
        """The events of one joint (optionally of one kind)."""
        return [e for e in self.events if e.joint == joint and (kind is None or e.kind == kind)]


class _Engine:
    """State and substep of one run (internal; allocated per run).

    The state is kept in Python lists of floats and the per-joint arithmetic is written out
    joint by joint: for 3 joints that is several times faster than numpy on (3,) arrays, whose
    per-call overhead would dominate the step. Only pinocchio sees numpy arrays.
    """

    def __init__(
        self,
        sim: ArmSimulator,
        t0: float,
        q0: FloatArray,
        qd0: FloatArray,
    ) -> None:
        a = sim.actuators
        self.sim = sim
        self.nj = nj = sim.dof
        self.rng = range(nj)
        self.model = pin.Model(sim.rigid_body.pinocchio_model)  # armature is mutated here
        self.data = self.model.createData()
        self._arm_key: tuple[float, ...] = ()
        self.t = t0
        self.q: list[float] = [float(x) for x in q0]
        self.qd: list[float] = [float(x) for x in qd0]
        self.s: list[float] = [float(np.sign(x)) for x in qd0]  # sense of motion, 0 = stuck
        self.lim: list[float] = [0.0] * nj  # −1/+1: stuck at the lower/upper end stop

        def lst(x: FloatArray) -> list[float]:
            return [float(v) for v in np.asarray(x, dtype=float)]

        self.n = lst(a.n)
        self.eta = lst(a.efficiency)
        self.neta = lst(a.n * a.efficiency)
        self.Jm = lst(a.J_motor_kg_m2)
        self.arm0 = lst(a.efficiency * a.n**2 * a.J_motor_kg_m2)
        self.Km, self.Kb, self.Ra, self.La = lst(a.Km), lst(a.Kb), lst(a.Ra), lst(a.La)
        self.cp, self.cn = lst(a.coulomb_pos_Nm), lst(a.coulomb_neg_Nm)
        self.bp, self.bn = lst(a.viscous_pos), lst(a.viscous_neg)
        eff = sim.effects
        # Stribeck: friction at zero speed is |c_s| + excess, so breaking away needs at least it.
        self.brk_pos = lst(np.maximum(a.stiction_Nm, a.coulomb_pos_Nm + eff.stribeck_excess_Nm))
        self.brk_neg = lst(np.maximum(a.stiction_Nm, -a.coulomb_neg_Nm + eff.stribeck_excess_Nm))
        self.sx, self.sv = lst(eff.stribeck_excess_Nm), lst(eff.stribeck_speed_rad_per_s)
        self.r_a, self.r_k = lst(eff.ripple_amplitude_Nm), lst(eff.ripple_cycles_per_rev)
        self.r_p = lst(eff.ripple_phase_rad)
        self.g_a, self.g_p = lst(eff.gravity_amplitude_Nm), lst(eff.gravity_phase_rad)
        self.has_ripple = any(x != 0.0 for x in self.r_a)
        self.has_gef = any(x != 0.0 for x in self.g_a)
        self.has_str = any(x != 0.0 for x in self.sx)
        # Two-body joints (backlash / compliance): the rotor's own state and the coupling.
        self.tb = [bool(x) for x in eff.two_body]
        self.tb_idx = [j for j in range(nj) if self.tb[j]]
        self.fs = lst(a.stiction_Nm)
        self.kc, self.cc = lst(sim.coupling_stiffness), lst(sim.coupling_damping)
        self.half_gap = lst(0.5 * eff.backlash_gap_rad)
        self.thm: list[float] = [self.n[j] * self.q[j] for j in range(nj)]  # rotor angle, rad
        self.wm: list[float] = [self.n[j] * self.qd[j] for j in range(nj)]  # rotor speed, rad/s
        self.tc: list[float] = [0.0] * nj  # coupling torque on the rotor, N·m (motor side)
        for j in self.tb_idx:
            self.s[j] = 1.0  # the link side has no friction: never held by stiction
            self.brk_pos[j] = self.brk_neg[j] = 1e-12  # ... only by an end stop
        self._rip: list[float] = [0.0] * nj  # ripple over the substep, N·m at the motor
        self._gef: list[float] = [0.0] * nj  # joint-angle load, joint side, N|N·m
        self._str: list[float] = [0.0] * nj  # Stribeck excess at the step's speed, N·m
        self.lower, self.upper = lst(sim.lower), lst(sim.upper)
        self.bounded = [not bool(c) for c in sim.continuous]
        M = sim.rigid_body.mass_matrix(np.asarray(self.q))
        self.lock = _LOCK_FACTOR * max(
            1.0, float(np.max(np.diag(M) + a.efficiency * a.n**2 * a.J_motor_kg_m2))
        )
        self.i: list[float] = [0.0] * nj  # armature current (a state only where La > 0)
        self.has_L = any(x > 0.0 for x in self.La)
        self.events: list[SimEvent] = []
        # Energy accumulators, J.
        self.e_in, self.e_cu, self.e_mag = [0.0] * nj, [0.0] * nj, [0.0] * nj
        self.e_conv, self.e_fr, self.e_tr = [0.0] * nj, [0.0] * nj, [0.0] * nj
        self.e_ext = [0.0] * nj
        self.e_imp = 0.0
        # Interval accumulators (reset by the caller at each sample).
        self.acc_i, self.acc_i2, self.acc_imax = [0.0] * nj, [0.0] * nj, [0.0] * nj
        self.acc_t = 0.0
        self.fid = sim._tool_frame
        self.ext = sim.external_load
        self.tool = sim.tool_force
        self._zero = [0.0] * nj

    # ------------------------------------------------------------------ loads
    def _loads(self, t: float, q: FloatArray, qd: FloatArray) -> list[float]:
        if self.ext is None and self.tool is None:
            return self._zero
        tau = np.zeros(self.nj)
        if self.ext is not None:
            tau += self.sim._check_load(self.ext(t, q.copy(), qd.copy()))
        if self.tool is not None:
            J = pin.computeFrameJacobian(
                self.model, self.data, q, self.fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )[:3]
            p = np.array(self.data.oMf[self.fid].translation)
            f = self.sim._check_force(self.tool(t, p, J @ qd))
            tau += J.T @ f
        return [float(x) for x in tau]

    # ---------------------------------------------------------------- solving
    def _solve(
        self,
        h: float,
        V: list[float],
        qm: FloatArray,
        tau_ext: list[float],
        blocked: list[bool],
    ) -> tuple[list[float], list[float], list[float], list[float]]:
        """Mid-step solution for a step of length h with the current stuck set, releasing
        joints whose holding torque exceeds breakaway. Returns w = (q̇⁺ − q̇)/h, the mid-step
        velocity u, the mid-step current and the friction torque at the motor."""
        rng = self.rng
        qd, s = self.qd, self.s
        n, neta, Km, Kb, La, Ra = self.n, self.neta, self.Km, self.Kb, self.La, self.Ra
        half = 0.5 * h
        Ra_e = [Ra[j] + 2.0 * La[j] / h for j in rng] if self.has_L else Ra
        V_e = [V[j] + 2.0 * La[j] / h * self.i[j] for j in rng] if self.has_L else V
        qd_np = np.array(qd)
        while True:
            tau = [0.0] * self.nj
            arm = [0.0] * self.nj
            c_s = [0.0] * self.nj
            b_s = [0.0] * self.nj
            any_stuck = False
            for j in rng:
                sj = s[j]
                if self.tb[j]:
                    # Two-body joint: only the link side is in the rigid body, driven through
                    # the coupling (its rotor is advanced in _advance_rotors).
                    tau[j] = neta[j] * self.tc[j] + tau_ext[j] - self._gef[j]
                    arm[j] = self.lock if sj == 0.0 else 0.0
                    any_stuck = any_stuck or sj == 0.0
                    continue
                if sj > 0.0:
                    c, b = self.cp[j] + self._str[j], self.bp[j]
                elif sj < 0.0:
                    c, b = self.cn[j] - self._str[j], self.bn[j]
                else:
                    c, b = 0.0, self.bp[j]
                    any_stuck = True
                c_s[j], b_s[j] = c, b
                g = Km[j] / Ra_e[j]
                D = neta[j] * n[j] * (g * Kb[j] + b)
                tau[j] = (
                    neta[j] * (g * V_e[j] - c - self._rip[j])
                    + tau_ext[j]
                    - self._gef[j]
                    - D * qd[j]
                )
                arm[j] = self.lock if sj == 0.0 else self.arm0[j] + half * D
            key = tuple(arm)
            if key != self._arm_key:
                self.model.armature = np.array(arm)
                self._arm_key = key
            tau_np = np.array(tau)
            w = pin.aba(self.model, self.data, qm, qd_np, tau_np).tolist()
            if not any_stuck:
                break
            for j in rng:
                if s[j] == 0.0:
                    w[j] = 0.0
            rn = pin.rnea(self.model, self.data, qm, qd_np, np.array(w)).tolist()
            best, jb, hold_b = 1.0, -1, 0.0
            for j in rng:
                if s[j] != 0.0 or blocked[j]:
                    continue
                hold = (tau[j] - rn[j]) / neta[j]
                if hold > 0.0:
                    r = 0.0 if self.lim[j] > 0.0 else hold / self.brk_pos[j]
                else:
                    r = 0.0 if self.lim[j] < 0.0 else -hold / self.brk_neg[j]
                if r > best:
                    best, jb, hold_b = r, j, hold
            if jb < 0:
                break
            s[jb] = 1.0 if hold_b > 0.0 else -1.0
            self.lim[jb] = 0.0
            self.events.append(SimEvent(self.t, jb, self.sim.joint_names[jb], "breakaway"))
        u = [qd[j] + half * w[j] for j in rng]
        i_mid = [(V_e[j] - Kb[j] * n[j] * u[j]) / Ra_e[j] for j in rng]
        f = [c_s[j] + b_s[j] * n[j] * u[j] if s[j] != 0.0 else 0.0 for j in rng]
        return w, u, i_mid, f

    def _commit(
        self,
        h: float,
        V: list[float],
        w: list[float],
        u: list[float],
        i_mid: list[float],
        f: list[float],
        tau_ext: list[float],
    ) -> None:
        n, Kb, Km, Ra, La = self.n, self.Kb, self.Km, self.Ra, self.La
        q, qd, cur = self.q, self.qd, self.i
        for j in self.rng:
            nj = n[j]
            qd_new = qd[j] + h * w[j]
            if self.tb[j]:  # the link side of a two-body joint; its rotor: _advance_rotors
                self.e_ext[j] += h * (tau_ext[j] - self._gef[j]) * u[j]
                self.e_tr[j] -= h * self.neta[j] * self.tc[j] * u[j]
                q[j] = q[j] + h * u[j]
                qd[j] = qd_new
                continue
            wm = nj * u[j]
            im = i_mid[j]
            if La[j] > 0.0:
                i_start = cur[j]
                i_new = 2.0 * im - i_start
                self.e_mag[j] += 0.5 * La[j] * (i_new * i_new - i_start * i_start)
            else:
                i_start = (V[j] - Kb[j] * nj * qd[j]) / Ra[j]
                i_new = (V[j] - Kb[j] * nj * qd_new) / Ra[j]
            self.e_in[j] += h * V[j] * im
            self.e_cu[j] += h * Ra[j] * im * im
            self.e_conv[j] += h * (Kb[j] - Km[j]) * im * wm
            self.e_fr[j] += h * f[j] * wm
            if self.eta[j] != 1.0:
                net = Km[j] * im - self.Jm[j] * nj * w[j] - f[j] - self._rip[j]
                self.e_tr[j] += h * (1.0 - self.eta[j]) * net * wm
            # the effects' position-dependent loads count as work done on the joint
            self.e_ext[j] += h * ((tau_ext[j] - self._gef[j]) * u[j] - self._rip[j] * wm)
            self.acc_i[j] += h * im
            self.acc_i2[j] += h * im * im
            big = max(abs(i_start), abs(i_new))
            if big > self.acc_imax[j]:
                self.acc_imax[j] = big
            q[j] = q[j] + h * u[j]
            qd[j] = qd_new
            cur[j] = i_new
        self.acc_t += h
        self.t += h

    def _kinetic(
        self,
        q: FloatArray | list[float],
        qd: FloatArray | list[float],
        rotor_speed: FloatArray | list[float] | None = None,
    ) -> float:
        """Kinetic energy, J: links + rotors (rotor speeds (n,), rad/s; default n·q̇, with the
        two-body joints' own rotor speeds)."""
        qa, qda = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        M = self.sim.rigid_body.mass_matrix(qa)
        if rotor_speed is None:
            rotor_speed = self.motor_speeds(qda.tolist())
        wm = np.asarray(rotor_speed, dtype=float)
        return 0.5 * float(qda @ M @ qda) + 0.5 * float(np.sum(np.asarray(self.Jm) * wm**2))

    def motor_angles(self) -> list[float]:
        """Rotor angles θm (n,), rad: n·q, or the two-body joints' own rotor angle."""
        return [self.thm[j] if self.tb[j] else self.n[j] * self.q[j] for j in self.rng]

    def motor_speeds(self, qd: list[float] | None = None) -> list[float]:
        """Rotor speeds θ̇m (n,), rad/s: n·q̇, or the two-body joints' own rotor speed."""
        v = self.qd if qd is None else qd
        return [self.wm[j] if self.tb[j] else self.n[j] * v[j] for j in self.rng]

    def stuck_list(self) -> list[bool]:
        """Joints held by stiction or an end stop (two-body joints: the rotor at rest)."""
        return [self.wm[j] == 0.0 if self.tb[j] else self.s[j] == 0.0 for j in self.rng]

    def _effect_loads(self, h: float, qm: list[float]) -> None:
        """The effects' loads for a substep of length h from the present state: ripple averaged
        over the rotor's predicted travel, the joint-angle load at the mid-step position qm,
        the Stribeck excess at the present speed, the two-body coupling torques."""
        rng = self.rng
        if self.has_ripple:
            th0 = self.motor_angles()
            w0 = self.motor_speeds()
            for j in rng:
                A = self.r_a[j]
                if A == 0.0:
                    continue
                a0 = self.r_k[j] * th0[j] + self.r_p[j]
                da = self.r_k[j] * w0[j] * h
                # mean of A·sin over [a0, a0 + da]: the exact impulse at constant speed, so a
                # ripple faster than the substep averages out instead of aliasing
                if abs(da) > 1e-6:
                    self._rip[j] = A * (math.cos(a0) - math.cos(a0 + da)) / da
                else:
                    self._rip[j] = A * math.sin(a0 + 0.5 * da)
        if self.has_gef:
            for j in rng:
                if self.g_a[j] != 0.0:
                    self._gef[j] = self.n[j] * self.g_a[j] * math.sin(qm[j] + self.g_p[j])
        if self.has_str:
            for j in rng:
                if self.sx[j] != 0.0:
                    w = self.wm[j] if self.tb[j] else self.n[j] * self.qd[j]
                    self._str[j] = self.sx[j] * math.exp(-((w / self.sv[j]) ** 2))
        for j in self.tb_idx:
            d = self.thm[j] - self.n[j] * self.q[j]
            hg = self.half_gap[j]
            if hg > 0.0 and -hg <= d <= hg:
                self.tc[j] = 0.0
                continue
            e = d - hg if d > hg else (d + hg if hg > 0.0 else d)
            self.tc[j] = self.kc[j] * e + self.cc[j] * (self.wm[j] - self.n[j] * self.qd[j])

    def _advance_rotors(self, h: float, V: list[float]) -> None:
        """Advance the rotors of the two-body joints by h with the coupling torque of the
        step's start: the single-joint kernel of planner.sim.joint (semi-implicit Euler,
        viscous and back-EMF damping implicit, current by its exact exponential)."""
        for j in self.tb_idx:
            Km, Kb, Ra, La, Jm = self.Km[j], self.Kb[j], self.Ra[j], self.La[j], self.Jm[j]
            w, th, vj = self.wm[j], self.thm[j], V[j]
            i0 = self.i[j] if La > 0.0 else (vj - Kb * w) / Ra
            if La > 0.0:
                i_inf = (vj - Kb * w) / Ra
                cur = i_inf + (self.i[j] - i_inf) * math.exp(-h * Ra / La)
                tau_m, b_el = Km * cur, 0.0
            else:
                cur = 0.0
                tau_m, b_el = Km * vj / Ra, Km * Kb / Ra
            drive = tau_m - self._rip[j] - self.tc[j]
            if w == 0.0:
                sgn = 1.0 if drive > self.fs[j] else (-1.0 if drive < -self.fs[j] else 0.0)
            else:
                sgn = 1.0 if w > 0.0 else -1.0
            fr, bv, w_new = 0.0, 0.0, 0.0
            if sgn != 0.0:
                fr, bv = (self.cp[j], self.bp[j]) if sgn > 0.0 else (self.cn[j], self.bn[j])
                fr += sgn * self._str[j]
                w_new = (Jm * w + h * (drive - fr)) / (Jm + h * (bv + b_el))
                if w_new * sgn <= 0.0:
                    frac = w / (w - w_new) if w != 0.0 else 0.0
                    th_new = th + 0.5 * w * frac * h
                    w_new = 0.0
                else:
                    th_new = th + h * w_new
            else:
                th_new = th
            if w == 0.0 and w_new != 0.0:
                self.events.append(SimEvent(self.t - h, j, self.sim.joint_names[j], "breakaway"))
            elif w != 0.0 and w_new == 0.0:
                self.events.append(SimEvent(self.t, j, self.sim.joint_names[j], "stick"))
            dth = th_new - th
            if La > 0.0:
                i_new = cur
                im = 0.5 * (i0 + i_new)
                self.e_mag[j] += 0.5 * La * (i_new * i_new - i0 * i0)
            else:
                i_new = (vj - Kb * w_new) / Ra
                im = i_new
            self.e_in[j] += h * vj * im
            self.e_cu[j] += h * Ra * im * im
            self.e_conv[j] += (Kb - Km) * im * dth
            self.e_fr[j] += (fr + bv * w_new) * dth
            self.e_ext[j] -= self._rip[j] * dth
            self.e_tr[j] += self.tc[j] * dth
            self.acc_i[j] += h * im
            self.acc_i2[j] += h * im * im
            big = max(abs(i0), abs(i_new))
            if big > self.acc_imax[j]:
                self.acc_imax[j] = big
            self.i[j] = i_new
            self.thm[j] = th_new
            self.wm[j] = w_new

    def substep(self, h: float, V: list[float]) -> None:
        """Advance by h with voltage V (n,), splitting at zero-velocity and end-stop events."""
        qm_l = [self.q[j] + 0.5 * h * self.qd[j] for j in self.rng]
        self._effect_loads(h, qm_l)
        self._substep_links(h, V, qm_l)
        if self.tb_idx:
            self._advance_rotors(h, V)

    def _substep_links(self, h: float, V: list[float], qm_l: list[float]) -> None:
        rng = self.rng
        qm = np.array(qm_l)
        tau_ext = self._loads(self.t + 0.5 * h, qm, np.array(self.qd))
        remaining = h
        blocked = [False] * self.nj
        for _ in range(4 * self.nj + 8):
            s_before = list(self.s)
            w, u, i_mid, f = self._solve(remaining, V, qm, tau_ext, blocked)
            s, q, qd = self.s, self.q, self.qd
            # Earliest event in this step: velocity through zero or an end stop.
            alpha, jev, kind = 1.0, -1, 0
            for j in rng:
                sj = s[j]
                if sj == 0.0:
                    continue
                qd_new = qd[j] + remaining * w[j]
                if sj * qd_new <= 0.0 and not self.tb[j]:
                    den = qd[j] - qd_new
                    a_v = qd[j] / den if (sj * qd[j] > 0.0 and den != 0.0) else 0.0
                    a_v = min(max(a_v, 0.0), 1.0)
                    if a_v < alpha or jev < 0:
                        alpha, jev, kind = a_v, j, 1
                if self.bounded[j]:
                    q_new = q[j] + remaining * u[j]
                    dq = q_new - q[j]
                    if q_new < self.lower[j] and u[j] < 0.0:
                        a_l = min(max((self.lower[j] - q[j]) / dq, 0.0), 1.0)
                        if a_l < alpha or jev < 0:
                            alpha, jev, kind = a_l, j, 2
                    elif q_new > self.upper[j] and u[j] > 0.0:
                        a_l = min(max((self.upper[j] - q[j]) / dq, 0.0), 1.0)
                        if a_l < alpha or jev < 0:
                            alpha, jev, kind = a_l, j, 3
            if jev < 0:
                self._commit(remaining, V, w, u, i_mid, f, tau_ext)
                return
            h1 = alpha * remaining
            if h1 > _EPS_T * h:
                w, u, i_mid, f = self._solve(h1, V, qm, tau_ext, blocked)
                self._commit(h1, V, w, u, i_mid, f, tau_ext)
                remaining -= h1
            j = jev
            ke0 = self._kinetic(self.q, self.qd) if kind >= 2 else 0.0
            if kind == 2:
                self.q[j] = self.lower[j]
                self.lim[j] = -1.0
            elif kind == 3:
                self.q[j] = self.upper[j]
                self.lim[j] = 1.0
            self.qd[j] = 0.0
            self.s[j] = 0.0
            if s_before[j] == 0.0:
                blocked[j] = True  # released and stopped at once: stiction holds this substep
            ev = "stick" if kind == 1 else "limit"
            self.events.append(SimEvent(self.t, j, self.sim.joint_names[j], ev))
            for k in rng:  # a sense that no longer matches its velocity: stopped too
                if self.tb[k]:
                    continue
                if self.s[k] != 0.0 and self.s[k] * self.qd[k] < 0.0:
                    self.qd[k] = 0.0
                    self.s[k] = 0.0
            if kind >= 2:
                self.e_imp += ke0 - self._kinetic(self.q, self.qd)
            if remaining <= _EPS_T * h:
                return
        w, u, i_mid, f = self._solve(remaining, V, qm, tau_ext, blocked)
        self._commit(remaining, V, w, u, i_mid, f, tau_ext)

    def advance(self, duration_s: float, V: list[float]) -> None:
        """Advance by ``duration_s`` with V (list, V) held, in equal substeps ≤ dt_s."""
        k = max(1, math.ceil(duration_s / self.sim.dt_s - 1e-9))
        h = duration_s / k
        for _ in range(k):
            self.substep(h, V)

    def reset_interval(self) -> None:
        z = [0.0] * self.nj
        self.acc_i, self.acc_i2, self.acc_imax = z, list(z), list(z)
        self.acc_t = 0.0


_CLOSED_FORM_CACHE: weakref.WeakKeyDictionary[RigidBody, tuple[FloatArray | None, str]] = (
    weakref.WeakKeyDictionary()
)


def closed_form_packed(rigid: RigidBody) -> tuple[FloatArray | None, str]:
    """The closed-form parameters of ``rigid`` as :mod:`planner.sim.arm_kernel` reads them
    (RB_SIZE,), or None and why they do not apply.

    They apply to the seed's two structures
    (:func:`planner.dynamics.closed_form.closed_form_params`) and only if M and h + g equal
    pinocchio's (to 1e-9 relative) at a few seeded states, so any model feature the closed
    forms ignore shows. Computed once per rigid body.
    """
    hit = _CLOSED_FORM_CACHE.get(rigid)
    if hit is not None:
        return hit
    arm = rigid.arm
    try:
        p = closed_form_params(arm, rigid.payload_kg)
    except InputError as exc:
        out: tuple[FloatArray | None, str] = (None, f"no closed-form dynamics ({exc})")
        _CLOSED_FORM_CACHE[rigid] = out
        return out
    l1, l2, l3 = p.links
    rb = np.zeros(_kern.RB_SIZE)
    rb[_kern.RB_CODE] = _kern.CODE_PRR if p.structure == "PRR" else _kern.CODE_PPR
    rb[_kern.RB_M1], rb[_kern.RB_M2], rb[_kern.RB_M3] = l1.mass_kg, l2.mass_kg, l3.mass_kg
    rb[_kern.RB_XC2], rb[_kern.RB_YC2] = l2.com_m[0], l2.com_m[1]
    rb[_kern.RB_XC3], rb[_kern.RB_YC3] = l3.com_m[0], l3.com_m[1]
    rb[_kern.RB_I2] = l2.inertia_com_kg_m2[2, 2]
    rb[_kern.RB_I3] = l3.inertia_com_kg_m2[2, 2]
    rb[_kern.RB_L2], rb[_kern.RB_OFF] = p.l2_m, p.theta3_offset_rad
    rb[_kern.RB_GZ1] = p.gravity_along_z1_m_per_s2
    rb[_kern.RB_EX], rb[_kern.RB_EY] = p.z1_in_frame2[0], p.z1_in_frame2[1]
    rb[_kern.RB_GX], rb[_kern.RB_GY], rb[_kern.RB_GZ] = p.gravity_in_frame2_m_per_s2
    rb[_kern.RB_IZZ3] = l3.izz_about_axis_kg_m2
    rng = np.random.default_rng(0)
    continuous = np.array([j.continuous for j in arm.joints], dtype=bool)
    lo = np.where(continuous, -math.pi, [j.lower.v for j in arm.joints])
    hi = np.where(continuous, math.pi, [j.upper.v for j in arm.joints])
    qs = lo + (hi - lo) * rng.random((4, arm.dof))
    qds = rng.normal(size=(4, arm.dof))
    Ms = _kern.mass_batch(rb, qs)
    bs = _kern.bias_batch(rb, qs, qds)
    out = (rb, "")
    for k in range(qs.shape[0]):
        M_ref = rigid.mass_matrix(qs[k])
        b_ref = rigid.bias(qs[k], qds[k])
        scale_M = max(1.0, float(np.max(np.abs(M_ref))))
        scale_b = max(1.0, float(np.max(np.abs(b_ref))))
        if np.max(np.abs(Ms[k] - M_ref)) > 1e-9 * scale_M or (
            np.max(np.abs(bs[k] - b_ref)) > 1e-9 * scale_b
        ):
            out = (None, "the closed-form dynamics do not match the pinocchio model of this arm")
            break
    _CLOSED_FORM_CACHE[rigid] = out
    return out


class ArmSimulator:
    """Forward simulator of the full coupled model of an arm (see the module docstring).

    Args:
        arm: the arm description.
        payload_kg: point mass at the tool tip, kg (default: the arm's default payload).
        external_load: joint-side loads from the environment (``ExternalLoad``), or None.
        tool_force: force on the tool tip from the environment (``ToolForce``), or None.
        dt_s: integration substep, s (None: derived from the time constants, ≤ 1 ms).
        engine: ``"auto"`` (the compiled engine where it applies, else the Python one),
            ``"compiled"`` (refuse to run otherwise) or ``"python"`` (the reference engine,
            pinocchio's ABA per substep).

    Engines. The compiled engine (:mod:`planner.sim.arm_kernel`, numba) runs a whole
    ``run_voltage`` or ``track`` — controller, encoder, filters, saturation, substeps,
    stick–slip, effects, loads, ledger — in one kernel, with the rigid-body terms from the
    seed's closed forms (``planner.dynamics.closed_form``). It applies when the arm is one of
    the two closed-form structures (PRR trailer arm, PPR auger arm; checked against pinocchio
    at construction), ``tool_force`` is None and ``external_load`` is None or a
    :class:`TabulatedLoad`. Otherwise (``engine_reason`` says why) the Python engine runs, the
    reference: the two agree to rounding (tests/test_arm_sim.py).

    Raises:
        InputError: a bad payload, time step or engine, or ``engine="compiled"`` for a
            simulation the compiled engine cannot run.
    """

    def __init__(
        self,
        arm: ArmModel,
        payload_kg: float | None = None,
        external_load: ExternalLoad | None = None,
        tool_force: ToolForce | None = None,
        dt_s: float | None = None,
        engine: str = "auto",
    ) -> None:
        self.arm = arm
        self.rigid_body = RigidBody(arm, payload_kg=payload_kg, with_armature=False)
        self.actuators = ActuatorSet(arm)
        self.dof = self.rigid_body.nq
        self.joint_names = tuple(j.name for j in arm.joints)
        self.external_load = external_load
        self.tool_force = tool_force
        self.lower = np.array([j.lower.v for j in arm.joints])
        self.upper = np.array([j.upper.v for j in arm.joints])
        self.continuous = np.array([j.continuous for j in arm.joints], dtype=bool)
        self._tool_frame = int(self.rigid_body.pinocchio_model.getFrameId("tool_tip"))
        self._fk_model = self.rigid_body.pinocchio_model
        self._fk_data = self._fk_model.createData()
        a = self.actuators
        self.effects = ArmEffects.from_arm(arm)
        eff = self.effects
        # armature_inductance is the motor's La (the catalogue La_H where it is absent)
        a.La = eff.with_inductance(a.La)
        q_mid = np.where(self.continuous, 0.0, 0.5 * (self.lower + self.upper))
        m_mid = np.diag(self.rigid_body.mass_matrix(q_mid)) / a.n**2
        i_eq = a.J_motor_kg_m2 + m_mid
        b = 0.5 * (a.viscous_pos + a.viscous_neg) + a.Km * a.Kb / a.Ra
        self.mechanical_time_constant_s: FloatArray = i_eq / b
        tau_e = np.where(a.La > 0.0, a.La / a.Ra, np.inf)
        self.electrical_time_constant_s: FloatArray = tau_e
        k_c, c_c = eff.coupling(a.J_motor_kg_m2, m_mid)
        self.coupling_stiffness: FloatArray = k_c
        """Two-body coupling stiffness (n,), N·m/rad at the motor (0: rigid joint)."""
        self.coupling_damping: FloatArray = c_c
        """Two-body coupling damping (n,), N·m·s/rad at the motor."""
        auto = min(1e-3, float(np.min(i_eq / b)) / 5.0, float(np.min(tau_e)) / 2.0)
        # Effects with their own time scales (as planner.sim.joint.substeps_for): the coupling
        # explicit in the substep needs ω_n·h ≤ 0.25 and c·h/J_red ≤ 0.5 (J_red the reduced
        # inertia, link inertia at mid-travel); the ripple at the no-load speed gets ≥ 4
        # substeps per period.
        j_red = a.J_motor_kg_m2 * m_mid / (a.J_motor_kg_m2 + m_mid)
        for j in np.nonzero(eff.two_body)[0]:
            if not m_mid[j] > 0.0:
                raise InputError(
                    f"joint {self.joint_names[j]}: effect "
                    f"{'backlash' if eff.backlash_gap_rad[j] > 0 else 'joint_compliance'} needs "
                    "a link side with inertia, but the joint moves no mass",
                    "remove the effect or give the link its mass",
                )
            w_n = math.sqrt(k_c[j] / j_red[j])
            auto = min(auto, 0.25 / w_n)
            if c_c[j] > 0.0:
                auto = min(auto, 0.5 * j_red[j] / c_c[j])
        for j in np.nonzero(eff.ripple_amplitude_Nm != 0.0)[0]:
            rate = abs(eff.ripple_cycles_per_rev[j]) * a.no_load_speed_rad_per_s[j]
            if rate > 0.0:
                auto = min(auto, 2.0 * math.pi / rate / 4.0)
        if dt_s is None:
            self.dt_s = auto
        else:
            if not (math.isfinite(dt_s) and dt_s > 0.0):
                raise InputError(f"dt_s must be a positive time step in seconds, got {dt_s}")
            self.dt_s = float(dt_s)
        self._rb_closed: FloatArray | None = None
        self.engine, self.engine_reason = self._choose_engine(engine)
        """``"compiled"`` or ``"python"``, and why the compiled engine does not apply ("")."""

    # ------------------------------------------------------------- engines
    def _choose_engine(self, engine: str) -> tuple[str, str]:
        if engine not in ("auto", "compiled", "python"):
            raise InputError(
                f"engine must be 'auto', 'compiled' or 'python', got {engine!r}",
                "use engine='auto' unless comparing the engines",
            )
        if engine == "python":
            return "python", "the Python engine was asked for"
        why = self._compiled_unavailable()
        if why and engine == "compiled":
            raise InputError(
                f"the compiled engine cannot run this simulation: {why}",
                "use engine='auto' (falls back to the Python engine) or 'python'",
            )
        return ("python", why) if why else ("compiled", "")

    def _compiled_unavailable(self) -> str:
        """Why the compiled engine cannot run this simulator ("" when it can); sets the
        closed-form parameters when it can."""
        if self.tool_force is not None:
            return "a tool_force is given (the compiled engine has no tool-tip Jacobian)"
        ext = self.external_load
        if ext is not None and not isinstance(ext, TabulatedLoad):
            return "the external_load is an arbitrary callable (declare it as a TabulatedLoad)"
        if isinstance(ext, TabulatedLoad) and ext.dof != self.dof:
            return f"the TabulatedLoad has {ext.dof} joints, the arm {self.dof}"
        rb, why = closed_form_packed(self.rigid_body)
        if rb is None:
            return why
        self._rb_closed = rb
        return ""

    def _run_compiled(
        self,
        t: FloatArray,
        V_in: FloatArray,
        q0: FloatArray,
        qd0: FloatArray,
        closed_loop: bool = False,
        th_ref: FloatArray | None = None,
        w_ref: FloatArray | None = None,
        ctl: FloatArray | None = None,
        gains: FloatArray | None = None,
    ) -> tuple[_CompiledRecord, _CompiledRun]:
        """One run in the compiled kernel (see :func:`planner.sim.arm_kernel.run`)."""
        rb = self._rb_closed
        assert rb is not None  # only called when self.engine == "compiled"
        a, eff, nj = self.actuators, self.effects, self.dof
        K = t.size
        tb = eff.two_body
        P = np.zeros((_kern.N_PARAMS, nj))
        P[_kern.P_N], P[_kern.P_ETA], P[_kern.P_NETA] = a.n, a.efficiency, a.n * a.efficiency
        P[_kern.P_JM] = a.J_motor_kg_m2
        P[_kern.P_ARM0] = a.efficiency * a.n**2 * a.J_motor_kg_m2
        P[_kern.P_KM], P[_kern.P_KB], P[_kern.P_RA], P[_kern.P_LA] = a.Km, a.Kb, a.Ra, a.La
        P[_kern.P_CP], P[_kern.P_CN] = a.coulomb_pos_Nm, a.coulomb_neg_Nm
        P[_kern.P_BP], P[_kern.P_BN] = a.viscous_pos, a.viscous_neg
        brk_pos = np.maximum(a.stiction_Nm, a.coulomb_pos_Nm + eff.stribeck_excess_Nm)
        brk_neg = np.maximum(a.stiction_Nm, -a.coulomb_neg_Nm + eff.stribeck_excess_Nm)
        P[_kern.P_BRKP] = np.where(tb, 1e-12, brk_pos)
        P[_kern.P_BRKN] = np.where(tb, 1e-12, brk_neg)
        P[_kern.P_SX], P[_kern.P_SV] = eff.stribeck_excess_Nm, eff.stribeck_speed_rad_per_s
        P[_kern.P_RA_A], P[_kern.P_RK] = eff.ripple_amplitude_Nm, eff.ripple_cycles_per_rev
        P[_kern.P_RP] = eff.ripple_phase_rad
        P[_kern.P_GA], P[_kern.P_GP] = eff.gravity_amplitude_Nm, eff.gravity_phase_rad
        P[_kern.P_TB], P[_kern.P_FS] = tb, a.stiction_Nm
        P[_kern.P_KC], P[_kern.P_CC] = self.coupling_stiffness, self.coupling_damping
        P[_kern.P_HG] = 0.5 * eff.backlash_gap_rad
        P[_kern.P_LOW], P[_kern.P_UPP] = self.lower, self.upper
        P[_kern.P_BND] = ~self.continuous
        M0 = self.rigid_body.mass_matrix(q0)
        lock = _LOCK_FACTOR * max(
            1.0, float(np.max(np.diag(M0) + a.efficiency * a.n**2 * a.J_motor_kg_m2))
        )
        C = np.array(
            [
                lock,
                self.dt_s,
                float(np.any(a.La > 0.0)),
                float(np.any(eff.ripple_amplitude_Nm != 0.0)),
                float(np.any(eff.gravity_amplitude_Nm != 0.0)),
                float(np.any(eff.stribeck_excess_Nm != 0.0)),
                float(np.any(tb)),
            ]
        )
        S = np.zeros((_kern.N_STATE, nj))
        S[_kern.S_Q], S[_kern.S_QD] = q0, qd0
        S[_kern.S_S] = np.where(tb, 1.0, np.sign(qd0))
        S[_kern.S_THM], S[_kern.S_WM] = a.n * q0, a.n * qd0
        Z = np.array([float(t[0]), 0.0, 0.0])
        ext = self.external_load
        if isinstance(ext, TabulatedLoad):
            li, lf, xs, ys = ext.packed()
        else:
            li, lf = np.zeros((0, 7), dtype=np.int64), np.zeros((0, 3))
            xs, ys = np.zeros(0), np.zeros(0)
        z2 = np.zeros((K, nj))
        args = (
            closed_loop,
            np.ascontiguousarray(t, dtype=float),
            np.ascontiguousarray(V_in, dtype=float),
            z2 if th_ref is None else np.ascontiguousarray(th_ref, dtype=float),
            z2 if w_ref is None else np.ascontiguousarray(w_ref, dtype=float),
            np.zeros(4) if ctl is None else ctl,
            np.zeros((5, nj)) if gains is None else gains,
            P,
        )
        cap = 256 + K // 8
        while True:
            S_run, Z_run = S.copy(), Z.copy()
            out_f = np.empty((8, K, nj))
            out_b = np.empty((2, K, nj), dtype=np.bool_)
            ev = np.empty((cap, 3))
            evn = np.zeros(1, dtype=np.int64)
            _kern.run(*args, S_run, C, Z_run, rb, li, lf, xs, ys, out_f, out_b, ev, evn)
            if evn[0] <= cap:
                break
            cap = int(evn[0])  # the run is deterministic: again with room for every event
        S, Z = S_run, Z_run
        et, ej, ek = ev[: evn[0], 0], ev[: evn[0], 1], ev[: evn[0], 2]
        kinds = ("stick", "breakaway", "limit")
        names = self.joint_names
        events = [
            SimEvent(float(te), int(j), names[int(j)], kinds[int(kd)])
            for te, j, kd in zip(et, ej, ek, strict=True)
        ]
        rec = _CompiledRecord(
            q=out_f[0],
            qd=out_f[1],
            motor_angle=out_f[2],
            motor_speed=out_f[3],
            voltage=out_f[4],
            current=out_f[5],
            i2=out_f[6],
            imax=out_f[7],
            stuck=out_b[0],
            saturated=out_b[1],
        )
        run = _CompiledRun(
            sim=self,
            e_in=S[_kern.S_EIN].copy(),
            e_cu=S[_kern.S_ECU].copy(),
            e_mag=S[_kern.S_EMAG].copy(),
            e_conv=S[_kern.S_ECONV].copy(),
            e_fr=S[_kern.S_EFR].copy(),
            e_tr=S[_kern.S_ETR].copy(),
            e_ext=S[_kern.S_EEXT].copy(),
            e_imp=float(Z[_kern.Z_EIMP]),
            events=events,
        )
        return rec, run

    def _tool_positions(self, q: FloatArray) -> FloatArray:
        """Tool tips of states q (T, n): (T, 3), m, base axes — vectorised D-H chain (the
        pinocchio model's joint placements, see planner.dynamics.rigid_body) for the compiled
        engine, pinocchio's forward kinematics for the Python one."""
        if self.engine != "compiled":
            return self.p_tool_in_base_m(q)
        qq = np.ascontiguousarray(np.atleast_2d(q), dtype=float)
        rows = np.array(
            [[j.dh.a_m.v, j.dh.alpha_rad.v, j.dh.d_m.v, j.dh.theta_rad.v] for j in self.arm.joints]
        )
        prismatic = np.array([j.type == "prismatic" for j in self.arm.joints])
        tip = np.asarray(self.arm.tool.tip_m.vec, dtype=float)
        return np.asarray(_kern.tool_positions(rows, prismatic, tip, qq), dtype=float)

    # ------------------------------------------------------------- checking
    def _check_load(self, x: object) -> FloatArray:
        a = np.asarray(x, dtype=float).reshape(-1)
        if a.shape != (self.dof,) or not np.all(np.isfinite(a)):
            raise InputError(
                f"external_load must return {self.dof} finite joint forces/torques, got {a!r}"
            )
        return a

    def _check_force(self, x: object) -> FloatArray:
        a = np.asarray(x, dtype=float).reshape(-1)
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise InputError(f"tool_force must return a finite 3-vector (N), got {a!r}")
        return a

    def _vec(self, x: object, name: str) -> FloatArray:
        a = np.asarray(x, dtype=float).reshape(-1)
        if a.shape != (self.dof,) or not np.all(np.isfinite(a)):
            raise InputError(f"{name} must have {self.dof} finite values, got {a.shape[0]}")
        return a

    def p_tool_in_base_m(self, q: FloatArray) -> FloatArray:
        """Tool-tip positions for joint states q (T, n): (T, 3), m, base axes."""
        qq = np.atleast_2d(q)
        out = np.empty((qq.shape[0], 3))
        for k in range(qq.shape[0]):
            pin.framesForwardKinematics(self._fk_model, self._fk_data, qq[k])
            out[k] = self._fk_data.oMf[self._tool_frame].translation
        return out

    # ------------------------------------------------------------ open loop
    def run_voltage(
        self,
        time_s: FloatArray | Sequence[float],
        voltage_V: FloatArray | Sequence[Sequence[float]],
        q0: FloatArray | Sequence[float],
        qd0: FloatArray | Sequence[float] | None = None,
    ) -> SimResult:
        """Open-loop run: ``voltage_V[k]`` (T, n), V, held over [time_s[k], time_s[k+1]).

        Args:
            time_s: sample times, (T,), s, strictly increasing.
            voltage_V: terminal voltage per sample, (T, n), V (not clipped: the caller's).
            q0, qd0: initial joint state, (n,), m|rad and m/s|rad/s (qd0 default: at rest).

        Raises:
            InputError: bad shapes, non-finite values, or a start outside the travel.
        """
        t = np.asarray(time_s, dtype=float).reshape(-1)
        if t.size < 1 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0.0):
            raise InputError("time_s must be a non-empty, strictly increasing series of times (s)")
        V = _as_2d(voltage_V, "voltage_V", t.size, self.dof)
        q = self._vec(q0, "q0")
        qd = np.zeros(self.dof) if qd0 is None else self._vec(qd0, "qd0")
        self._check_start(q)
        if self.engine == "compiled":
            crec, crun = self._run_compiled(t, V, q, qd)
            return self._result(t, crec, crun, q)
        eng = _Engine(self, float(t[0]), q, qd)
        rec = _Recorder()
        V_l = V.tolist()
        no_sat = [False] * self.dof
        for k in range(t.size):
            rec.state(eng, V_l[k], no_sat)
            if k + 1 < t.size:
                eng.reset_interval()
                eng.t = float(t[k])
                eng.advance(float(t[k + 1] - t[k]), V_l[k])
                rec.interval(eng)
        rec.finish(eng)
        return self._result(t, rec, eng, q)

    def _check_start(self, q: FloatArray) -> None:
        bad = (~self.continuous) & ((q < self.lower - 1e-12) | (q > self.upper + 1e-12))
        if bad.any():
            j = int(np.argmax(bad))
            raise InputError(
                f"start position of joint {self.joint_names[j]} ({q[j]:g}) is outside its travel "
                f"[{self.lower[j]:g}, {self.upper[j]:g}]",
                "start inside the joint limits",
            )

    def _result(
        self,
        t: FloatArray,
        rec: _Recorder | _CompiledRecord,
        eng: _Engine | _CompiledRun,
        q_start: FloatArray,
        q_ref: FloatArray | None = None,
        gains: ControllerGains | None = None,
    ) -> SimResult:
        a = self.actuators
        theta = rec.motor_angle
        res = 2.0 * math.pi / a.counts_per_rev
        counts = np.floor(theta / res + 1e-9).astype(np.int64)
        p = self._tool_positions(rec.q)
        p_ref = err = None
        if q_ref is not None:
            p_ref = self._tool_positions(q_ref)
            err = np.linalg.norm(p - p_ref, axis=1)
        rb = self.rigid_body
        ke = eng._kinetic
        energy = EnergyLedger(
            electrical_in_J=np.array(eng.e_in),
            copper_J=np.array(eng.e_cu),
            magnetic_J=np.array(eng.e_mag),
            conversion_J=np.array(eng.e_conv),
            friction_J=np.array(eng.e_fr),
            transmission_J=np.array(eng.e_tr),
            external_work_J=np.array(eng.e_ext),
            impact_J=eng.e_imp,
            kinetic_start_J=ke(rec.q[0], rec.qd[0], rec.motor_speed[0]),
            kinetic_end_J=ke(rec.q[-1], rec.qd[-1], rec.motor_speed[-1]),
            potential_start_J=rb.potential_energy(q_start),
            potential_end_J=rb.potential_energy(rec.q[-1]),
        )
        return SimResult(
            time_s=t,
            q=rec.q,
            qd=rec.qd,
            motor_angle_rad=theta,
            encoder_counts=counts,
            current_A=rec.current,
            voltage_V=rec.voltage,
            p_tool_in_base_m=p,
            stuck=rec.stuck,
            current_abs_max_A=rec.imax,
            current_sq_mean_A2=rec.i2,
            saturated=rec.saturated,
            events=tuple(eng.events),
            energy=energy,
            joint_names=self.joint_names,
            dt_s=self.dt_s,
            q_ref=q_ref,
            p_ref_in_base_m=p_ref,
            tool_error_m=err,
            gains=gains,
            motor_speed_rad_per_s=rec.motor_speed,
        )

    # ------------------------------------------------------------ closed loop
    def derive_gains(
        self, controller: ControllerConfig, q_samples: FloatArray | None = None
    ) -> ControllerGains:
        """The PD gains for ``controller`` (see the module docstring), (n,) each.

        ``q_samples`` (K, n): configurations whose mean M_ii sets I_eq (default: mid-travel).
        """
        a = self.actuators
        rate = float(controller.rate_hz)
        if not (math.isfinite(rate) and rate > 0.0):
            raise InputError(f"ControllerConfig.rate_hz must be > 0, got {rate}")
        bw = rate / 100.0 if controller.bandwidth_hz is None else float(controller.bandwidth_hz)
        if not (math.isfinite(bw) and 0.0 < bw < rate / 2.0):
            raise InputError(
                f"ControllerConfig.bandwidth_hz must be in (0, rate/2 = {rate / 2:g}) Hz, got {bw}"
            )
        fv = 2.0 * bw if controller.velocity_filter_hz is None else controller.velocity_filter_hz
        if not (math.isfinite(fv) and fv > 0.0):
            raise InputError(f"ControllerConfig.velocity_filter_hz must be > 0, got {fv}")
        zeta = float(controller.damping_ratio)
        if not (math.isfinite(zeta) and zeta > 0.0):
            raise InputError(f"ControllerConfig.damping_ratio must be > 0, got {zeta}")
        if q_samples is None:
            qs = np.where(self.continuous, 0.0, 0.5 * (self.lower + self.upper))[None, :]
        else:
            qs = np.atleast_2d(q_samples)
        diag = np.mean([np.diag(self.rigid_body.mass_matrix(x)) for x in qs], axis=0)
        i_eq = a.J_motor_kg_m2 + diag / a.n**2
        b = 0.5 * (a.viscous_pos + a.viscous_neg) + a.Km * a.Kb / a.Ra
        wn = 2.0 * math.pi * bw
        kp_m = wn**2 * i_eq * a.Ra / a.Km
        kd_m = np.maximum(0.0, 2.0 * zeta * wn * i_eq - b) * a.Ra / a.Km
        kp = kp_m * a.n if controller.kp is None else self._vec(controller.kp, "kp")
        kd = kd_m * a.n if controller.kd is None else self._vec(controller.kd, "kd")
        return ControllerGains(
            kp_V_per_unit=np.asarray(kp, dtype=float),
            kd_V_s_per_unit=np.asarray(kd, dtype=float),
            inertia_motor_kg_m2=i_eq,
            bandwidth_hz=bw,
            velocity_filter_hz=float(fv),
        )

    def feedforward_voltage(
        self, t_s: FloatArray, q: FloatArray, qd: FloatArray, qdd: FloatArray, loads: bool = True
    ) -> FloatArray:
        """Inverse-model voltage (K, n), V, along states (K, n) at times (K,): RNEA +
        ``ActuatorSet.voltage_for`` + the effects' motor torques (:meth:`ArmEffects.motor_load_Nm`,
        rigid) (+ La·di/dt), with the expected loads when ``loads``."""
        rb = self.rigid_body
        if self.engine == "compiled" and self._rb_closed is not None:
            # the closed forms, vectorised: M(q)·q̈ + h(q, q̇) + g(q) (= RNEA to rounding)
            qc, qdc = np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(qd, dtype=float)
            Mq = _kern.mass_batch(self._rb_closed, qc)
            tau = np.einsum("kij,kj->ki", Mq, qdd) + _kern.bias_batch(self._rb_closed, qc, qdc)
            if loads and isinstance(self.external_load, TabulatedLoad):
                tau = tau - self.external_load.evaluate(t_s, q, qd)
            return self._voltage_of(t_s, q, qd, qdd, tau)
        tau = np.empty_like(q)
        model, data = self._fk_model, self._fk_data
        for k in range(q.shape[0]):
            tau[k] = pin.rnea(model, data, q[k], qd[k], qdd[k])  # = RigidBody.rnea, unchecked
            if loads and self.external_load is not None:
                tau[k] -= self._check_load(self.external_load(float(t_s[k]), q[k], qd[k]))
            if loads and self.tool_force is not None:
                J = rb.tool_jacobian(q[k])
                p = rb.p_tool_in_base_m(q[k])
                tau[k] -= J.T @ self._check_force(self.tool_force(float(t_s[k]), p, J @ qd[k]))
        return self._voltage_of(t_s, q, qd, qdd, tau)

    def _voltage_of(
        self, t_s: FloatArray, q: FloatArray, qd: FloatArray, qdd: FloatArray, tau: FloatArray
    ) -> FloatArray:
        """Voltages (K, n), V, for joint forces ``tau`` (K, n) along the states."""
        a = self.actuators
        st = a.voltage_for(qd, qdd, tau)
        v = np.asarray(st.voltage_V, dtype=float)
        cur = np.asarray(st.current_A, dtype=float)
        if self.effects.any:
            extra_A = self.effects.motor_load_Nm(q, qd, a.n, a.efficiency) / a.Km
            cur = cur + extra_A
            v = v + a.Ra * extra_A
        La = a.La
        if np.any(La > 0.0) and q.shape[0] > 1:
            v = v + La * np.gradient(cur, t_s, axis=0)
        return v

    def track(
        self,
        reference: ArmReference,
        controller: ControllerConfig | None = None,
        settle_s: float = 0.1,
    ) -> SimResult:
        """Run the controller in the loop along ``reference``, then hold its end for
        ``settle_s``. Starts at the reference's first state; samples at every control tick.

        Raises:
            InputError: a reference of the wrong size, bad controller settings, a start
                outside the travel.
        """
        ctl = ControllerConfig() if controller is None else controller
        if reference.dof != self.dof:
            raise InputError(
                f"reference has {reference.dof} joints, {self.arm.name} has {self.dof}"
            )
        if not (math.isfinite(settle_s) and settle_s >= 0.0):
            raise InputError(f"settle_s must be ≥ 0, got {settle_s}")
        a = self.actuators
        step = max(1, len(reference.time_s) // 20)
        gains = self.derive_gains(ctl, reference.q[::step])
        T = 1.0 / ctl.rate_hz
        t0 = float(reference.time_s[0])
        span = float(reference.time_s[-1]) - t0 + settle_s
        K = math.ceil(span / T - 1e-9) + 1
        t: FloatArray = t0 + T * np.arange(K, dtype=float)
        q_ref, qd_ref, _ = reference.sample(t)
        if ctl.feedforward:
            tm: FloatArray = t + 0.5 * T
            if reference.voltage_ff_V is not None:
                v_ff = np.column_stack(
                    [
                        np.interp(tm, reference.time_s, reference.voltage_ff_V[:, j])
                        for j in range(self.dof)
                    ]
                )
                late = tm > reference.time_s[-1]
                if late.any():
                    qh = np.repeat(reference.q[-1:], int(late.sum()), axis=0)
                    z = np.zeros_like(qh)
                    v_ff[late] = self.feedforward_voltage(tm[late], qh, z, z, ctl.load_feedforward)
            else:
                qm_, qdm_, qddm_ = reference.sample(tm)
                v_ff = self.feedforward_voltage(tm, qm_, qdm_, qddm_, ctl.load_feedforward)
        else:
            v_ff = np.zeros((K, self.dof))
        q0 = reference.q[0].copy()
        self._check_start(q0)
        if self.engine == "compiled":
            beta_c = 1.0 - math.exp(-2.0 * math.pi * gains.velocity_filter_hz * T)
            ctl_a = np.array(
                [T, beta_c, float(ctl.quantised_encoder), float(ctl.filter_reference_velocity)]
            )
            g_a = np.vstack(
                [
                    gains.kp_V_per_unit / a.n,
                    gains.kd_V_s_per_unit / a.n,
                    a.V_max_V,
                    2.0 * math.pi / a.counts_per_rev,
                    reference.qd[0] * a.n,
                ]
            )
            crec, crun = self._run_compiled(
                t, v_ff, q0, reference.qd[0].copy(), True, q_ref * a.n, qd_ref * a.n, ctl_a, g_a
            )
            return self._result(t, crec, crun, q0, q_ref=q_ref, gains=gains)
        eng = _Engine(self, t0, q0, reference.qd[0].copy())
        rec = _Recorder()
        rng = range(self.dof)
        res = (2.0 * math.pi / a.counts_per_rev).tolist()
        kp_m = (gains.kp_V_per_unit / a.n).tolist()
        kd_m = (gains.kd_V_s_per_unit / a.n).tolist()
        beta = 1.0 - math.exp(-2.0 * math.pi * gains.velocity_filter_hz * T)
        vmax = a.V_max_V.tolist()
        th_ref = (q_ref * a.n).tolist()
        w_ref = (qd_ref * a.n).tolist()
        v_ffl = v_ff.tolist()
        quant = ctl.quantised_encoder
        floor = math.floor

        def measure(th: list[float]) -> list[float]:
            # the encoder is on the motor shaft: the rotor angle (n·q unless two-body)
            if quant:
                return [floor(th[j] / res[j] + 1e-9) * res[j] for j in rng]
            return th

        th_prev = measure(eng.motor_angles())
        w_f = [float(x) for x in reference.qd[0] * a.n]
        match = ctl.filter_reference_velocity
        tr_prev = th_ref[0]
        w_fr = list(w_f)
        vc = [0.0] * self.dof
        sat = [False] * self.dof
        for k in range(K):
            th = measure(eng.motor_angles())
            ff, tr, wr = v_ffl[k], th_ref[k], w_ref[k]
            if match:
                for j in rng:
                    w_fr[j] += beta * ((tr[j] - tr_prev[j]) / T - w_fr[j])
                wr, tr_prev = w_fr, tr
            for j in rng:
                w_f[j] += beta * ((th[j] - th_prev[j]) / T - w_f[j])
                v = ff[j] + kp_m[j] * (tr[j] - th[j]) + kd_m[j] * (wr[j] - w_f[j])
                vm = vmax[j]
                sat[j] = not (-vm <= v <= vm)
                vc[j] = vm if v > vm else (-vm if v < -vm else v)
            th_prev = th
            rec.state(eng, vc, sat)
            if k + 1 < K:
                eng.reset_interval()
                eng.t = float(t[k])
                eng.advance(T, list(vc))
                rec.interval(eng)
        rec.finish(eng)
        return self._result(t, rec, eng, q0, q_ref=q_ref, gains=gains)


@dataclass(frozen=True)
class _CompiledRecord:
    """Sample buffers of a compiled run, (T, n) each (the fields of :class:`_Recorder`)."""

    q: FloatArray
    qd: FloatArray
    motor_angle: FloatArray
    motor_speed: FloatArray
    voltage: FloatArray
    current: FloatArray
    i2: FloatArray
    imax: FloatArray
    stuck: NDArray[np.bool_]
    saturated: NDArray[np.bool_]


@dataclass(frozen=True)
class _CompiledRun:
    """The ledger and events of a compiled run (the fields of :class:`_Engine` that
    ``ArmSimulator._result`` reads), J per joint (n,)."""

    sim: ArmSimulator
    e_in: FloatArray
    e_cu: FloatArray
    e_mag: FloatArray
    e_conv: FloatArray
    e_fr: FloatArray
    e_tr: FloatArray
    e_ext: FloatArray
    e_imp: float
    events: list[SimEvent]

    def _kinetic(self, q: FloatArray, qd: FloatArray, rotor_speed: FloatArray) -> float:
        """Kinetic energy, J: links + rotors (rotor speeds (n,), rad/s)."""
        qa, qda = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        M = self.sim.rigid_body.mass_matrix(qa)
        wm = np.asarray(rotor_speed, dtype=float)
        jm = self.sim.actuators.J_motor_kg_m2
        return 0.5 * float(qda @ M @ qda) + 0.5 * float(np.sum(jm * wm**2))


class _Recorder:
    """Sample buffers of a run (internal): Python lists while running, arrays at the end."""

    def __init__(self) -> None:
        self._q: list[list[float]] = []
        self._qd: list[list[float]] = []
        self._stuck: list[list[bool]] = []
        self._cur: list[list[float]] = []
        self._i2: list[list[float]] = []
        self._imax: list[list[float]] = []
        self._volt: list[list[float]] = []
        self._sat: list[list[bool]] = []
        self._th: list[list[float]] = []
        self._wm: list[list[float]] = []

    def state(self, eng: _Engine, voltage_V: list[float], saturated: list[bool]) -> None:
        self._q.append(list(eng.q))
        self._qd.append(list(eng.qd))
        self._stuck.append(eng.stuck_list())
        self._th.append(eng.motor_angles())
        self._wm.append(eng.motor_speeds())
        self._volt.append(list(voltage_V))
        self._sat.append(list(saturated))

    def interval(self, eng: _Engine) -> None:
        inv = 1.0 / eng.acc_t
        self._cur.append([x * inv for x in eng.acc_i])
        self._i2.append([x * inv for x in eng.acc_i2])
        self._imax.append(list(eng.acc_imax))

    def finish(self, eng: _Engine) -> None:
        V = self._volt[-1]
        wm = eng.motor_speeds()
        i = [
            eng.i[j] if eng.La[j] > 0.0 else (V[j] - eng.Kb[j] * wm[j]) / eng.Ra[j] for j in eng.rng
        ]
        self._cur.append(i)
        self._i2.append([x * x for x in i])
        self._imax.append([abs(x) for x in i])
        self.q = np.array(self._q, dtype=float)
        self.qd = np.array(self._qd, dtype=float)
        self.stuck = np.array(self._stuck, dtype=bool)
        self.voltage = np.array(self._volt, dtype=float)
        self.saturated = np.array(self._sat, dtype=bool)
        self.current = np.array(self._cur, dtype=float)
        self.i2 = np.array(self._i2, dtype=float)
        self.imax = np.array(self._imax, dtype=float)
        self.motor_angle = np.array(self._th, dtype=float)
        self.motor_speed = np.array(self._wm, dtype=float)
