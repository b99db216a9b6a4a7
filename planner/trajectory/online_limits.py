"""The motor-derived kinematic limits that :class:`planner.trajectory.online.OnlineMotion`
gives ruckig: per joint, velocity, acceleration and jerk limits from the DC-motor model at a
configuration (the formulas are in :mod:`planner.trajectory.online`'s module doc).

:class:`MotorLimits` derives them three ways, which the tests compare:

- the compiled kernel on the seed's closed forms (:mod:`planner.trajectory.online_kernel`,
  2–5 µs with the call), where they apply;
- otherwise the casadi SX graph of the same formulas translated into straight-line Python
  (:func:`planner.trajectory.online_codegen.sx_to_python`, a few µs), or casadi's own call;
- the numpy reference, step by step (≈ 200 µs), which also gives the error message when a
  motor cannot move its load.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from planner.dynamics import RigidBody
from planner.dynamics.actuator import ActuatorSet
from planner.dynamics.closed_form import casadi_dynamics
from planner.dynamics.closed_form_kernel import closed_form_packed
from planner.errors import InfeasibleError
from planner.machines.schema import ArmModel
from planner.trajectory import online_kernel as ok_
from planner.trajectory.online_codegen import _casadi_call, sx_to_python

__all__ = ["MotionLimits", "MotorLimits"]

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


class MotorLimits:
    """The limits of ``arm`` (with ``payload_kg`` at the tool tip, kg) from its motor model.

    Args:
        arm: the arm.
        payload_kg: point mass at the tool tip, kg (resolved: not None).
        dt_s: control period, s (the jerk limit ramps over at least four).
        margin: fraction of V_max and I_peak kept in reserve.
        speed_fraction: share of the voltage left after the load that pays for speed.
        resync_fraction: the velocity and acceleration tracking tolerances the kernel also
            returns, as a fraction of the larger limit of each joint.

    Attributes:
        act: the arm's actuators.
        depends: (n,) bool, per joint: the limits depend on its position (so its motion can
            make them stale; e.g. not the auger's spindle, nor the trailer arm's shoulder).
        tau_joint: casadi Function (q, q̇, q̈) → τ ((n,) each, joint units, N·m|N), for the
            inverse model.
    """

    def __init__(
        self,
        arm: ArmModel,
        payload_kg: float,
        dt_s: float,
        margin: float,
        speed_fraction: float,
        resync_fraction: float,
    ) -> None:
        self.arm = arm
        self.dof = n = arm.dof
        self.act = ActuatorSet(arm)
        self.dt_s = dt_s
        self.margin = margin
        self.speed_fraction = speed_fraction
        self._resync_fraction = resync_fraction
        dyn = casadi_dynamics(arm, payload_kg)
        self.tau_joint = dyn.tau
        q = ca.SX.sym("q", n)
        qd = ca.SX.sym("qd", n)
        h = dyn.bias_expr(q, qd) - dyn.gravity_expr(q)
        # h is quadratic in q̇: h_i = q̇ᵀ C_i q̇ with C_i = ½ ∂²h_i/∂q̇², independent of q̇.
        C = ca.vertcat(*[ca.vec(0.5 * ca.hessian(h[i], qd)[0]).T for i in range(n)])
        terms = [dyn.mass_matrix_expr(q), dyn.gravity_expr(q), C]
        self._terms = ca.Function("online_terms", [q, qd], terms)
        allv = ca.vertcat(*[ca.vec(t) for t in terms])
        self.depends = np.array([bool(ca.depends_on(allv, q[j])) for j in range(n)])
        limits = self._limits_function(q, *terms)
        try:
            self._limits_fast = sx_to_python(limits)
        except NotImplementedError:  # an operation the translator lacks: casadi's own call
            self._limits_fast = _casadi_call(limits)
        # The compiled limits (online_kernel) where the closed forms apply; the translation
        # above otherwise.
        packed, _why = closed_form_packed(
            RigidBody(arm, payload_kg=payload_kg, with_armature=False)
        )
        self._rb_packed = packed
        self._op = self._packed_parameters()
        # The kernel's q argument, one array refilled in place (≈ 0.1 µs, against 0.4 µs hot
        # and ≈ 2 µs cold for a new array, measured; the kernel only reads it).
        self._q_arg = np.zeros(n)
        self._q_fill = self._q_arg.data
        self._q_pack = struct.Struct(f"={n}d").pack_into
        if packed is not None:
            # Load (or compile) the kernel here, not inside the control loop's first step.
            lower = np.array([j.lower.v for j in arm.joints])
            upper = np.array([j.upper.v for j in arm.joints])
            ok_.online_limits(
                np.where(np.isfinite(lower), 0.5 * (lower + upper), 0.0),
                packed,
                self._op,
                self.speed_fraction,
                self.dt_s,
                self._resync_fraction,
            )

    def _limits_function(self, q: ca.SX, M: ca.SX, g: ca.SX, C: ca.SX) -> ca.Function:
        """The limits of :meth:`reference` as one SX Function q → (v+, v−, a+, a−, j, ok).

        ``ok`` is the smallest of the quantities the reference checks for > 0 (voltage and
        torque left after the load, in both passes, and the accelerations): when it is not
        > 0 the reference is called to raise its error.
        """
        a = self.act
        n = self.dof
        ne = a.n * a.efficiency
        k = a.Ra / a.Km
        Vb = a.V_max_V * (1.0 - self.margin)
        Tb = a.Km * a.I_peak_A * (1.0 - self.margin)
        emf = a.Kb * a.n
        v_noload = a.no_load_speed_rad_per_s / a.n
        kv_pos = emf + k * a.viscous_pos * a.n
        kv_neg = emf + k * a.viscous_neg * a.n
        J = [a.J_motor_kg_m2[i] + M[i, i] / (a.n[i] * ne[i]) for i in range(n)]
        gm = [g[i] / ne[i] for i in range(n)]
        E: list[ca.SX | float] = [0.0] * n
        checks: list[ca.SX] = []
        vp: list[ca.SX] = []
        vn: list[ca.SX] = []
        ap: list[ca.SX] = []
        an: list[ca.SX] = []
        for _pass in range(2):
            vp, vn, ap, an = [], [], [], []
            for i in range(n):
                W_pos = Vb[i] - k[i] * (gm[i] + a.coulomb_pos_Nm[i] + E[i])
                W_neg = Vb[i] + k[i] * (gm[i] + a.coulomb_neg_Nm[i] - E[i])
                T_pos = Tb[i] - (gm[i] + a.coulomb_pos_Nm[i] + E[i])
                T_neg = Tb[i] + (gm[i] + a.coulomb_neg_Nm[i] - E[i])
                checks += [W_pos, W_neg, T_pos, T_neg]
                v_pos = ca.fmin(self.speed_fraction * W_pos / kv_pos[i], v_noload[i])
                v_neg = ca.fmin(self.speed_fraction * W_neg / kv_neg[i], v_noload[i])
                vp.append(v_pos)
                vn.append(v_neg)
                ap.append(
                    ca.fmin(
                        (W_pos - kv_pos[i] * v_pos) / (k[i] * J[i] * a.n[i]),
                        (T_pos - a.viscous_pos[i] * a.n[i] * v_pos) / (J[i] * a.n[i]),
                    )
                )
                an.append(
                    ca.fmin(
                        (W_neg - kv_neg[i] * v_neg) / (k[i] * J[i] * a.n[i]),
                        (T_neg - a.viscous_neg[i] * a.n[i] * v_neg) / (J[i] * a.n[i]),
                    )
                )
            if _pass == 0:
                A = [ca.fmax(ap[j], an[j]) for j in range(n)]
                Vel = [ca.fmax(vp[j], vn[j]) for j in range(n)]
                E = []
                for i in range(n):
                    e: ca.SX | float = 0.0
                    for j in range(n):
                        if j != i:
                            e = e + ca.fabs(M[i, j]) * A[j]
                        for kk in range(n):
                            e = e + ca.fabs(C[i, j + n * kk]) * Vel[j] * Vel[kk]
                    E.append(e / ne[i])
        checks += ap + an
        ok = checks[0]
        for c in checks[1:]:
            ok = ca.fmin(ok, c)
        tau_elec = np.where(a.Ra > 0.0, a.La / np.where(a.Ra > 0.0, a.Ra, 1.0), 0.0)
        jerk = []
        for i in range(n):
            tau_mech = J[i] * a.Ra[i] / (a.Km[i] * a.Kb[i])
            t_ramp = ca.fmax(ca.fmax(tau_mech, tau_elec[i]), 4.0 * self.dt_s)
            jerk.append(ca.fmax(ap[i], an[i]) / t_ramp)
        return ca.Function(
            "online_limits",
            [q],
            [ca.vertcat(*x) for x in (vp, vn, ap, an, jerk)] + [ok],
        )

    def at(self, ql: list[float]) -> MotionLimits:
        """The limits at configuration ``ql`` ((n,) floats, m|rad), fast.

        Raises:
            InfeasibleError: a joint whose motor cannot move its load in some sense at all
                (gravity and friction take the whole V_max or I_peak).
        """
        lists = self.lists(ql)
        return MotionLimits(
            v_max=np.array(lists[0]),
            v_min=np.array(lists[1]),
            a_max=np.array(lists[2]),
            a_min=np.array(lists[3]),
            j_max=np.array(lists[4]),
            q_ref=np.array(ql),
        )

    def _packed_parameters(self) -> FloatArray:
        """The per-joint parameters of :func:`planner.trajectory.online_kernel.online_limits`."""
        a = self.act
        op = np.zeros((ok_.OP_SIZE, self.dof))
        op[ok_.OP_N], op[ok_.OP_NE] = a.n, a.n * a.efficiency
        op[ok_.OP_K] = a.Ra / a.Km
        op[ok_.OP_VB] = a.V_max_V * (1.0 - self.margin)
        op[ok_.OP_TB] = a.Km * a.I_peak_A * (1.0 - self.margin)
        op[ok_.OP_JM] = a.J_motor_kg_m2
        op[ok_.OP_CP], op[ok_.OP_CN] = a.coulomb_pos_Nm, a.coulomb_neg_Nm
        op[ok_.OP_BP], op[ok_.OP_BN] = a.viscous_pos, a.viscous_neg
        op[ok_.OP_EMF] = a.Kb * a.n
        op[ok_.OP_VNL] = a.no_load_speed_rad_per_s / a.n
        op[ok_.OP_RA], op[ok_.OP_KM], op[ok_.OP_KB] = a.Ra, a.Km, a.Kb
        op[ok_.OP_TAU_E] = np.where(a.Ra > 0.0, a.La / np.where(a.Ra > 0.0, a.Ra, 1.0), 0.0)
        return op

    def lists(self, ql: list[float]) -> tuple[list[float], ...]:
        """(v_max, v_min, a_max, a_min, j_max) lists at ``ql``, fast; the reference raises."""
        return self.rows(ql)[0]

    def reference(self, q: FloatArray) -> MotionLimits:
        """:meth:`at` in numpy, step by step (the reference; slower, ≈ 200 µs).

        Raises:
            InfeasibleError: as :meth:`at`, naming the joint and the sense.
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

    def _reference_lists(self, ql: list[float]) -> tuple[list[float], ...]:
        """The limit lists from :meth:`reference` (where a fast form gives NaN)."""
        ref = self.reference(np.array(ql))
        return tuple(x.tolist() for x in (ref.v_max, ref.v_min, ref.a_max, ref.a_min, ref.j_max))

    def rows(
        self, ql: list[float]
    ) -> tuple[tuple[list[float], ...], tuple[list[float], list[float]] | None]:
        """The limit lists at ``ql`` and, from the compiled kernel, the velocity and
        acceleration tolerances (None: the caller computes them)."""
        if self._rb_packed is not None:
            self._q_pack(self._q_fill, 0, *ql)
            res, ok_c = ok_.online_limits(
                self._q_arg,
                self._rb_packed,
                self._op,
                self.speed_fraction,
                self.dt_s,
                self._resync_fraction,
            )
            if ok_c > 0.0:  # not NaN
                rows = res.tolist()
                return tuple(rows[:5]), (rows[5], rows[6])
            return self._reference_lists(ql), None
        try:
            vp, vn, ap, an, jerk, ok = self._limits_fast(ql)
        except ArithmeticError:
            ok = [-1.0]
        if not ok[0] > 0.0:  # also NaN
            return self._reference_lists(ql), None
        return (vp, [-v for v in vn], ap, [-x for x in an], jerk), None
