"""Missions: a mission file in, a complete, verified, timed plan out.

``load_mission`` (validate a file) → ``plan_mission`` (schedule trips, choose stops, route legs,
plan every arm cycle, assemble the timeline) → ``write_outputs`` (plan.json, trajectories/,
report.html). ``plan_auger_cycle`` and ``plan_arm_move`` plan one cycle or one move alone.

Modules, one job each: :mod:`~planner.mission.schema` (the file), :mod:`~planner.mission.loading`
and :mod:`~planner.mission.overrides` (reading it), :mod:`~planner.mission.prepare`,
:mod:`~planner.mission.scheduler`, :mod:`~planner.mission.legs` (routing and its retry policy),
:mod:`~planner.mission.rounds` (re-scheduling on routed times),
:mod:`~planner.mission.jobs` and :mod:`~planner.mission.cycle` (arm cycles),
:mod:`~planner.mission.pool` (worker processes), :mod:`~planner.mission.assembly` (timeline and
binding), :mod:`~planner.mission.plan` (the whole), :mod:`~planner.mission.results` (typed
records and plan.schema.json), :mod:`~planner.mission.outputs` and
:mod:`~planner.mission.report` (files).
"""

from planner.errors import Violation
from planner.mission.cycle import CycleResult, MoveCache, PlannedMove
from planner.mission.legs import LegPlan, Route, Router
from planner.mission.loading import load_mission
from planner.mission.outputs import write_outputs
from planner.mission.overrides import MissionError, apply_mission_overrides
from planner.mission.plan import MissionPlan, plan_arm_move, plan_auger_cycle, plan_mission
from planner.mission.prepare import Prepared, prepare_mission
from planner.mission.results import PlanDocument, plan_json_schema, write_plan_schema
from planner.mission.schema import SOIL_PRESETS, Mission, mission_json_schema, write_mission_schema
from planner.mission.timeline import KINDS, Activity, Timeline

__all__ = [
    "KINDS",
    "SOIL_PRESETS",
    "Activity",
    "CycleResult",
    "LegPlan",
    "Mission",
    "MissionError",
    "MissionPlan",
    "MoveCache",
    "PlanDocument",
    "PlannedMove",
    "Prepared",
    "Route",
    "Router",
    "Timeline",
    "Violation",
    "apply_mission_overrides",
    "load_mission",
    "mission_json_schema",
    "plan_arm_move",
    "plan_auger_cycle",
    "plan_json_schema",
    "plan_mission",
    "prepare_mission",
    "write_mission_schema",
    "write_outputs",
    "write_plan_schema",
]
