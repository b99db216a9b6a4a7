"""The extra joint effects of ``Joint.effects`` (Stribeck, ripple, joint-angle load, inductance,
backlash, compliance) as arrays the planner and the simulators share.

The equations are those of the single-joint kernel :mod:`planner.sim.joint`; the parameter
names those of :data:`planner.machines.schema.EFFECT_PARAMETERS`. The planner bounds them in its
constraints (:mod:`planner.trajectory.constraints`), the simulator integrates them
(:mod:`planner.sim.arm`).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.errors import InputError
from planner.machines.schema import EFFECT_PARAMETERS, ArmModel

__all__ = ["ArmEffects"]

FloatArray = NDArray[np.float64]

_CONTACT_HZ = 150.0  # backlash contact stiffness, as planner.sim.joint: nearly rigid at 1 kHz
_BY_MODEL: dict[int, tuple[ArmModel, ArmEffects]] = {}
"""ArmEffects by id of the (frozen) model object, which the entry keeps alive (so the id is
not reused while it is cached)."""
_BY_MODEL_LOCK = threading.Lock()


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
      150 Hz contact), see :class:`planner.sim.ArmSimulator`.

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
        """Read and check ``Joint.effects`` of every joint (once per model object: the models
        are frozen, and the planner asks for them at every path evaluation).

        Raises:
            InputError: an unknown effect, missing or unknown parameters, a non-finite or
                vector value, or a value of the wrong sign — naming the joint and the effect.
        """
        hit = _BY_MODEL.get(id(arm))
        if hit is not None and hit[0] is arm:
            return hit[1]
        out = cls._read(arm)
        with _BY_MODEL_LOCK:
            if len(_BY_MODEL) >= 32:
                _BY_MODEL.pop(next(iter(_BY_MODEL)))
            _BY_MODEL[id(arm)] = (arm, out)
        return out

    @classmethod
    def _read(cls, arm: ArmModel) -> ArmEffects:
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
