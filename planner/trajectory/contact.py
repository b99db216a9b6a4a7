"""Holding the tool in contact with the ground at a bounded force, simulated like every move.

A dwell (the laser-ablation cell held on the ground, :mod:`planner.mission.ablation`) starts
where the approach ended: at rest with the tool tip on the surface. Its plan presses the tip
``δ = F_target / k`` into the ground along the approach direction (a quintic ramp of
``press_s``), holds it there for the dwell, and releases it back to the surface (``press_s``),
so the next move starts where it was planned. The ground is :class:`GroundContact`, a
spring–damper on the tool tip (a ``ToolForce``), and the plan is verified by
:func:`planner.trajectory.verify.verify_trajectory` — the same arm simulator and controller as
every other move, with the contact in the simulation and in the controller's feedforward (a
controller that knows the force it means to press with). The contact force is then read from
the simulated tool tip: the hold is kept when its peak stays within the bound and, over the
dwell, it stays at least half the target.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.dynamics import ActuatorSet, RigidBody
from planner.dynamics.loads import ContactTerm, TabulatedLoad
from planner.errors import InputError
from planner.machines.schema import ArmModel
from planner.trajectory.api import inverse_model
from planner.trajectory.constraints import PlanningLimits
from planner.trajectory.path import joints_for_tool_points
from planner.trajectory.result import CSV_RATE_HZ, JointTrajectory, MoveResult
from planner.trajectory.verify import (
    TRACKING_TOLERANCE_M,
    ControllerConfig,
    feedback_reserve_A,
    verify_trajectory,
)

__all__ = ["PRESS_S", "ContactHold", "GroundContact", "plan_contact_hold"]

FloatArray = NDArray[np.float64]

PRESS_S = 0.2
"""Shortest time to build up (and release) the contact force, s (assumed: two periods of the
controller's 10 Hz position loop, so the arm follows the ramp)."""
DAMPER_SHARE = 0.5
"""The press is slow enough that the ground's damper takes at most this share of the target
force at the ramp's fastest (1.875·δ/press_s) (assumed: with the default bound at twice the
target, a faster press overshoots it)."""
MIN_FORCE_SHARE = 0.5
"""The contact counts as kept while the force stays above this share of the target (assumed:
the ablation cell seals on the ground at half its nominal force)."""


@dataclass(frozen=True)
class GroundContact:
    """The ground as a spring–damper under the tool tip, a ``ToolForce``.

    Attributes:
        surface_point_in_base_m: a point of the ground plane, (3,), m, base axes.
        normal_in_base: unit normal of the plane out of the ground, (3,), base axes.
        stiffness_N_per_m: spring of the ground, N/m.
        damping_N_s_per_m: its damper, N·s/m (acts only while in contact; the ground never
            pulls: the force is ≥ 0 along the normal).
    """

    surface_point_in_base_m: FloatArray
    normal_in_base: FloatArray
    stiffness_N_per_m: float
    damping_N_s_per_m: float

    def penetration_m(self, p_tool_in_base_m: FloatArray) -> FloatArray:
        """Depth of tool tips (…, 3) below the surface, m (negative above it)."""
        d = np.asarray(p_tool_in_base_m, dtype=float) - self.surface_point_in_base_m
        return np.asarray(-(d @ self.normal_in_base), dtype=float)

    def normal_force_N(
        self, p_tool_in_base_m: FloatArray, v_tool_in_base_m_per_s: FloatArray
    ) -> FloatArray:
        """Force of the ground along its normal on tips (…, 3) moving at (…, 3), N (≥ 0)."""
        x = self.penetration_m(p_tool_in_base_m)
        xd = -(np.asarray(v_tool_in_base_m_per_s, dtype=float) @ self.normal_in_base)
        f = self.stiffness_N_per_m * x + self.damping_N_s_per_m * xd
        return np.asarray(np.where(x > 0.0, np.maximum(f, 0.0), 0.0), dtype=float)

    def __call__(self, t_s: float, p: FloatArray, v: FloatArray) -> FloatArray:
        """The force on the tool tip, (3,), N, base axes (the ``ToolForce`` contract).

        Written out in floats (the simulator calls it every substep): the same numbers as
        :meth:`normal_force_N` times the normal."""
        nx, ny, nz = (float(c) for c in self.normal_in_base)
        sx, sy, sz = (float(c) for c in self.surface_point_in_base_m)
        x = -((p[0] - sx) * nx + (p[1] - sy) * ny + (p[2] - sz) * nz)
        if x <= 0.0:
            return np.zeros(3)
        xd = -(v[0] * nx + v[1] * ny + v[2] * nz)
        f = max(self.stiffness_N_per_m * x + self.damping_N_s_per_m * xd, 0.0)
        return np.array([f * nx, f * ny, f * nz])


@dataclass(frozen=True)
class ContactHold:
    """A simulated hold in contact.

    Attributes:
        result: the hold as a move: its plan (press, dwell, release) and the verification's
            verdict, currents and voltages (``verified`` False when not simulated).
        peak_force_N: largest simulated contact force, N (NaN when not simulated).
        min_dwell_force_N: smallest contact force over the dwell, N (NaN when not simulated).
        target_force_N, max_force_N: the force aimed for and its bound, N.
        penetration_cmd_m: how far the plan presses the tip into the ground, m.
        violated: the force left its bound or the contact was lost.
    """

    result: MoveResult
    peak_force_N: float
    min_dwell_force_N: float
    target_force_N: float
    max_force_N: float
    penetration_cmd_m: float
    violated: bool

    def to_json(self) -> dict[str, float]:
        """The contact figures (``violated`` as 1.0 / 0.0)."""
        return {
            "peak_force_N": self.peak_force_N,
            "min_dwell_force_N": self.min_dwell_force_N,
            "target_force_N": self.target_force_N,
            "max_force_N": self.max_force_N,
            "penetration_cmd_m": self.penetration_cmd_m,
            "violated": 1.0 if self.violated else 0.0,
        }


def _ramp(s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Quintic 0 → 1 over s ∈ [0, 1] with zero rate and curvature at both ends: value and
    first and second derivatives in s."""
    s = np.clip(s, 0.0, 1.0)
    return (
        10 * s**3 - 15 * s**4 + 6 * s**5,
        30 * s**2 - 60 * s**3 + 30 * s**4,
        60 * s - 180 * s**2 + 120 * s**3,
    )


def _joint_contact(
    arm: ArmModel,
    contact: GroundContact,
    J: FloatArray,
    q_contact: FloatArray,
    enabled: bool,
) -> tuple[TabulatedLoad, int, float] | None:
    """The ground as a contact on the one prismatic joint that moves the tip along the normal
    (the load, the joint, the tip's motion along the normal per joint unit), or None when no
    joint alone does."""
    if not enabled:
        return None
    g = J.T @ contact.normal_in_base  # tip motion along the normal per joint unit, (n,)
    j = int(np.argmax(np.abs(g)))
    others = np.delete(np.abs(g), j)
    if arm.joints[j].type != "prismatic" or np.any(others > 1e-9 * abs(g[j])):
        return None
    gj = abs(float(g[j]))
    term = ContactTerm(
        joint=j,
        surface_q=float(q_contact[j]),
        sense=1.0 if g[j] > 0.0 else -1.0,
        stiffness=contact.stiffness_N_per_m * gj**2,
        damping=contact.damping_N_s_per_m * gj**2,
    )
    return TabulatedLoad(arm.dof, (), (term,)), j, float(g[j])


def plan_contact_hold(
    arm: ArmModel,
    q_contact: FloatArray,
    q_clear: FloatArray,
    dwell_s: float,
    target_force_N: float,
    max_force_N: float,
    stiffness_N_per_m: float,
    *,
    payload_kg: float = 0.0,
    verify: bool = True,
    headroom: float = 0.1,
    press_s: float | None = None,
    controller: ControllerConfig | None = None,
    tracking_tolerance_m: float = TRACKING_TOLERANCE_M,
    joint_space: bool = True,
) -> ContactHold:
    """Press the tool tip into the ground at ``q_contact`` for ``dwell_s`` (module docstring).

    Args:
        q_contact: joints with the tip on the surface, (n,), m|rad (where the approach ends).
        q_clear: joints the approach came from, (n,): the ground's normal is the direction
            from the contact to there.
        target_force_N, max_force_N: force aimed for and its bound, N.
        stiffness_N_per_m: the ground's stiffness, N/m; its damping is critical on the arm's
            effective mass along the normal (with the rotors' reflected inertia).
        verify: simulate the hold (otherwise it is planned, not verified).
        headroom: fraction of V_max and I_peak the limits reported with the plan keep free.
        press_s: time of the press and of the release, s (default: :data:`PRESS_S`, or longer
            where the ground's damping needs it, :data:`DAMPER_SHARE`).
        joint_space: where one prismatic joint alone moves the tip along the normal (the
            other joints' Jacobian columns are orthogonal to it), model the ground as a
            :class:`~planner.dynamics.loads.ContactTerm` on that joint — the same force to first
            order in the other joints' small motion, and the compiled simulator runs it — rather
            than as a tool-tip force (the Python engine). ``extra["contact_model"]`` says which.

    Raises:
        InputError: non-positive forces, stiffness or times, or a contact pose whose
            approach has no direction.
    """
    t0 = time.perf_counter()
    for name, value in (
        ("target_force_N", target_force_N),
        ("max_force_N", max_force_N),
        ("stiffness_N_per_m", stiffness_N_per_m),
        ("press_s", 1.0 if press_s is None else press_s),
    ):
        if not (math.isfinite(value) and value > 0.0):
            raise InputError(f"contact hold: {name} must be > 0, got {value}")
    if not (math.isfinite(dwell_s) and dwell_s >= 0.0):
        raise InputError(f"contact hold: dwell_s must be ≥ 0, got {dwell_s}")
    qc = np.asarray(q_contact, dtype=float)
    rigid = RigidBody(arm, payload_kg=payload_kg)
    act = ActuatorSet(arm)
    p_c = rigid.p_tool_in_base_m(qc)
    up = rigid.p_tool_in_base_m(np.asarray(q_clear, dtype=float)) - p_c
    if not np.linalg.norm(up) > 1e-9:
        raise InputError("contact hold: the approach pose is the contact pose (no direction)")
    n = up / np.linalg.norm(up)
    # effective mass along the normal, rotors included: 1 / (nᵀ J M⁻¹ Jᵀ n)
    J = rigid.tool_jacobian(qc)
    M = RigidBody(arm, payload_kg=payload_kg, with_armature=True).mass_matrix(qc)
    m_eff = 1.0 / float(n @ J @ np.linalg.solve(M, J.T @ n))
    contact = GroundContact(
        p_c, n, float(stiffness_N_per_m), 2.0 * math.sqrt(stiffness_N_per_m * m_eff)
    )
    delta = target_force_N / stiffness_N_per_m
    if press_s is None:
        # quintic ramp: fastest rate 1.875·δ/press_s; its damper force c·rate ≤ share·target
        press_s = max(
            PRESS_S, 1.875 * contact.damping_N_s_per_m / (DAMPER_SHARE * stiffness_N_per_m)
        )
    q_press = joints_for_tool_points(arm, (p_c - delta * n)[None, :], qc)[0]
    joint_contact = _joint_contact(arm, contact, J, qc, joint_space)
    ext_load = None if joint_contact is None else joint_contact[0]
    tool_force = contact if joint_contact is None else None

    # press, dwell, release on the controller's ticks
    total = 2.0 * press_s + dwell_s
    count = math.ceil(total * CSV_RATE_HZ - 1e-9) + 1
    t = np.arange(count) / CSV_RATE_HZ
    t_end = float(t[-1])
    s_up, sd_up, sdd_up = _ramp(t / press_s)
    s_dn, sd_dn, sdd_dn = _ramp((t_end - t) / press_s)
    s = np.minimum(s_up, s_dn)
    on_up = t <= t_end - press_s  # the press (and the dwell); after it the release
    sd = np.where(on_up, sd_up / press_s, -sd_dn / press_s)
    sdd = np.where(on_up, sdd_up, sdd_dn) / press_s**2
    dq = q_press - qc
    q = qc + s[:, None] * dq
    qd = sd[:, None] * dq
    qdd = sdd[:, None] * dq
    v, i = inverse_model(rigid, act, t, q, qd, qdd, ext_load, tool_force)
    tr = JointTrajectory(time_s=t, q=q, qd=qd, qdd=qdd, voltage_V=v, current_A=i)
    reserve = feedback_reserve_A(arm, controller, np.vstack([qc, q_press]), payload_kg)
    lim = PlanningLimits.from_actuators(act, headroom, headroom, feedback_current_A=reserve)
    names = list(act.names)
    nan = np.full(len(names), np.nan)
    figures = {"peak": math.nan, "min": math.nan}
    verified = simulated = violated = False
    violations = []
    max_v = np.max(np.abs(v), axis=0)
    max_i = np.max(np.abs(i), axis=0)
    rms_i = np.sqrt(np.mean(i**2, axis=0))
    track, joint_err, verify_s, sim = math.nan, nan, 0.0, None
    extra: dict[str, object] = {
        "dwell_s": float(dwell_s),
        "press_s": float(press_s),
        "contact_model": "tool" if joint_contact is None else "joint",
    }
    if verify:
        chk = verify_trajectory(
            arm,
            tr,
            payload_kg,
            ext_load,
            tool_force,
            controller,
            tracking_tolerance_m,
            settle_s=0.0,
        )
        res = chk.simulation
        assert res is not None  # verify_trajectory keeps the run
        ts = np.asarray(res.time_s, dtype=float)
        if joint_contact is None:
            ps = np.asarray(res.p_tool_in_base_m, dtype=float)
            # tool velocities J(q)·q̇; exactly 0 where the arm is at rest (held by stiction)
            vs = np.zeros_like(ps)
            for k in np.nonzero(np.any(np.asarray(res.qd) != 0.0, axis=1))[0]:
                vs[k] = rigid.tool_jacobian(res.q[k]) @ res.qd[k]
            f = contact.normal_force_N(ps, vs)
        else:
            load, j, g = joint_contact
            # the joint force is g·f, f the ground's force along its normal
            f = load.evaluate(ts, np.asarray(res.q), np.asarray(res.qd))[:, j] / g
        dwell = (ts >= press_s - 1e-9) & (ts <= press_s + dwell_s + 1e-9)
        figures["peak"] = float(np.max(f))
        figures["min"] = float(np.min(f[dwell])) if dwell.any() else float(f[-1])
        violated = (
            figures["peak"] > max_force_N or figures["min"] < MIN_FORCE_SHARE * target_force_N
        )
        verified, simulated, violations = chk.verified, True, list(chk.violations)
        max_v, max_i, rms_i = chk.max_voltage_V, chk.max_current_A, chk.rms_current_A
        track, joint_err, verify_s = chk.max_tracking_error_m, chk.max_joint_error, chk.time_s
        extra["saturated_share"] = [float(x) for x in chk.saturated_share]
        sim = res
    result = MoveResult(
        duration_s=tr.duration_s,
        method="contact_hold",
        verified=verified,
        trajectory=tr,
        joint_names=names,
        max_voltage_V=max_v,
        max_current_A=max_i,
        rms_current_A=rms_i,
        continuous_current_A=act.I_cont_A.copy(),
        max_tracking_error_m=track,
        max_joint_error=joint_err,
        binding=None,
        bindings=[],
        compute_time_s=time.perf_counter() - t0 - verify_s,
        verify_time_s=verify_s,
        violations=violations,
        iterations=0,
        voltage_limit_V=lim.voltage_V,
        current_limit_A=lim.current_A,
        simulated=simulated,
        extra=extra,
        simulation=sim,
    )
    return ContactHold(
        result=result,
        peak_force_N=figures["peak"],
        min_dwell_force_N=figures["min"],
        target_force_N=float(target_force_N),
        max_force_N=float(max_force_N),
        penetration_cmd_m=float(delta),
        violated=bool(violated),
    )
