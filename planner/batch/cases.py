"""Case functions: what a study computes per case.

A case function takes a :class:`~planner.batch.study.Case` and returns an object (or mapping)
with ``feasible``, ``total_duration_s`` and ``binding_constraint`` (a ``MissionPlan`` does);
it may declare the ``case.<name>`` parameters it accepts in a ``case_params`` attribute. It must
be importable by ``module:function`` in every worker.

- :func:`mission_case` (the default): load the base mission with the case's overrides and plan
  it with :func:`planner.mission.plan_mission`.
- :func:`auger_drill_case`: closed-form steady drilling of the auger arm (the mission planner's
  model, :mod:`planner.mission.drilling`): can the spindle and vertical motors hold the soil's
  torque and thrust within the planning limits and their continuous current, and how long does
  drilling to depth take. Fast (no planning), for motor and gear screening.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from planner.batch.missions import load_case_mission, plan_case_mission
from planner.batch.study import Case, CaseParam
from planner.errors import InfeasibleError
from planner.machines.loader import load_arm
from planner.machines.schema import ArmModel
from planner.mission.drilling import DrillSteady, auger_drilling

if TYPE_CHECKING:
    from planner.mission import MissionPlan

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
    """Steady drilling of the auger arm at constant speed (the screen's verdict).

    Attributes:
        feasible: both motors within the planning limits (as the mission planner) and, for
            sustained drilling, their continuous current rating.
        spindle_speed_rad_per_s: spindle (joint) speed while drilling, rad/s (0 if infeasible).
        feed_m_per_s: the vertical joint's speed, m/s.
        duration_s: time to drill ``depth_m``, s (inf if infeasible).
        binding: ``"<limit>:<joint>"`` of the limit that sets the speed (``speed`` — the rated
            speed —, ``voltage``) or makes it infeasible (``auger_torque``, ``auger_thrust``,
            ``current_cont``).
        spindle_current_A, vertical_current_A: steady motor currents, A (NaN when the soil
            is beyond the planning limits).
        steady: the mission planner's steady drilling (None when beyond its limits).
    """

    feasible: bool
    spindle_speed_rad_per_s: float
    feed_m_per_s: float
    duration_s: float
    binding: str
    spindle_current_A: float
    vertical_current_A: float
    steady: DrillSteady | None = None


def drill_steady(
    arm: ArmModel,
    soil_torque_Nm: float,
    thrust_N: float,
    depth_m: float,
    auger_lead_m_per_rev: float,
    spindle: str = "spindle",
    vertical: str = "vertical",
    headroom: float = 0.1,
) -> DrillResult:
    """Fastest steady drilling the motors allow: the mission planner's model
    (:func:`planner.mission.drilling.auger_drilling`), plus the continuous current.

    The spindle turns at ω against ``soil_torque_Nm`` while the vertical axis feeds at
    v = lead·ω/(2π) pushing ``thrust_N``; ω is the largest speed at which both motors stay
    within the limits the planner plans to (V_max and I_peak less ``headroom`` and the
    feedback reserve, and the rated no-load speed), so the screen's drilling time is the one a
    planned mission takes. Drilling is sustained, so the screen also refuses a steady current
    above a motor's continuous rating (``current_cont``), which the mission planner reports
    but does not refuse.

    Args:
        arm: the auger arm.
        soil_torque_Nm: torque the soil resists the auger with, N·m (seed 8.2.2: 1.7 dry,
            5.1 with rocks).
        thrust_N: downward force the auger needs, N (seed: about 44.5 N).
        depth_m: depth to drill, m.
        auger_lead_m_per_rev: auger advance per turn, m/rev.
        spindle, vertical: names of the two joints.
        headroom: fraction of V_max and I_peak kept free for the feedback controller (as the
            mission's ``planning.headroom``, default 10 %).
    """
    names = [j.name for j in arm.joints]
    isp, ivt = names.index(arm.joint(spindle).name), names.index(arm.joint(vertical).name)
    try:
        st = auger_drilling(
            arm, soil_torque_Nm, thrust_N, auger_lead_m_per_rev, headroom,
            vertical=ivt, spindle=isp,
        )  # fmt: skip
    except InfeasibleError as exc:
        joint = spindle if exc.constraint == "auger_torque" else vertical
        nan = math.nan
        return DrillResult(False, 0.0, 0.0, math.inf, f"{exc.constraint}:{joint}", nan, nan)
    i_s, i_v = float(abs(st.current_A[isp])), float(abs(st.current_A[ivt]))
    for name, k, i in ((spindle, isp, i_s), (vertical, ivt, i_v)):
        if i > st.continuous_current_A[k]:
            return DrillResult(False, 0.0, 0.0, math.inf, f"current_cont:{name}", i_s, i_v, st)
    return DrillResult(
        True,
        st.spindle_speed_rad_per_s,
        st.feed_m_per_s,
        st.time_to_drill_s(depth_m, auger_lead_m_per_rev),
        f"{st.binding}:{st.binding_joint}",
        i_s,
        i_v,
        st,
    )


_DRILL_PARAMS = {
    "soil_torque_Nm": CaseParam("torque", 1.7, "soil torque on the auger (seed 8.2.2)"),
    "thrust_N": CaseParam("force", 44.5, "thrust the auger needs (seed 8.2.2: about 10 lb)"),
    "depth_m": CaseParam("length", 0.14, "sample depth (seed 8.1: 140 mm)"),
    "auger_lead_m_per_rev": CaseParam(
        "lead", 0.005, "assumed: 5 mm per turn, as the mission's auger.pitch_m_per_rev"
    ),
    "arm": CaseParam("text", "auger_arm", "models.<key> of the auger arm"),
    "headroom": CaseParam(
        "dimensionless", 0.1, "share of V_max and I_peak kept for the feedback (planning.headroom)"
    ),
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
        headroom=float(p["headroom"]),
    )
    return CaseOutcome(r.feasible, r.duration_s if r.feasible else math.nan, r.binding)


auger_drill_case.case_params = _DRILL_PARAMS  # type: ignore[attr-defined]


# --------------------------------------------------------------------------- missions


def check_mission_override(mission_path: Path, path: str, value: object) -> None:
    """Check that ``mission.<path> = value`` applies to the base mission and validates.

    Raises:
        PlannerError: unknown path, a value the mission schema refuses (naming the field).
    """
    load_case_mission(mission_path, {path: value}, {})


def mission_case(case: Case) -> MissionPlan:
    """Plan the case's mission: the base (or generated) mission with the case's overrides."""
    return plan_case_mission(case)
