"""Online jerk-limited motion with ruckig, with limits derived from the motor model.

:class:`OnlineMotion` is the library call a 1 kHz controller makes: from the current state (q,
q̇, q̈) to a target state it returns the next set point of a time-optimal jerk-limited motion
(ruckig), whose per-joint velocity, acceleration and jerk limits come from the DC-motor model at
the current configuration rather than from a data sheet.

Limits (per joint i, at the motor, k = Ra/Km, V_b = (1 − margin)·V_max, I_b likewise).
The terminal voltage is ``V = k·(Jᵢ·n·q̈ + g_m + η_f(θ̇m) + E) + Kb·n·q̇`` with Jᵢ = Jm + Mᵢᵢ(q)/(n²η),
g_m the gravity torque at the motor, and E the torque of the other joints' motion through the
mass matrix and the Coriolis/centrifugal terms, bounded by
``(Σ_{j≠i}|Mᵢⱼ|·a_j + Σ_jk|Cᵢⱼₖ|·v_j·v_k)/(n·η)`` over the limit box. Over the whole box
``|q̇| ≤ v, |q̈| ≤ a`` V is largest when the joint accelerates at its top speed, so for each sense
of motion (gravity makes them differ) we require that corner to be within V_b and I_b:

- the voltage left after gravity, Coulomb friction and E, ``W = V_b − k·(g_m + c + E)``, is
  split: a fraction ``speed_fraction`` pays the back-EMF and viscous drop at the speed limit
  (capped at the no-load speed), the rest the acceleration ``k·Jᵢ·n·a``; the acceleration is
  also capped by the peak current. So the acceleration limit is the torque the motor still has
  at the speed limit under V_max and I_peak after gravity and friction — valid at any speed the
  plan reaches, not only at the current one;
- E depends on the other joints' limits: one pass with E = 0, then one with E from the first
  pass's (larger) limits, which bounds it for the second pass's (smaller) ones.
- jerk: ``a / t_ramp`` with ``t_ramp = max(τ_mech, La/Ra, 4/rate_hz)``, τ_mech = Jᵢ·Ra/(Km·Kb)
  the motor's mechanical time constant: the acceleration ramps in about the time the motor
  takes to respond, and over several control periods (a documented choice: with La = 0 the
  model itself does not limit jerk).

M(q), g(q) and the Coriolis coefficients come from the seed's closed forms (one casadi call)
and are recomputed only when the arm has moved more than ``refresh_rad`` / ``refresh_m`` on some
joint since the last time (the margin covers the change of M and g within that distance).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray
from ruckig import InputParameter, OutputParameter, Result, Ruckig

from planner.dynamics.actuator import ActuatorSet
from planner.dynamics.closed_form import casadi_dynamics, resolve_payload_kg
from planner.errors import InfeasibleError, InputError
from planner.machines.schema import ArmModel
from planner.trajectory.ocp import motor_voltage_V
from planner.trajectory.result import JointTrajectory

__all__ = [
    "MotionLimits",
    "OnlineMotion",
    "OnlineOutput",
    "plan_online",
    "plan_online_move",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class MotionLimits:
    """Per-joint kinematic limits for ruckig, each shape (n,), joint units (m|rad).

    Attributes:
        v_max: largest velocity in the + sense (> 0), m/s|rad/s.
        v_min: largest velocity in the − sense (< 0).
        a_max: largest acceleration in + (> 0), m/s²|rad/s².
        a_min: largest acceleration in − (< 0).
        j_max: jerk limit (> 0), m/s³|rad/s³.
        q_ref: configuration they were derived at, m|rad.
    """

    v_max: FloatArray
    v_min: FloatArray
    a_max: FloatArray
    a_min: FloatArray
    j_max: FloatArray
    q_ref: FloatArray


@dataclass(frozen=True)
class OnlineOutput:
    """The next set point, each (n,) in joint units, and what is left of the motion.

    Attributes:
        q: position, m|rad. qd: velocity. qdd: acceleration.
        duration_s: time left until the target is reached (0 when there), s.
        finished: the target state is reached.
    """

    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    duration_s: float
    finished: bool


class OnlineMotion:
    """Jerk-limited, motor-aware online motion for a control loop (ruckig underneath).

    Args:
        arm: the arm (a structure the seed's closed forms cover).
        payload_kg: point mass at the tool tip, kg (default: the arm's default).
        rate_hz: control rate, Hz; one :meth:`step` advances 1/rate_hz.
        margin: fraction of V_max and I_peak kept in reserve (covers the change of M(q), g(q)
            within the refresh distance).
        speed_fraction: share of the voltage left after the load that pays for speed (the rest
            for acceleration), in (0, 1).
        refresh_rad, refresh_m: re-derive the limits when a revolute / prismatic joint has moved
            this far since they were derived.

    Raises:
        InputError: bad arguments or payload; an arm the closed forms do not cover.
    """

    def __init__(
        self,
        arm: ArmModel,
        payload_kg: float | None = None,
        rate_hz: float = 1000.0,
        margin: float = 0.03,
        speed_fraction: float = 0.8,
        refresh_rad: float = 0.02,
        refresh_m: float = 0.005,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise InputError(f"rate_hz must be > 0, got {rate_hz}")
        if not 0.0 <= margin < 0.5:
            raise InputError(f"margin must be in [0, 0.5), got {margin}")
        if not 0.0 < speed_fraction < 1.0:
            raise InputError(f"speed_fraction must be in (0, 1), got {speed_fraction}")
        if not (refresh_rad > 0.0 and refresh_m > 0.0):
            raise InputError("refresh_rad and refresh_m must be > 0")
        self.arm = arm
        self.payload_kg = resolve_payload_kg(arm, payload_kg)
        self.rate_hz = float(rate_hz)
        self.dt_s = 1.0 / self.rate_hz
        self.margin = float(margin)
        self.speed_fraction = float(speed_fraction)
        self.dof = n = arm.dof
        self.act = ActuatorSet(arm)
        self.lower = np.array([j.lower.v for j in arm.joints])
        self.upper = np.array([j.upper.v for j in arm.joints])
        self._refresh = np.array(
            [refresh_m if j.type == "prismatic" else refresh_rad for j in arm.joints]
        )
        dyn = casadi_dynamics(arm, self.payload_kg)
        self.tau_joint = dyn.tau  # casadi Function (q, qd, qdd) → τ, for the inverse model
        q = ca.SX.sym("q", n)
        qd = ca.SX.sym("qd", n)
        h = dyn.bias_expr(q, qd) - dyn.gravity_expr(q)
        # h is quadratic in q̇: h_i = q̇ᵀ C_i q̇ with C_i = ½ ∂²h_i/∂q̇², independent of q̇.
        C = ca.vertcat(*[ca.vec(0.5 * ca.hessian(h[i], qd)[0]).T for i in range(n)])
        terms = [dyn.mass_matrix_expr(q), dyn.gravity_expr(q), C]
        self._terms = ca.Function("online_terms", [q, qd], terms)
        # Only joints the terms depend on can make the limits stale (e.g. not the auger's
        # spindle, nor the trailer arm's shoulder).
        allv = ca.vertcat(*[ca.vec(t) for t in terms])
        depends = np.array([bool(ca.depends_on(allv, q[j])) for j in range(n)])
        self._refresh = np.where(depends, self._refresh, np.inf)
        self._ruckig = Ruckig(n, self.dt_s)
        self._inp = InputParameter(n)
        self._out = OutputParameter(n)
        self._inp.min_position = self.lower.tolist()
        self._inp.max_position = self.upper.tolist()
        self._limits: MotionLimits | None = None
        self._target: tuple[list[float], list[float], list[float]] | None = None

    # -- limits ----------------------------------------------------------------------------
    def limits_at(self, q: FloatArray) -> MotionLimits:
        """The motor-derived limits at configuration ``q`` ((n,), m|rad); see the module doc.

        Raises:
            InfeasibleError: a joint whose motor cannot move its load in some sense at all
                (gravity and friction take the whole V_max or I_peak).
        """
        a = self.act
        qv = np.asarray(q, dtype=float).reshape(-1)
        M_raw, g_raw, C_raw = self._terms(qv, np.zeros(self.dof))
        M = np.asarray(M_raw, dtype=float)
        g = np.asarray(g_raw, dtype=float).reshape(-1)
        C = np.abs(np.asarray(C_raw, dtype=float)).reshape(self.dof, self.dof, self.dof)
        ne = a.n * a.efficiency
        k = a.Ra / a.Km
        Vb = a.V_max_V * (1.0 - self.margin)
        Tb = a.Km * a.I_peak_A * (1.0 - self.margin)  # torque at the current limit, N·m
        J = a.J_motor_kg_m2 + np.diag(M) / (a.n * ne)  # motor-side, kg·m²
        gm = g / ne
        Moff = np.abs(M) - np.diag(np.abs(np.diag(M)))
        emf = a.Kb * a.n  # V per joint unit/s
        v_noload = a.no_load_speed_rad_per_s / a.n
        E = np.zeros(self.dof)
        for _pass in range(2):
            W_pos = Vb - k * (gm + a.coulomb_pos_Nm + E)
            W_neg = Vb + k * (gm + a.coulomb_neg_Nm - E)
            T_pos = Tb - (gm + a.coulomb_pos_Nm + E)
            T_neg = Tb + (gm + a.coulomb_neg_Nm - E)
            for name, W, T in (("+", W_pos, T_pos), ("−", W_neg, T_neg)):
                bad = np.flatnonzero((W <= 0.0) | (T <= 0.0))
                if bad.size:
                    j = int(bad[0])
                    raise InfeasibleError(
                        "voltage" if W[j] <= 0.0 else "current",
                        f"joint {j + 1} ({self.arm.joints[j].name})",
                        f"the motor cannot move the joint in the {name} sense: gravity, friction "
                        f"and coupling take all of V_max/I_peak at q = {qv.tolist()}",
                        "reduce the payload or use a stronger motor",
                    )
            kv_pos = emf + k * a.viscous_pos * a.n
            kv_neg = emf + k * a.viscous_neg * a.n
            v_pos = np.minimum(self.speed_fraction * W_pos / kv_pos, v_noload)
            v_neg = np.minimum(self.speed_fraction * W_neg / kv_neg, v_noload)
            a_pos = np.minimum(
                (W_pos - kv_pos * v_pos) / (k * J * a.n),
                (T_pos - a.viscous_pos * a.n * v_pos) / (J * a.n),
            )
            a_neg = np.minimum(
                (W_neg - kv_neg * v_neg) / (k * J * a.n),
                (T_neg - a.viscous_neg * a.n * v_neg) / (J * a.n),
            )
            if _pass == 0:
                A = np.maximum(a_pos, a_neg)
                Vel = np.maximum(v_pos, v_neg)
                E = (Moff @ A + np.einsum("ijk,j,k->i", C, Vel, Vel)) / ne
        if np.any(a_pos <= 0.0) or np.any(a_neg <= 0.0):
            j = int(np.flatnonzero((a_pos <= 0.0) | (a_neg <= 0.0))[0])
            raise InfeasibleError(
                "current",
                f"joint {j + 1} ({self.arm.joints[j].name})",
                "no acceleration is left at the derived speed limit",
                "reduce the payload or use a stronger motor",
            )
        tau_mech = J * a.Ra / (a.Km * a.Kb)
        tau_elec = np.where(a.Ra > 0.0, a.La / a.Ra, 0.0)
        t_ramp = np.maximum(np.maximum(tau_mech, tau_elec), 4.0 * self.dt_s)
        return MotionLimits(
            v_max=v_pos,
            v_min=-v_neg,
            a_max=a_pos,
            a_min=-a_neg,
            j_max=np.maximum(a_pos, a_neg) / t_ramp,
            q_ref=qv.copy(),
        )

    @property
    def limits(self) -> MotionLimits | None:
        """The limits in use (None before the first :meth:`step`)."""
        return self._limits

    def _apply(self, lim: MotionLimits) -> None:
        inp = self._inp
        inp.max_velocity = lim.v_max.tolist()
        inp.min_velocity = lim.v_min.tolist()
        inp.max_acceleration = lim.a_max.tolist()
        inp.min_acceleration = lim.a_min.tolist()
        inp.max_jerk = lim.j_max.tolist()
        self._limits = lim

    # -- the loop --------------------------------------------------------------------------
    def step(
        self,
        q: FloatArray,
        qd: FloatArray,
        qdd: FloatArray,
        q_target: FloatArray,
        qd_target: FloatArray | float = 0.0,
        qdd_target: FloatArray | float = 0.0,
    ) -> OnlineOutput:
        """Advance one control period from the state (q, q̇, q̈) towards the target.

        All arguments (n,) in joint units (m|rad, /s, /s²); targets default to rest. Pass back
        the returned state (or the measured one) at the next call.

        Raises:
            InputError: a target outside the joint limits or a target velocity/acceleration
                beyond the derived limits (ruckig reports the input invalid).
            InfeasibleError: the motors cannot move the load (see :meth:`limits_at`).
        """
        inp = self._inp
        q_arr = np.asarray(q, dtype=float)
        lim = self._limits
        if lim is None or np.any(np.abs(q_arr - lim.q_ref) > self._refresh):
            self._apply(self.limits_at(q_arr))
        inp.current_position = q_arr.tolist()
        inp.current_velocity = np.asarray(qd, dtype=float).tolist()
        inp.current_acceleration = np.asarray(qdd, dtype=float).tolist()
        target = (
            np.asarray(q_target, dtype=float).tolist(),
            np.broadcast_to(np.asarray(qd_target, dtype=float), (self.dof,)).tolist(),
            np.broadcast_to(np.asarray(qdd_target, dtype=float), (self.dof,)).tolist(),
        )
        if target != self._target:
            self._set_target(target)
        out = self._out
        res = self._ruckig.update(inp, out)
        if res != Result.Working and res != Result.Finished:
            raise InputError(
                f"ruckig could not plan from q = {q_arr.tolist()} to {target[0]} ({res.name})",
                "keep the target within the joint limits and its velocity/acceleration within "
                "the derived limits (OnlineMotion.limits)",
            )
        remaining = max(out.trajectory.duration - out.time, 0.0)
        return OnlineOutput(
            q=np.array(out.new_position),
            qd=np.array(out.new_velocity),
            qdd=np.array(out.new_acceleration),
            duration_s=0.0 if res == Result.Finished else remaining,
            finished=res == Result.Finished,
        )

    def _set_target(self, target: tuple[list[float], list[float], list[float]]) -> None:
        qt = np.asarray(target[0])
        if qt.shape != (self.dof,) or not np.all(np.isfinite(qt)):
            raise InputError(f"q_target must be {self.dof} finite values, got {target[0]}")
        bad = np.flatnonzero((qt < self.lower - 1e-12) | (qt > self.upper + 1e-12))
        if bad.size:
            j = int(bad[0])
            raise InputError(
                f"q_target: joint {j + 1} ({self.arm.joints[j].name}) = {qt[j]:g} is outside "
                f"its limits [{self.lower[j]:g}, {self.upper[j]:g}]",
                "give a target within the joint's travel",
            )
        self._inp.target_position = target[0]
        self._inp.target_velocity = target[1]
        self._inp.target_acceleration = target[2]
        self._target = target


def plan_online_move(
    arm: ArmModel,
    q_from: FloatArray,
    q_to: FloatArray,
    payload_kg: float | None = None,
    rate_hz: float = 1000.0,
    max_duration_s: float = 600.0,
    motion: OnlineMotion | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """A whole rest-to-rest motion made by running :class:`OnlineMotion` offline.

    Args:
        arm: the arm.
        q_from, q_to: start and goal, (n,), m|rad.
        payload_kg: point mass at the tool tip, kg.
        rate_hz: sample (control) rate, Hz.
        max_duration_s: give up beyond this (a safeguard; the motion is then infeasible).
        motion: an :class:`OnlineMotion` to reuse (its arm, payload and rate are used).

    Returns:
        ``(time_s (T,), q, qd, qdd (T, n))``, from t = 0 (the start, at rest) to the first
        sample at the target; a zero-length move gives one sample.

    Raises:
        InputError: endpoints of the wrong length, non-finite or outside the joint limits.
        InfeasibleError: the motors cannot make the move.
    """
    om = motion if motion is not None else OnlineMotion(arm, payload_kg, rate_hz=rate_hz)
    n = om.dof
    q0 = np.asarray(q_from, dtype=float).reshape(-1)
    q1 = np.asarray(q_to, dtype=float).reshape(-1)
    for name, v in (("q_from", q0), ("q_to", q1)):
        if v.shape != (n,) or not np.all(np.isfinite(v)):
            raise InputError(f"{name} must have {n} finite values, got {v.tolist()}")
        bad = np.flatnonzero((v < om.lower - 1e-12) | (v > om.upper + 1e-12))
        if bad.size:
            j = int(bad[0])
            raise InputError(
                f"{name}: joint {j + 1} ({arm.joints[j].name}) = {v[j]:g} is outside its limits "
                f"[{om.lower[j]:g}, {om.upper[j]:g}]",
                "give a value within the joint's travel",
            )
    zero = np.zeros(n)
    qs, vs, accs = [q0.copy()], [zero.copy()], [zero.copy()]
    if not np.array_equal(q0, q1):
        q, v, acc = q0, zero, zero
        for _ in range(math.ceil(max_duration_s * om.rate_hz)):
            o = om.step(q, v, acc, q1)
            q, v, acc = o.q, o.qd, o.qdd
            qs.append(q)
            vs.append(v)
            accs.append(acc)
            if o.finished:
                break
        else:
            raise InfeasibleError(
                "duration",
                arm.name,
                f"the online motion did not reach the target within {max_duration_s:g} s",
                "check the limits (OnlineMotion.limits_at) or raise max_duration_s",
            )
    Q = np.array(qs, dtype=float)
    t = np.arange(Q.shape[0], dtype=float) * om.dt_s
    return t, Q, np.array(vs, dtype=float), np.array(accs, dtype=float)


def plan_online(
    arm: ArmModel,
    q_from: FloatArray,
    q_to: FloatArray,
    payload_kg: float | None = None,
    rate_hz: float = 1000.0,
    max_duration_s: float = 600.0,
    motion: OnlineMotion | None = None,
) -> JointTrajectory:
    """:func:`plan_online_move` as a :class:`JointTrajectory`, with the voltage and current
    (each (T, n), V and A) the exact inverse model needs (closed-form dynamics, 7.11 friction
    by the sense of motion)."""
    om = motion if motion is not None else OnlineMotion(arm, payload_kg, rate_hz=rate_hz)
    t, q, qd, qdd = plan_online_move(arm, q_from, q_to, max_duration_s=max_duration_s, motion=om)
    tau = np.asarray(om.tau_joint(q.T, qd.T, qdd.T), dtype=float).T.reshape(q.shape)
    volt, cur = motor_voltage_V(om.act, qd, qdd, tau, np.sign(q[-1] - q[0]))
    return JointTrajectory(time_s=t, q=q, qd=qd, qdd=qdd, voltage_V=volt, current_A=cur)


def step_time_us(
    arm: ArmModel, q_from: FloatArray, q_to: FloatArray, payload_kg: float | None = None
) -> FloatArray:
    """Wall time of every :meth:`OnlineMotion.step` of one move, µs, shape (steps,).

    For benchmarks: the median is the figure to compare with a 1 kHz loop's budget (limits are
    re-derived on the steps where the arm has moved far enough, which shows in the tail).
    """
    import time

    om = OnlineMotion(arm, payload_kg)
    q = np.asarray(q_from, dtype=float)
    v = np.zeros(om.dof)
    acc = np.zeros(om.dof)
    goal = np.asarray(q_to, dtype=float)
    times: list[float] = []
    clock = time.perf_counter
    for _ in range(math.ceil(600.0 * om.rate_hz)):
        t0 = clock()
        o = om.step(q, v, acc, goal)
        times.append(clock() - t0)
        q, v, acc = o.q, o.qd, o.qdd
        if o.finished:
            break
    return np.asarray(times, dtype=float) * 1e6
