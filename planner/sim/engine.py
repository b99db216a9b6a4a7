"""The Python engine of :class:`planner.sim.ArmSimulator` and the record of a run.

:class:`PythonEngine` integrates the equations of :mod:`planner.sim.arm` with pinocchio's ABA
per substep (any arm, any load): the reference the compiled engine
(:mod:`planner.sim.arm_kernel`) is checked against. :class:`Recorder` collects its samples;
:class:`CompiledRecord` and :class:`CompiledRun` hold what a compiled run returns in the same
shape, so one function assembles the :class:`planner.sim.result.SimResult` of either.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from planner.sim.result import SimEvent

if TYPE_CHECKING:
    from planner.sim.arm import ArmSimulator

__all__ = ["LOCK_FACTOR", "CompiledRecord", "CompiledRun", "PythonEngine", "Recorder"]

FloatArray = NDArray[np.float64]

LOCK_FACTOR = 1e12
"""Reflected inertia of a locked (stuck) joint, relative to the largest M_ii."""
_EPS_T = 1e-12


class PythonEngine:
    """State and substep of one run of the Python engine (allocated per run).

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
        self.lock = LOCK_FACTOR * max(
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
        self.fid = sim.tool_frame_id
        self.ext = sim.external_load
        self.tool = sim.tool_force
        self._zero = [0.0] * nj

    # ------------------------------------------------------------------ loads
    def _loads(self, t: float, q: FloatArray, qd: FloatArray) -> list[float]:
        if self.ext is None and self.tool is None:
            return self._zero
        tau = np.zeros(self.nj)
        if self.ext is not None:
            tau += self.sim.check_load(self.ext(t, q.copy(), qd.copy()))
        if self.tool is not None:
            J = pin.computeFrameJacobian(
                self.model, self.data, q, self.fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )[:3]
            p = np.array(self.data.oMf[self.fid].translation)
            f = self.sim.check_force(self.tool(t, p, J @ qd))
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


@dataclass(frozen=True)
class CompiledRecord:
    """Sample buffers of a compiled run, (T, n) each (the fields of :class:`Recorder`)."""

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
class CompiledRun:
    """The ledger and events of a compiled run (the fields of :class:`PythonEngine` that
    the simulator's result assembly reads), J per joint (n,)."""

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


class Recorder:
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

    def state(self, eng: PythonEngine, voltage_V: list[float], saturated: list[bool]) -> None:
        self._q.append(list(eng.q))
        self._qd.append(list(eng.qd))
        self._stuck.append(eng.stuck_list())
        self._th.append(eng.motor_angles())
        self._wm.append(eng.motor_speeds())
        self._volt.append(list(voltage_V))
        self._sat.append(list(saturated))

    def interval(self, eng: PythonEngine) -> None:
        inv = 1.0 / eng.acc_t
        self._cur.append([x * inv for x in eng.acc_i])
        self._i2.append([x * inv for x in eng.acc_i2])
        self._imax.append(list(eng.acc_imax))

    def finish(self, eng: PythonEngine) -> None:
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
