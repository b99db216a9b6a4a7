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

The names below are imported on first use: `planner check` (load and prepare a mission) loads
neither the router, nor the trajectory stage, nor the report.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from planner.errors import Violation
from planner.lazy import lazy_attributes

if TYPE_CHECKING:
    from planner.mission.cycle import CycleResult, MoveCache, PlannedMove
    from planner.mission.legs import LegPlan, Route, Router
    from planner.mission.loading import load_mission
    from planner.mission.outputs import write_outputs
    from planner.mission.overrides import MissionError, apply_mission_overrides
    from planner.mission.plan import MissionPlan, plan_arm_move, plan_auger_cycle, plan_mission
    from planner.mission.prepare import Prepared, prepare_mission
    from planner.mission.results import PlanDocument, plan_json_schema, write_plan_schema
    from planner.mission.schema import (
        SOIL_PRESETS,
        Mission,
        mission_json_schema,
        write_mission_schema,
    )
    from planner.mission.timeline import KINDS, Activity, Timeline

_WHERE = {
    "Activity": "timeline",
    "CycleResult": "cycle",
    "KINDS": "timeline",
    "LegPlan": "legs",
    "Mission": "schema",
    "MissionError": "overrides",
    "MissionPlan": "plan",
    "MoveCache": "cycle",
    "PlanDocument": "results",
    "PlannedMove": "cycle",
    "Prepared": "prepare",
    "Route": "legs",
    "Router": "legs",
    "SOIL_PRESETS": "schema",
    "Timeline": "timeline",
    "apply_mission_overrides": "overrides",
    "load_mission": "loading",
    "mission_json_schema": "schema",
    "plan_arm_move": "plan",
    "plan_auger_cycle": "plan",
    "plan_json_schema": "results",
    "plan_mission": "plan",
    "prepare_mission": "prepare",
    "write_mission_schema": "schema",
    "write_outputs": "outputs",
    "write_plan_schema": "results",
}


__getattr__ = lazy_attributes(__name__, _WHERE)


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
