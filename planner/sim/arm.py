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

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from planner.dynamics import ActuatorSet, RigidBody
from planner.errors import InputError
from planner.machines.schema import ArmModel

__all__ = [
    "ArmReference",
    "ArmSimulator",
    "ControllerConfig",
    "ControllerGains",
    "EnergyLedger",
    "ExternalLoad",
    "SimEvent",
    "SimResult",
    "ToolForce",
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
        motor_angle_rad: θm = n·q, motor radians (zero at q = 0).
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
        self.brk_pos = lst(np.maximum(a.stiction_Nm, a.coulomb_pos_Nm))
        self.brk_neg = lst(np.maximum(a.stiction_Nm, -a.coulomb_neg_Nm))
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
                if sj > 0.0:
                    c, b = self.cp[j], self.bp[j]
                elif sj < 0.0:
                    c, b = self.cn[j], self.bn[j]
                else:
                    c, b = 0.0, self.bp[j]
                    any_stuck = True
                c_s[j], b_s[j] = c, b
                g = Km[j] / Ra_e[j]
                D = neta[j] * n[j] * (g * Kb[j] + b)
                tau[j] = neta[j] * (g * V_e[j] - c) + tau_ext[j] - D * qd[j]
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
            wm = nj * u[j]
            qd_new = qd[j] + h * w[j]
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
                net = Km[j] * im - self.Jm[j] * nj * w[j] - f[j]
                self.e_tr[j] += h * (1.0 - self.eta[j]) * net * wm
            self.e_ext[j] += h * tau_ext[j] * u[j]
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

    def _kinetic(self, q: FloatArray | list[float], qd: FloatArray | list[float]) -> float:
        qa, qda = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        M = self.sim.rigid_body.mass_matrix(qa)
        wm = np.asarray(self.n) * qda
        return 0.5 * float(qda @ M @ qda) + 0.5 * float(np.sum(np.asarray(self.Jm) * wm**2))

    def substep(self, h: float, V: list[float]) -> None:
        """Advance by h with voltage V (n,), splitting at zero-velocity and end-stop events."""
        rng = self.rng
        qm_l = [self.q[j] + 0.5 * h * self.qd[j] for j in rng]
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
                if sj * qd_new <= 0.0:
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


class ArmSimulator:
    """Forward simulator of the full coupled model of an arm (see the module docstring).

    Args:
        arm: the arm description.
        payload_kg: point mass at the tool tip, kg (default: the arm's default payload).
        external_load: joint-side loads from the environment (``ExternalLoad``), or None.
        tool_force: force on the tool tip from the environment (``ToolForce``), or None.
        dt_s: integration substep, s (None: derived from the time constants, ≤ 1 ms).

    Raises:
        InputError: a bad payload or time step.
    """

    def __init__(
        self,
        arm: ArmModel,
        payload_kg: float | None = None,
        external_load: ExternalLoad | None = None,
        tool_force: ToolForce | None = None,
        dt_s: float | None = None,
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
        q_mid = np.where(self.continuous, 0.0, 0.5 * (self.lower + self.upper))
        i_eq = a.J_motor_kg_m2 + np.diag(self.rigid_body.mass_matrix(q_mid)) / a.n**2
        b = 0.5 * (a.viscous_pos + a.viscous_neg) + a.Km * a.Kb / a.Ra
        self.mechanical_time_constant_s: FloatArray = i_eq / b
        tau_e = np.where(a.La > 0.0, a.La / a.Ra, np.inf)
        self.electrical_time_constant_s: FloatArray = tau_e
        auto = min(1e-3, float(np.min(i_eq / b)) / 5.0, float(np.min(tau_e)) / 2.0)
        if dt_s is None:
            self.dt_s = auto
        else:
            if not (math.isfinite(dt_s) and dt_s > 0.0):
                raise InputError(f"dt_s must be a positive time step in seconds, got {dt_s}")
            self.dt_s = float(dt_s)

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
        rec: _Recorder,
        eng: _Engine,
        q_start: FloatArray,
        q_ref: FloatArray | None = None,
        gains: ControllerGains | None = None,
    ) -> SimResult:
        a = self.actuators
        theta = rec.q * a.n
        res = 2.0 * math.pi / a.counts_per_rev
        counts = np.floor(theta / res + 1e-9).astype(np.int64)
        p = self.p_tool_in_base_m(rec.q)
        p_ref = err = None
        if q_ref is not None:
            p_ref = self.p_tool_in_base_m(q_ref)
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
            kinetic_start_J=ke(rec.q[0], rec.qd[0]),
            kinetic_end_J=ke(rec.q[-1], rec.qd[-1]),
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
        ``ActuatorSet.voltage_for`` (+ La·di/dt), with the expected loads when ``loads``."""
        rb = self.rigid_body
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
        st = self.actuators.voltage_for(qd, qdd, tau)
        v = np.asarray(st.voltage_V, dtype=float)
        La = self.actuators.La
        if np.any(La > 0.0) and q.shape[0] > 1:
            v = v + La * np.gradient(np.asarray(st.current_A), t_s, axis=0)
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
        eng = _Engine(self, t0, q0, reference.qd[0].copy())
        rec = _Recorder()
        rng = range(self.dof)
        n = a.n.tolist()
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

        def measure(q: list[float]) -> list[float]:
            if quant:
                return [floor(q[j] * n[j] / res[j] + 1e-9) * res[j] for j in rng]
            return [q[j] * n[j] for j in rng]

        th_prev = measure(eng.q)
        w_f = [float(x) for x in reference.qd[0] * a.n]
        match = ctl.filter_reference_velocity
        tr_prev = th_ref[0]
        w_fr = list(w_f)
        vc = [0.0] * self.dof
        sat = [False] * self.dof
        for k in range(K):
            th = measure(eng.q)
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

    def state(self, eng: _Engine, voltage_V: list[float], saturated: list[bool]) -> None:
        self._q.append(list(eng.q))
        self._qd.append(list(eng.qd))
        self._stuck.append([x == 0.0 for x in eng.s])
        self._volt.append(list(voltage_V))
        self._sat.append(list(saturated))

    def interval(self, eng: _Engine) -> None:
        inv = 1.0 / eng.acc_t
        self._cur.append([x * inv for x in eng.acc_i])
        self._i2.append([x * inv for x in eng.acc_i2])
        self._imax.append(list(eng.acc_imax))

    def finish(self, eng: _Engine) -> None:
        V = self._volt[-1]
        i = [
            eng.i[j] if eng.La[j] > 0.0 else (V[j] - eng.Kb[j] * eng.n[j] * eng.qd[j]) / eng.Ra[j]
            for j in eng.rng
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
