"""Drilling with the auger arm: the soil's loads on the drill move, and the steady drilling speed.

One model for every stage that asks how fast the auger drills: the mission planner
(:mod:`planner.mission.cycle` checks each point's soil with it and plans the drill move with
the same loads), the batch screen (:func:`planner.batch.cases.drill_steady`) and the tests.

**Soil loads** (:class:`LoadSpec`): the soil's torque on the spindle and its thrust on the
vertical axis, as joint loads of the planner and the simulator (a
:class:`~planner.dynamics.loads.TabulatedLoad`, so the compiled simulator evaluates them).

**Steady drilling** (:func:`steady_drilling`): the spindle turning at ω, the vertical axis
feeding pitch/(2π) m per rad, each motor at constant speed needs i = (τ_joint/(n·η) +
friction(n·q̇))/Km and V = Ra·i + Kb·n·q̇. The fastest steady drilling is the largest ω at
which every moving joint stays within the limits the planner plans to
(:class:`~planner.trajectory.constraints.PlanningLimits`: V_max and I_peak less the headroom
and the feedback reserve, and the no-load — rated — speed): where the voltage limit binds, the
speed under load ω = (V_lim − Ra·i(τ))/(Kb·n) falls as the soil torque grows; where the rated
speed binds — the bundled auger arm's 60 V supply above the E-0642's 4800 rpm — the torque
changes the current, not the time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.dynamics import ActuatorSet, RigidBody
from planner.dynamics.loads import LoadTerm, TabulatedLoad
from planner.errors import InfeasibleError
from planner.machines import ArmModel

__all__ = [
    "SOIL_PROBE_DEPTH_M",
    "DrillSteady",
    "LoadSpec",
    "auger_drilling",
    "steady_drilling",
    "tip_rise_per_vertical",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LoadSpec:
    """Soil loads during a drill move (hashable: part of the cache key).

    Attributes:
        torque_Nm: torque the soil opposes to the spindle's turning, N·m.
        thrust_N: force the soil opposes to the vertical axis moving into it, N.
        surface_q: vertical-joint position at which the tip meets the ground, m.
        vertical: index of the vertical joint; spindle: index of the spindle joint.
        down_sign: sign of the vertical joint's motion into the ground (−1: d2 decreases).
    """

    torque_Nm: float
    thrust_N: float
    surface_q: float
    vertical: int = 1
    spindle: int = 2
    down_sign: float = -1.0

    def external_load(self, n: int) -> TabulatedLoad:
        """Joint-side forces the soil applies, N|N·m, positive along +q (the sim's contract).

        Both loads build up over the first 5 mm in the soil (the blade enters it) and oppose
        the motion: the torque the spindle's turning (smoothed over ±0.01 rad/s), the thrust
        only the vertical axis moving into the ground (the soil does not pull the tool down).
        """
        ramp_m = 0.005
        v_eps, w_eps = 1e-4, 1e-2
        iv, isp, sign = self.vertical, self.spindle, self.down_sign
        # depth factor 0 at the surface → 1 at 5 mm in: piecewise linear in q[vertical]
        knots = (self.surface_q, self.surface_q + sign * ramp_m)
        values = (0.0, 1.0)
        if sign < 0.0:
            knots, values = (knots[1], knots[0]), (1.0, 0.0)
        # a TabulatedLoad (not a closure): the compiled simulator evaluates it itself
        thrust = LoadTerm(
            iv, -self.thrust_N, iv, knots, values, iv, v_eps, velocity_sense=float(sign)
        )
        spin = LoadTerm(isp, -self.torque_Nm, iv, knots, values, isp, w_eps)
        return TabulatedLoad(n, (thrust, spin))


@dataclass(frozen=True)
class DrillSteady:
    """Steady drilling in the soil from the DC-motor equations (closed form, no simulation).

    With the spindle turning at ω and the vertical axis feeding pitch/(2π) m per rad, each
    motor needs i = (τ_joint/(n·η) + friction(n·q̇))/Km and V = Ra·i + Kb·n·q̇ (the inverse
    actuator model at constant speed, τ_joint from the rigid body with the soil's loads). The
    fastest steady drilling is the largest ω at which every joint stays within its planning
    limits: the no-load (rated) speed, or the voltage limit — then the speed falls as the soil
    torque grows (speed under load, ω = (V_lim − Ra·i(τ)) / (Kb·n)).

    Attributes:
        spindle_speed_rad_per_s: steady spindle speed in the soil, rad/s (joint side).
        feed_m_per_s: the vertical axis' speed into the soil, m/s.
        binding: ``"speed"`` or ``"voltage"``, and ``binding_joint`` the joint.
        spindle_current_A: the spindle motor's current in the soil, A.
        current_A, voltage_V: motor current and voltage per joint at that speed, shape (n,).
        current_limit_A, voltage_limit_V: the planning limits (headroom and feedback reserve
            taken off), shape (n,).
        max_torque_Nm: the largest soil torque the spindle can drill against at all (its
            current limit, with the thrust as given), N·m.
        continuous_current_A: the motors' continuous (thermal) current rating, shape (n,), A:
            information for sustained drilling (the planner refuses only what the planning
            limits refuse; a screen may also ask for the continuous rating).
    """

    spindle_speed_rad_per_s: float
    feed_m_per_s: float
    binding: str
    binding_joint: str
    spindle_current_A: float
    current_A: FloatArray
    voltage_V: FloatArray
    current_limit_A: FloatArray
    voltage_limit_V: FloatArray
    max_torque_Nm: float
    continuous_current_A: FloatArray

    def time_to_drill_s(self, depth_m: float, pitch_m_per_rev: float) -> float:
        """Time to drill ``depth_m`` (m) at the steady speed with an auger advancing
        ``pitch_m_per_rev`` (m per turn), s: the spindle turns depth·2π/pitch rad."""
        return depth_m * 2.0 * math.pi / pitch_m_per_rev / self.spindle_speed_rad_per_s


def steady_drilling(
    arm: ArmModel,
    load: LoadSpec,
    q_in_soil: FloatArray,
    dq_per_spindle_rad: FloatArray,
    headroom: float,
    payload_kg: float = 0.0,
) -> DrillSteady:
    """The steady drilling speed under ``load`` (see :class:`DrillSteady`).

    Args:
        q_in_soil: a configuration with the tip deeper than the loads' 5 mm ramp, (n,), m|rad.
        dq_per_spindle_rad: direction of the drill move per spindle radian, (n,) (the
            spindle's entry is 1; the vertical axis' −pitch/(2π)).
        headroom: fraction of V_max and I_peak kept free for the feedback (as the planner).

    Raises:
        InfeasibleError: ``auger_torque`` / ``auger_thrust`` when the spindle / vertical motor
            cannot turn / feed against the soil within its planning current or voltage limit.
    """
    act = ActuatorSet(arm)
    body = RigidBody(arm, payload_kg=payload_kg)
    q = np.asarray(q_in_soil, float)
    d = np.asarray(dq_per_spindle_rad, float)
    # the trajectory stage (toppra, the simulator) is loaded when a move is planned, not when
    # the mission stage is imported (`planner check` reads missions without planning)
    from planner.trajectory.constraints import PlanningLimits
    from planner.trajectory.verify import feedback_reserve_A

    reserve = feedback_reserve_A(arm, None, q[None, :], payload_kg)
    lim = PlanningLimits.from_actuators(act, headroom, headroom, feedback_current_A=reserve)
    ext = load.external_load(arm.dof)
    isp, ivt = load.spindle, load.vertical

    def state(w: float) -> tuple[FloatArray, FloatArray]:
        qd = d * w
        tau = body.rnea(q, qd, np.zeros_like(q)) - ext(0.0, q, qd)
        st = act.voltage_for(qd[None, :], np.zeros((1, q.size)), tau[None, :])
        return st.voltage_V[0], st.current_A[0]

    moving = np.abs(d) > 0.0
    w_speed = float(np.min(lim.speed[moving] / np.abs(d[moving])))

    def fits(w: float) -> bool:
        v, _ = state(w)
        return bool(np.all(np.abs(v[moving]) <= lim.voltage_V[moving] + 1e-12))

    # current at a crawl (5 % of the rated speed, where the loads' smoothing of the sense of
    # motion has saturated): the soil's share of it does not depend on the speed
    v0, i0 = state(0.05 * w_speed)
    names = [j.name for j in arm.joints]
    # max torque: i is affine in the soil torque (τ/(n·η·Km) per N·m)
    per_Nm = 1.0 / (act.n[isp] * act.efficiency[isp] * act.Km[isp])
    max_torque = load.torque_Nm + (lim.current_A[isp] - abs(i0[isp])) / per_Nm
    for idx, what, need, unit in (
        (isp, "auger_torque", load.torque_Nm, "N·m"),
        (ivt, "auger_thrust", load.thrust_N, "N"),
    ):
        over_i = abs(i0[idx]) > lim.current_A[idx]
        over_v = abs(v0[idx]) > lim.voltage_V[idx]
        if over_i or over_v:
            lack = (
                f"{abs(i0[idx]):.1f} A at its motor, above the planning limit "
                f"{lim.current_A[idx]:.1f} A (I_peak {act.I_peak_A[idx]:g} A less headroom "
                "and feedback reserve)"
                if over_i
                else f"{abs(v0[idx]):.1f} V even at a crawl, above the {lim.voltage_V[idx]:.1f} V "
                "limit"
            )
            extra = f"; the spindle drills at most {max_torque:.1f} N·m" if idx == isp else ""
            raise InfeasibleError(
                what,
                "",
                f"the soil needs {need:g} {unit} on joint {names[idx]}, i.e. {lack}{extra}",
                "use a stronger motor or gear (machines.arm_overrides), or another point",
            )
    if fits(w_speed):
        w, binding, bj = w_speed, "speed", names[int(np.argmin(
            np.where(moving, lim.speed / np.maximum(np.abs(d), 1e-300), np.inf)
        ))]  # fmt: skip
    else:
        lo_w, hi_w = 0.0, w_speed
        for _ in range(60):  # V is affine in ω piecewise: bisection to 1e-18 of the range
            mid = 0.5 * (lo_w + hi_w)
            lo_w, hi_w = (mid, hi_w) if fits(mid) else (lo_w, mid)
        w = lo_w
        v, _ = state(w)
        ratio = np.where(moving, np.abs(v) / lim.voltage_V, -np.inf)
        binding, bj = "voltage", names[int(np.argmax(ratio))]
    v, i = state(w)
    return DrillSteady(
        spindle_speed_rad_per_s=float(w),
        feed_m_per_s=float(abs(d[ivt]) * w),
        binding=binding,
        binding_joint=bj,
        spindle_current_A=float(abs(i[isp])),
        current_A=i,
        voltage_V=v,
        current_limit_A=np.asarray(lim.current_A, float),
        voltage_limit_V=np.asarray(lim.voltage_V, float),
        max_torque_Nm=float(max_torque),
        continuous_current_A=np.asarray(act.I_cont_A, float),
    )


SOIL_PROBE_DEPTH_M = 0.01
"""Depth at which the steady drilling is evaluated, m: past the loads' 5 mm ramp."""


def tip_rise_per_vertical(arm: ArmModel, q: FloatArray, vertical: int = 1) -> float:
    """How far the tool tip rises (along −y0: y0 points down, seed 8.13) per unit of the
    vertical joint at configuration ``q`` (n,), m per m. Linear in the joint (a prismatic
    axis), so two evaluations of the forward kinematics give it exactly."""
    body = RigidBody(arm, payload_kg=0.0)
    q0 = np.asarray(q, float).copy()
    q1 = q0.copy()
    q0[vertical], q1[vertical] = 0.0, 1.0
    return float(body.p_tool_in_base_m(q0)[1] - body.p_tool_in_base_m(q1)[1])


def auger_drilling(
    arm: ArmModel,
    torque_Nm: float,
    thrust_N: float,
    pitch_m_per_rev: float,
    headroom: float,
    *,
    drill_position_m: float | None = None,
    surface_q2_m: float | None = None,
    height_per_q2: float | None = None,
    vertical: int = 1,
    spindle: int = 2,
) -> DrillSteady:
    """The steady drilling of the auger arm in soil of ``torque_Nm`` and ``thrust_N``
    (:func:`steady_drilling`), :data:`SOIL_PROBE_DEPTH_M` below the surface, the spindle and
    the vertical axis coupled by the auger's ``pitch_m_per_rev``.

    Args:
        headroom: fraction of V_max and I_peak kept free for the feedback (the mission's
            ``planning.headroom``).
        drill_position_m: the first joint's position over the point (default mid-travel:
            the arm's dynamics at constant speed do not depend on it).
        surface_q2_m: the vertical joint's position with the tip at the ground (default
            mid-travel; the loads depend only on the depth below it).
        height_per_q2: tip rise per unit of the vertical joint (default: from the
            kinematics, :func:`tip_rise_per_vertical`).
        vertical, spindle: joint indices.

    Raises:
        InfeasibleError: as :func:`steady_drilling`.
    """
    lo = np.array([j.lower.v for j in arm.joints])
    hi = np.array([j.upper.v for j in arm.joints])
    q = np.where([j.continuous for j in arm.joints], 0.0, 0.5 * (lo + hi))
    q[spindle] = 0.0
    if drill_position_m is not None:
        q[0] = drill_position_m
    slope = tip_rise_per_vertical(arm, q, vertical) if height_per_q2 is None else height_per_q2
    surface = float(q[vertical]) if surface_q2_m is None else surface_q2_m
    load = LoadSpec(torque_Nm, thrust_N, surface, vertical=vertical, spindle=spindle)
    q[vertical] = surface - SOIL_PROBE_DEPTH_M / slope
    d = np.zeros(arm.dof)
    d[vertical] = -pitch_m_per_rev / (2.0 * math.pi) / slope
    d[spindle] = 1.0
    return steady_drilling(arm, load, q, d, headroom)
