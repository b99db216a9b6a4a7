"""Case functions: what a study computes per case.

A case function takes a :class:`~planner.batch.study.Case` and returns an object (or mapping)
with ``feasible``, ``total_duration_s`` and ``binding_constraint`` (a ``MissionPlan`` does);
it may declare the ``case.<name>`` parameters it accepts in a ``case_params`` attribute. It must
be importable by ``module:function`` in every worker.

- :func:`mission_case` (the default): load the base mission with the case's overrides and plan
  it with :func:`planner.mission.plan_mission`.
- :func:`auger_drill_case`: closed-form steady drilling of the auger arm: can the spindle and
  vertical motors hold the soil's torque and thrust within their voltage and continuous current,
  and how long does drilling to depth take. Fast (no planning), for motor and gear screening.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planner.batch.missions import load_case_mission, plan_case_mission
from planner.batch.study import Case, CaseParam
from planner.machines.loader import load_arm
from planner.machines.schema import ArmModel, Joint

__all__ = [
    "CaseOutcome",
    "DrillResult",
    "auger_drill_case",
    "check_mission_override",
    "drill_steady",
    "mission_case",
]


@dataclass(frozen=True)
class CaseOutcome:
    """What the results table keeps of a case.

    Attributes:
        feasible: whether the case can be done.
        total_duration_s: its time (mission time for a mission), s; NaN if not computed.
        binding_constraint: the constraint that limits it (time if feasible, feasibility if
            not), e.g. ``"voltage:spindle"``; "" when none binds.
    """

    feasible: bool
    total_duration_s: float
    binding_constraint: str


# --------------------------------------------------------------------------- closed form


@dataclass(frozen=True)
class DrillResult:
    """Steady drilling of one joint pair at constant speed.

    Attributes:
        feasible: both motors within V_max and their continuous current.
        spindle_speed_rad_per_s: spindle (joint) speed while drilling, rad/s (0 if infeasible).
        feed_m_per_s: vertical feed, m/s.
        duration_s: time to drill ``depth_m``, s (inf if infeasible).
        binding: ``"<limit>:<joint>"`` of the limit that sets the speed or makes it infeasible.
        spindle_current_A, vertical_current_A: steady motor currents, A.
    """

    feasible: bool
    spindle_speed_rad_per_s: float
    feed_m_per_s: float
    duration_s: float
    binding: str
    spindle_current_A: float
    vertical_current_A: float


def _motor_line(j: Joint, load_joint: float) -> tuple[float, float, float]:
    """Steady motor of joint ``j`` carrying ``load_joint`` (N|N·m): V = a + b·ω_joint, I, n.

    From V = Ra·i + Kb·ω_m, i = (τ_joint/(n·η) + c + β·ω_m)/Km, ω_m = n·ω_joint (6.7–6.23,
    7.11 with Coulomb c and viscous β for positive motion).
    """
    n = j.motor_rad_per_joint_unit
    eta = j.transmission.efficiency.v
    km, kb, ra = j.motor.Km_Nm_per_A.v, j.motor.Kb_V_s_per_rad.v, j.motor.Ra_ohm.v
    c = j.friction.coulomb_pos_Nm.v
    beta = j.friction.viscous_pos_Nm_s_per_rad.v
    i0 = (load_joint / (n * eta) + c) / km
    a = ra * i0
    b = (kb + ra * beta / km) * n
    return a, b, i0


def drill_steady(
    arm: ArmModel,
    soil_torque_Nm: float,
    thrust_N: float,
    depth_m: float,
    auger_lead_m_per_rev: float,
    spindle: str = "spindle",
    vertical: str = "vertical",
) -> DrillResult:
    """Fastest steady drilling the motors allow, in closed form.

    The spindle turns at ω against ``soil_torque_Nm`` while the vertical axis feeds at
    v = lead·ω/(2π) pushing ``thrust_N`` (gravity's help ignored: conservative). Each motor's
    voltage is linear in ω, so the top speed is the smaller root of V = V_max; the current is
    checked against the continuous rating (drilling is sustained).

    Args:
        arm: the auger arm.
        soil_torque_Nm: torque the soil resists the auger with, N·m (seed 8.2.2: 1.7 dry,
            5.1 with rocks).
        thrust_N: downward force the auger needs, N (seed: about 44.5 N).
        depth_m: depth to drill, m.
        auger_lead_m_per_rev: auger advance per turn, m/rev.
    """
    js, jv = arm.joint(spindle), arm.joint(vertical)
    lead_rad = auger_lead_m_per_rev / (2.0 * math.pi)  # m per rad of spindle
    a_s, b_s, i_s0 = _motor_line(js, soil_torque_Nm)
    a_v, b_v, i_v0 = _motor_line(jv, thrust_N)
    b_v *= lead_rad  # vertical joint speed = lead_rad · ω
    beta_s = js.friction.viscous_pos_Nm_s_per_rad.v / js.motor.Km_Nm_per_A.v
    beta_v = jv.friction.viscous_pos_Nm_s_per_rad.v / jv.motor.Km_Nm_per_A.v
    limits = []
    for name, a, b, j in (("spindle", a_s, b_s, js), ("vertical", a_v, b_v, jv)):
        w = (j.motor.V_max_V.v - a) / b
        limits.append((w, f"voltage:{name}"))
    w, binding = min(limits)
    # Continuous current limits the torque, not the speed (viscous terms add a little with ω).
    n_s = js.motor_rad_per_joint_unit
    n_v = jv.motor_rad_per_joint_unit * lead_rad
    i_s = i_s0 + beta_s * n_s * max(w, 0.0)
    i_v = i_v0 + beta_v * n_v * max(w, 0.0)
    if w <= 0.0:
        return DrillResult(False, 0.0, 0.0, math.inf, binding, i_s, i_v)
    for name, i, j in (("spindle", i_s, js), ("vertical", i_v, jv)):
        if i > j.motor.I_cont_A:
            return DrillResult(False, 0.0, 0.0, math.inf, f"current_cont:{name}", i_s, i_v)
    feed = lead_rad * w
    return DrillResult(True, w, feed, depth_m / feed, binding, i_s, i_v)


_DRILL_PARAMS = {
    "soil_torque_Nm": CaseParam("torque", 1.7, "soil torque on the auger (seed 8.2.2)"),
    "thrust_N": CaseParam("force", 44.5, "thrust the auger needs (seed 8.2.2: about 10 lb)"),
    "depth_m": CaseParam("length", 0.14, "sample depth (seed 8.1: 140 mm)"),
    "auger_lead_m_per_rev": CaseParam(
        "lead", 0.005, "assumed: 5 mm per turn, as the mission's auger.pitch_m_per_rev"
    ),
    "arm": CaseParam("text", "auger_arm", "models.<key> of the auger arm"),
}


def auger_drill_case(case: Case) -> CaseOutcome:
    """Closed-form drilling feasibility and time of the auger arm (see :func:`drill_steady`).

    Model overrides come from ``models.<arm>.*`` axes; soil torque, thrust, depth and auger lead
    from ``case.*`` axes (defaults: the seed's dry soil, 44.5 N, 140 mm, 5 mm/rev).
    """
    p = {k: case.param(k, spec) for k, spec in _DRILL_PARAMS.items()}
    key = str(p["arm"])
    arm = load_arm(case.model_source(key), case.model_overrides(key) or None)
    r = drill_steady(
        arm,
        float(p["soil_torque_Nm"]),
        float(p["thrust_N"]),
        float(p["depth_m"]),
        float(p["auger_lead_m_per_rev"]),
    )
    return CaseOutcome(r.feasible, r.duration_s if r.feasible else math.nan, r.binding)


auger_drill_case.case_params = _DRILL_PARAMS  # type: ignore[attr-defined]


# --------------------------------------------------------------------------- missions


def check_mission_override(mission_path: Path, path: str, value: Any) -> None:
    """Check that ``mission.<path> = value`` applies to the base mission and validates.

    Raises:
        PlannerError: unknown path, a value the mission schema refuses (naming the field).
    """
    load_case_mission(mission_path, {path: value}, {})


def mission_case(case: Case) -> Any:
    """Plan the case's mission: the base (or generated) mission with the case's overrides."""
    return plan_case_mission(case)
