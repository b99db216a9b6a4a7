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

Effects (``Joint.effects``, :class:`planner.dynamics.effects.ArmEffects`; the equations of
:mod:`planner.sim.joint`).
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

Engines. The equations above run in one of two engines that agree to rounding: the Python engine
(:class:`planner.sim.engine.PythonEngine`, pinocchio's ABA per substep: any arm, any load) — the
reference — and the compiled one (:mod:`planner.sim.arm_kernel`, numba), which runs a whole
``run_voltage`` or ``track`` in one kernel with the rigid-body terms from the seed's closed forms
(PRR trailer arm B.22–B.24, PPR auger arm 8.11–8.13) and is chosen by default where it applies: a
bundled structure, no ``tool_force``, and an ``external_load`` that is None or a
:class:`planner.dynamics.loads.TabulatedLoad` (a declared form the kernel evaluates without calling
Python).

Controller (:meth:`ArmSimulator.track`). Sampled at ``rate_hz`` with a zero-order hold; per tick
V = V_ff + kp·(q_ref − q_enc) + kd·(q̇_ref − q̇_enc), clipped to ±V_max. q_enc is the quantised
encoder (whole counts of 2π/counts_per_rev at the motor), q̇_enc its backward difference through
a first-order low-pass (with ``filter_reference_velocity``, q̇_ref goes through the same
estimator, so the derivative term is the filtered rate of the position error). V_ff is the
inverse model (``RigidBody.rnea`` + ``ActuatorSet.voltage_for``, with the expected loads along
the reference) at the middle of the hold interval.
Gains derived from the model when not given (:func:`planner.sim.controller.derive_gains`): per
joint, the motor-side plant I_eq·θ̈ + B·θ̇ = (Km/Ra)·V with I_eq = Jm + M_ii/n² (mean over the
reference) and B = b + Km·Kb/Ra gets a closed loop of natural frequency ω_n = 2π·``bandwidth_hz``
and damping ``damping_ratio``: Kp = ω_n²·I_eq·Ra/Km, Kd = max(0, 2ζω_n·I_eq − B)·Ra/Km (per motor
radian; ×n per joint unit).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from planner.dynamics import ActuatorSet, RigidBody
from planner.dynamics.closed_form_kernel import bias_batch, closed_form_packed, mass_batch
from planner.dynamics.effects import ArmEffects
from planner.dynamics.loads import (
    PACKED_FLOAT_COLUMNS,
    PACKED_INT_COLUMNS,
    ExternalLoad,
    TabulatedLoad,
    ToolForce,
)
from planner.errors import InputError
from planner.machines.schema import ArmModel
from planner.sim import arm_kernel as _kern
from planner.sim.controller import ControllerConfig, ControllerGains, derive_gains
from planner.sim.engine import LOCK_FACTOR, CompiledRecord, CompiledRun, PythonEngine, Recorder
from planner.sim.reference import ArmReference, checked_2d
from planner.sim.result import EnergyLedger, SimEvent, SimResult

__all__ = ["ArmSimulator"]

FloatArray = NDArray[np.float64]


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
        self.tool_frame_id = int(self.rigid_body.pinocchio_model.getFrameId("tool_tip"))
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
    ) -> tuple[CompiledRecord, CompiledRun]:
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
        lock = LOCK_FACTOR * max(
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
            li = np.zeros((0, PACKED_INT_COLUMNS), dtype=np.int64)
            lf = np.zeros((0, PACKED_FLOAT_COLUMNS))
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
        rec = CompiledRecord(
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
        run = CompiledRun(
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
    def check_load(self, x: object) -> FloatArray:
        a = np.asarray(x, dtype=float).reshape(-1)
        if a.shape != (self.dof,) or not np.all(np.isfinite(a)):
            raise InputError(
                f"external_load must return {self.dof} finite joint forces/torques, got {a!r}"
            )
        return a

    def check_force(self, x: object) -> FloatArray:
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
            out[k] = self._fk_data.oMf[self.tool_frame_id].translation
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
        V = checked_2d(voltage_V, "voltage_V", t.size, self.dof)
        q = self._vec(q0, "q0")
        qd = np.zeros(self.dof) if qd0 is None else self._vec(qd0, "qd0")
        self._check_start(q)
        if self.engine == "compiled":
            crec, crun = self._run_compiled(t, V, q, qd)
            return self._result(t, crec, crun, q)
        eng = PythonEngine(self, float(t[0]), q, qd)
        rec = Recorder()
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
        rec: Recorder | CompiledRecord,
        eng: PythonEngine | CompiledRun,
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
        """The PD gains for ``controller`` (:func:`planner.sim.controller.derive_gains`), (n,)
        each. ``q_samples`` (K, n): configurations whose mean M_ii sets I_eq (default:
        mid-travel)."""
        return derive_gains(
            self.arm,
            controller,
            q_samples,
            rigid_body=self.rigid_body,
            actuators=self.actuators,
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
            Mq = mass_batch(self._rb_closed, qc)
            tau = np.einsum("kij,kj->ki", Mq, qdd) + bias_batch(self._rb_closed, qc, qdc)
            if loads and isinstance(self.external_load, TabulatedLoad):
                tau = tau - self.external_load.evaluate(t_s, q, qd)
            return self._voltage_of(t_s, q, qd, qdd, tau)
        tau = np.empty_like(q)
        model, data = self._fk_model, self._fk_data
        for k in range(q.shape[0]):
            tau[k] = pin.rnea(model, data, q[k], qd[k], qdd[k])  # = RigidBody.rnea, unchecked
            if loads and self.external_load is not None:
                tau[k] -= self.check_load(self.external_load(float(t_s[k]), q[k], qd[k]))
            if loads and self.tool_force is not None:
                J = rb.tool_jacobian(q[k])
                p = rb.p_tool_in_base_m(q[k])
                tau[k] -= J.T @ self.check_force(self.tool_force(float(t_s[k]), p, J @ qd[k]))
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
        eng = PythonEngine(self, t0, q0, reference.qd[0].copy())
        rec = Recorder()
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
