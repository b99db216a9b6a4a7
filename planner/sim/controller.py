"""The joint controller of the simulated arm: its configuration and the design of its PD gains.

Per tick (``rate_hz``, zero-order hold) V = V_ff + kp·(q_ref − q_enc) + kd·(q̇_ref − q̇_enc),
clipped to ±V_max, q_enc the quantised encoder and q̇_enc its backward difference through a
first-order low-pass (see :class:`planner.sim.ArmSimulator`).

Gains derived from the model when not given (:func:`derive_gains`): per joint, the motor-side
plant I_eq·θ̈ + B·θ̇ = (Km/Ra)·V with I_eq = Jm + M_ii/n² (mean over the given configurations)
and B = b + Km·Kb/Ra gets a closed loop of natural frequency ω_n = 2π·``bandwidth_hz`` and
damping ``damping_ratio``: Kp = ω_n²·I_eq·Ra/Km, Kd = max(0, 2ζω_n·I_eq − B)·Ra/Km (per motor
radian; ×n per joint unit).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.dynamics import ActuatorSet, RigidBody
from planner.dynamics.closed_form_kernel import closed_form_packed, mass_batch
from planner.errors import InputError
from planner.machines.schema import ArmModel

__all__ = [
    "ControllerConfig",
    "ControllerGains",
    "derive_gains",
    "feedback_reserve_A",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ControllerConfig:
    """The joint controller run inside :meth:`planner.sim.ArmSimulator.track`.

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


def derive_gains(
    arm: ArmModel,
    controller: ControllerConfig,
    q_samples: FloatArray | None = None,
    payload_kg: float | None = None,
    *,
    rigid_body: RigidBody | None = None,
    actuators: ActuatorSet | None = None,
) -> ControllerGains:
    """The PD gains of ``controller`` for ``arm`` (module docstring), (n,) each.

    Args:
        q_samples: configurations (K, n), m|rad, whose mean M_ii sets I_eq (default:
            mid-travel; continuous joints at 0).
        payload_kg: point mass at the tool tip, kg (default: the arm's default payload).
        rigid_body, actuators: the arm's rigid body (without armature) and actuators when the
            caller has them already (a simulator); built from ``arm`` otherwise.

    Raises:
        InputError: a rate, bandwidth, filter cut-off or damping ratio out of range, or given
            gains of the wrong size.
    """
    rb = (
        RigidBody(arm, payload_kg=payload_kg, with_armature=False)
        if rigid_body is None
        else rigid_body
    )
    a = ActuatorSet(arm) if actuators is None else actuators
    n_j = len(arm.joints)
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
        lower = np.array([j.lower.v for j in arm.joints])
        upper = np.array([j.upper.v for j in arm.joints])
        continuous = np.array([j.continuous for j in arm.joints], dtype=bool)
        qs = np.where(continuous, 0.0, 0.5 * (lower + upper))[None, :]
    else:
        qs = np.atleast_2d(q_samples)
    packed, _why = closed_form_packed(rb)
    if packed is not None:
        # the closed forms (equal to pinocchio's CRBA to 1e-9, checked when packed), one call
        diag = np.mean(
            np.diagonal(
                mass_batch(packed, np.ascontiguousarray(qs, dtype=float)), axis1=1, axis2=2
            ),
            axis=0,
        )
    else:
        diag = np.mean([np.diag(rb.mass_matrix(x)) for x in qs], axis=0)
    i_eq = a.J_motor_kg_m2 + diag / a.n**2
    b = 0.5 * (a.viscous_pos + a.viscous_neg) + a.Km * a.Kb / a.Ra
    wn = 2.0 * math.pi * bw
    kp_m = wn**2 * i_eq * a.Ra / a.Km
    kd_m = np.maximum(0.0, 2.0 * zeta * wn * i_eq - b) * a.Ra / a.Km
    kp = kp_m * a.n if controller.kp is None else _gain(controller.kp, "kp", n_j)
    kd = kd_m * a.n if controller.kd is None else _gain(controller.kd, "kd", n_j)
    return ControllerGains(
        kp_V_per_unit=np.asarray(kp, dtype=float),
        kd_V_s_per_unit=np.asarray(kd, dtype=float),
        inertia_motor_kg_m2=i_eq,
        bandwidth_hz=bw,
        velocity_filter_hz=float(fv),
    )


def _gain(x: Sequence[float], name: str, n: int) -> FloatArray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise InputError(f"{name} must have {n} finite values, got {a.shape[0]}")
    return a


def feedback_reserve_A(
    arm: ArmModel,
    controller: ControllerConfig,
    q_samples: FloatArray | None = None,
    payload_kg: float | None = None,
    rigid_body: RigidBody | None = None,
    actuators: ActuatorSet | None = None,
) -> FloatArray:
    """Current (n,), A, the PD of ``controller`` asks for in answer to a one-count encoder step:
    (kp + kd·β/T)·(2π/counts)/Ra per joint (motor side, β the velocity filter's gain per tick).

    The quantised encoder makes the measured angle jump by a count at arbitrary instants, so
    this much current can add to the plan's at any time; the planner keeps it free.

    Args:
        q_samples: configurations (K, n), m|rad, whose mean inertia sets the derived gains
            (default mid-travel).
        rigid_body, actuators: as in :func:`derive_gains` (a simulator's, to skip building them).
    """
    act = ActuatorSet(arm) if actuators is None else actuators
    g = derive_gains(arm, controller, q_samples, payload_kg, rigid_body=rigid_body, actuators=act)
    T = 1.0 / float(controller.rate_hz)
    beta = 1.0 - float(np.exp(-2.0 * np.pi * g.velocity_filter_hz * T))
    count = 2.0 * np.pi / act.counts_per_rev
    kp_m = g.kp_V_per_unit / act.n
    kd_m = g.kd_V_s_per_unit / act.n
    return np.asarray((kp_m + kd_m * beta / T) * count / act.Ra, dtype=float)
