"""Missions: a mission file in, a complete, verified, timed plan out.

``load_mission`` (validate a file) → ``plan_mission`` (schedule trips, choose stops, route legs,
plan every arm cycle, assemble the timeline) → ``write_outputs`` (plan.json, trajectories/,
report.html). ``plan_auger_cycle`` and ``plan_arm_move`` plan one cycle or one move alone.
"""

from planner.mission.cycle import CycleResult, MoveCache, PlannedMove
from planner.mission.plan import (
    LegPlan,
    MissionError,
    MissionPlan,
    load_mission,
    plan_arm_move,
    plan_auger_cycle,
    plan_mission,
    prepare_mission,
    write_outputs,
)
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
    "PlannedMove",
    "Timeline",
    "load_mission",
    "mission_json_schema",
    "plan_arm_move",
    "plan_auger_cycle",
    "plan_mission",
    "prepare_mission",
    "write_mission_schema",
    "write_outputs",
]
