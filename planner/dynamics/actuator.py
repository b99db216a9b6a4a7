"""The integrated actuator model of an arm's joints (seed 6.7–6.32, 7.11), all joints at once.

Per joint, with n = motor rad per joint unit (1/TR) and θ̇m = n·q̇:

- DC motor (6.7–6.9): V = La·di/dt + Ra·i + Kb·θ̇m, τm = Km·i.
- Transmission (6.19, 6.23): τm = Jm·θ̈m + τ_joint/(n·η) + η_f(θ̇m), Jm = J_rotor + J_extra.
- Friction at the motor shaft (7.11): Coulomb + viscous by sense of motion; at rest, stiction
  holds any drive torque up to ``stiction_Nm``.

Everything is in SI; arrays are shape (n,) in joint order unless said otherwise. Joint-side
quantities use the arm's joint units (m, rad); motor-side quantities use motor radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.machines.schema import ArmModel

__all__ = ["ActuatorSet", "MotorState"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class MotorState:
    """Electrical and mechanical state of every motor, each shape (n,) or (T, n).

    Attributes:
        voltage_V: terminal voltage.
        current_A: armature current.
        torque_Nm: motor torque Km·i.
        speed_rad_per_s: motor shaft speed θ̇m.
    """

    voltage_V: FloatArray
    current_A: FloatArray
    torque_Nm: FloatArray
    speed_rad_per_s: FloatArray


class ActuatorSet:
    """Motors, transmissions and friction of all the joints of an arm, vectorised.

    Attributes (each shape (n,), SI): ``n`` motor rad per joint unit; ``J_motor_kg_m2`` motor-side
    inertia (rotor + screw/wave generator); ``efficiency``; ``Km``, ``Kb``, ``Ra``, ``La``;
    ``V_max_V``, ``I_peak_A``, ``I_cont_A``, ``no_load_speed_rad_per_s``; ``coulomb_pos_Nm``,
    ``coulomb_neg_Nm`` (≤ 0), ``viscous_pos``, ``viscous_neg`` (N·m·s/rad), ``stiction_Nm``.
    """

    def __init__(self, arm: ArmModel) -> None:
        js = arm.joints

        def arr(values: list[float]) -> FloatArray:
            return np.asarray(values, dtype=float)

        self.names = [j.name for j in js]
        self.n = arr([j.motor_rad_per_joint_unit for j in js])
        self.J_motor_kg_m2 = arr(
            [j.motor.J_rotor_kg_m2.v + j.transmission.J_extra_kg_m2.v for j in js]
        )
        self.efficiency = arr([j.transmission.efficiency.v for j in js])
        self.Km = arr([j.motor.Km_Nm_per_A.v for j in js])
        self.Kb = arr([j.motor.Kb_V_s_per_rad.v for j in js])
        self.Ra = arr([j.motor.Ra_ohm.v for j in js])
        self.La = arr([j.motor.La_H.v for j in js])
        self.V_max_V = arr([j.motor.V_max_V.v for j in js])
        self.I_peak_A = arr([j.motor.I_peak_A.v for j in js])
        self.I_cont_A = arr([j.motor.I_cont_A for j in js])
        self.no_load_speed_rad_per_s = arr([j.motor.no_load_speed_rad_per_s.v for j in js])
        self.coulomb_pos_Nm = arr([j.friction.coulomb_pos_Nm.v for j in js])
        self.coulomb_neg_Nm = arr([j.friction.coulomb_neg_Nm.v for j in js])
        self.viscous_pos = arr([j.friction.viscous_pos_Nm_s_per_rad.v for j in js])
        self.viscous_neg = arr([j.friction.viscous_neg_Nm_s_per_rad.v for j in js])
        self.stiction_Nm = arr([j.friction.stiction_Nm.v for j in js])
        self.counts_per_rev = arr([j.encoder_counts_per_rev.v for j in js])

    @property
    def armature_joint(self) -> FloatArray:
        """Motor-side inertia reflected to the joint, Jm·n² (kg or kg·m²), shape (n,)."""
        return self.J_motor_kg_m2 * self.n**2

    def motor_speed(self, qd: FloatArray) -> FloatArray:
        """Motor speed θ̇m = n·q̇, rad/s, same shape as ``qd`` (…, n)."""
        return np.asarray(qd, dtype=float) * self.n

    def friction_moving_Nm(self, speed_rad_per_s: FloatArray) -> FloatArray:
        """Sliding friction at the motor shaft (7.11), N·m, same shape as the speed (…, n).

        Positive speed: coulomb_pos + viscous_pos·θ̇m; negative: coulomb_neg + viscous_neg·θ̇m;
        exactly zero speed gives 0 (the joint is stuck: see :meth:`breakaway_Nm`).
        """
        w = np.asarray(speed_rad_per_s, dtype=float)
        pos = self.coulomb_pos_Nm + self.viscous_pos * w
        neg = self.coulomb_neg_Nm + self.viscous_neg * w
        return np.where(w > 0.0, pos, np.where(w < 0.0, neg, 0.0))

    def friction_bound_Nm(self, speed_rad_per_s: FloatArray, direction: FloatArray) -> FloatArray:
        """Friction a motor must overcome to move in ``direction`` (+1/-1) at |speed|, N·m.

        Used by planners where the sense of motion is known: for speed 0 it is the stiction in
        that direction, otherwise the sliding friction. Shape (…, n).
        """
        w = np.abs(np.asarray(speed_rad_per_s, dtype=float))
        d = np.sign(np.asarray(direction, dtype=float))
        pos = np.where(w > 0.0, self.coulomb_pos_Nm + self.viscous_pos * w, self.stiction_Nm)
        neg = np.where(w > 0.0, self.coulomb_neg_Nm - self.viscous_neg * w, -self.stiction_Nm)
        return np.where(d > 0.0, pos, np.where(d < 0.0, neg, 0.0))

    def breakaway_Nm(self) -> FloatArray:
        """Largest drive torque (N·m, at the motor) that stiction holds at rest, shape (n,)."""
        return self.stiction_Nm

    def motor_torque_for(
        self, qd: FloatArray, qdd: FloatArray, tau_joint: FloatArray
    ) -> FloatArray:
        """Motor torque (N·m, shape (…, n)) that gives joint force/torque ``tau_joint`` (N|N·m)
        while the joint moves at ``qd`` with ``qdd``: Jm·n·q̈ + τ_joint/(n·η) + η_f(n·q̇).

        ``tau_joint`` must not include the reflected motor inertia (build the rigid body without
        armature, or subtract it). At q̇ = 0 friction is taken as zero: callers that hold a
        joint at rest use :meth:`breakaway_Nm` to see whether stiction holds it.
        """
        w = self.motor_speed(qd)
        return (
            self.J_motor_kg_m2 * self.n * np.asarray(qdd, dtype=float)
            + np.asarray(tau_joint, dtype=float) / (self.n * self.efficiency)
            + self.friction_moving_Nm(w)
        )

    def voltage_for(
        self,
        qd: FloatArray,
        qdd: FloatArray,
        tau_joint: FloatArray,
        di_dt_A_per_s: FloatArray | None = None,
    ) -> MotorState:
        """Terminal voltage and current for a joint motion (the inverse actuator model).

        V = Ra·i + Kb·θ̇m (+ La·di/dt when ``di_dt_A_per_s`` is given), i = τm/Km.
        Shapes (…, n) in, (…, n) out.
        """
        w = self.motor_speed(qd)
        tau_m = self.motor_torque_for(qd, qdd, tau_joint)
        i = tau_m / self.Km
        v = self.Ra * i + self.Kb * w
        if di_dt_A_per_s is not None:
            v = v + self.La * np.asarray(di_dt_A_per_s, dtype=float)
        return MotorState(voltage_V=v, current_A=i, torque_Nm=tau_m, speed_rad_per_s=w)

    def stall_current_A(self, voltage_V: FloatArray) -> FloatArray:
        """Current at zero speed for a voltage, V/Ra, A, shape (…, n)."""
        return np.asarray(voltage_V, dtype=float) / self.Ra

    def joint_speed_limit(self) -> FloatArray:
        """No-load speed at the joint, m/s or rad/s, shape (n,): the motor's rated no-load speed
        over n (the back-EMF limit at V_max is V_max/(Kb·n), usually close to it)."""
        return np.minimum(self.no_load_speed_rad_per_s, self.V_max_V / self.Kb) / self.n
