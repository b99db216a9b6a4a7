"""The records of a mission plan, as typed models: the parts of :class:`MissionPlan` that are
data (trips, samples, stops), and the whole ``plan.json`` document (:class:`PlanDocument`).

The JSON Schema of ``plan.json`` is generated from these models (:func:`plan_json_schema`) and
published as ``missions/plan.schema.json`` (:func:`write_plan_schema`; a test keeps the file
current and validates the bundled missions' plans against it).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, ClassVar

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    JsonValue,
    SerializerFunctionWrapHandler,
    field_serializer,
    model_serializer,
)

from planner.errors import Violation

__all__ = [
    "ActivityRecord",
    "BindingRecord",
    "DrillRecord",
    "LegErrorRecord",
    "LegRecord",
    "MeritRecord",
    "MoveRecord",
    "PlanDocument",
    "SampleRecord",
    "ScheduleCheckRecord",
    "StopRecord",
    "TripRecord",
    "plan_json_schema",
    "write_plan_schema",
]


def _finite_or_none(value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


MaybeFloat = Annotated[float | None, BeforeValidator(_finite_or_none)]
"""A figure that may not exist (no route found, no obstacle on the site): null in JSON."""


class _Record(BaseModel):
    """A plan record: strict fields; keys in ``_omit_if_none`` are left out of the JSON when
    None (they apply only to some records, e.g. ``drill`` to auger samples)."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)
    _omit_if_none: ClassVar[tuple[str, ...]] = ()

    @model_serializer(mode="wrap")
    def _drop_absent(self, handler: SerializerFunctionWrapHandler) -> dict[str, object]:
        out: dict[str, object] = handler(self)
        for key in self._omit_if_none:
            if out.get(key, 0) is None:
                del out[key]
        return out


class TripRecord(_Record):
    """One trip: leave the base, take the samples, come back, unload."""

    index: int = Field(description="trip number, 0-based")
    start_s: float = Field(description="mission time it leaves the base, s")
    end_s: float = Field(description="mission time it is unloaded and ready again, s")
    sample_ids: list[str] = Field(description="the points served, in visiting order")


class DrillRecord(_Record):
    """The drilling of an auger sample: soil loads, steady speed in the soil and what limits it
    (closed form), and the planned duration of the drill move."""

    torque_Nm: float = Field(description="soil torque on the auger, N·m")
    thrust_N: float = Field(description="thrust the soil needs, N")
    spindle_speed_rad_per_s: float = Field(description="steady spindle speed in the soil, rad/s")
    feed_m_per_s: float = Field(description="vertical feed into the soil, m/s")
    binding: str = Field(description="what limits the speed: `speed` (rated) or `voltage`")
    binding_joint: str = Field(description="the joint whose limit binds")
    spindle_current_A: float = Field(description="spindle motor current in the soil, A")
    max_torque_Nm: float = Field(description="largest soil torque the spindle can drill, N·m")
    duration_s: float | None = Field(description="planned duration of the drill move, s")


class SampleRecord(_Record):
    """One point's sample (auger) or ablation spot."""

    _omit_if_none: ClassVar[tuple[str, ...]] = ("drill",)

    id: str = Field(description="point id")
    trip: int = Field(description="its trip")
    start_s: float = Field(description="mission time the vehicle arrives at its stop, s")
    end_s: float = Field(description="mission time its cycle ends, s")
    depth_m: float = Field(description="sample depth below the ground, m (0 for ablation)")
    verified: bool = Field(description="its cycle planned and verified by forward simulation")
    tool_slot: int | None = Field(description="auger: the tool and liner slot (0-based)")
    drill: DrillRecord | None = Field(default=None, description="auger: the drilling figures")


class StopRecord(_Record):
    """Where the vehicle stops to serve a point."""

    lon_deg: float = Field(description="WGS84 longitude, deg")
    lat_deg: float = Field(description="WGS84 latitude, deg")
    heading_deg: float = Field(description="heading, deg clockwise from north")
    x_m: float = Field(description="site frame x (east), m")
    y_m: float = Field(description="site frame y (north), m")
    clearance_points_m: MaybeFloat = Field(description="distance to the other points, m")
    clearance_obstacles_m: MaybeFloat = Field(description="distance to obstacles, m")


class LegRecord(_Record):
    """One drive leg."""

    index: int = Field(description="leg number, 0-based")
    trip: int = Field(description="its trip")
    from_: str = Field(
        validation_alias="from",
        serialization_alias="from",
        description="point id it starts at, or `base`",
    )
    to: str = Field(description="point id it ends at, or `base`")
    duration_s: float = Field(description="routed time (the estimate when not routed), s")
    estimate_s: float = Field(description="the scheduler's estimate, s")
    length_m: MaybeFloat = Field(description="driven length, m (null: no route)")
    feasible: bool = Field(description="a route was found")
    verified: bool = Field(description="and it passed the tracking simulation")
    reason: str = Field(description="why it failed (empty when fine)")
    search_stopped_by: str | None = Field(
        description="what ended the route search; `time_budget` means the leg may differ from "
        "run to run (unset planning.route_time_budget_s to make it repeatable)"
    )
    trajectory: str = Field(description="its CSV, relative to plan.json")


class BindingRecord(_Record):
    """The limit that binds over the largest share of an arm move."""

    constraint: str = Field(description="`voltage`, `current` or `speed`")
    joint: str = Field(description="the joint")
    time_s: float = Field(description="first time it is active, s (from the move's start)")
    until_s: float = Field(description="last time it is active, s")
    share: float = Field(description="share of the move it is the tightest limit, 0..1")


class MoveRecord(_Record):
    """One distinct arm move (reused moves are listed once, by key)."""

    _omit_if_none: ClassVar[tuple[str, ...]] = ("contact",)

    kind: str = Field(description="activity kind")
    label: str = Field(description="what it does")
    duration_s: float = Field(description="duration, s")
    verified: bool = Field(description="verified by forward simulation")
    max_voltage_V: list[MaybeFloat] = Field(description="per joint, largest |V|, V")
    max_current_A: list[MaybeFloat] = Field(description="per joint, largest |i|, A")
    binding: BindingRecord | None = Field(description="the binding limit (null: no motion)")
    trajectory: str = Field(description="its CSV, relative to plan.json")
    contact: dict[str, JsonValue] | None = Field(
        default=None, description="ablation: the contact figures (forces N, lengths m)"
    )


class ActivityRecord(_Record):
    """One thing the vehicle or its arm does; activities are back to back."""

    _omit_if_none: ClassVar[tuple[str, ...]] = ("trajectory", "detail")

    kind: str = Field(description="activity kind")
    start_s: float = Field(description="mission time it starts, s")
    end_s: float = Field(description="mission time it ends, s")
    trip: int = Field(description="its trip")
    sample_id: str | None = Field(description="the point it serves (null: none)")
    verified: bool = Field(description="checked by forward simulation (fixed times: true)")
    label: str = Field(description="what it does")
    trajectory: str | None = Field(default=None, description="its CSV, relative to plan.json")
    detail: dict[str, JsonValue] | None = Field(
        default=None, description="extra figures (route length, binding limit, contact ...)"
    )


class LegErrorRecord(_Record):
    """Relative error |routed / estimated − 1| of the scheduler's leg estimates."""

    median: float = Field(description="median over the legs")
    max: float = Field(description="largest over the legs")


class ScheduleCheckRecord(_Record):
    """How far the schedule's estimated travel was from its routed, verified legs (the
    schedule is re-optimised on routed times: :mod:`planner.mission.rounds`)."""

    first_estimated_cost_s: float = Field(
        description="what the first schedule minimised: travel + per-trip service on estimated "
        "times, s"
    )
    rounds: int = Field(description="rounds of routing and re-scheduling on routed times")
    estimated_cost_s: float = Field(
        description="what the final schedule minimised (routed times of the legs routed so "
        "far, scaled estimates of the others), s"
    )
    estimated_legs_cost_s: float = Field(
        description="the estimates of the final schedule's legs + the same service, s"
    )
    verified_cost_s: float = Field(
        description="the final schedule's legs as routed and simulated + the same service, s"
    )
    gap_s: float = Field(description="verified_cost_s − estimated_cost_s, s")
    gap_fraction: float = Field(description="gap_s / estimated_cost_s (0 when that is 0)")
    leg_error: LegErrorRecord = Field(description="error of the leg estimates, over the legs")


class MeritRecord(_Record):
    """Figures of merit of the plan: samples per hour and where the time goes
    (:func:`planner.mission.merit.figures_of_merit_of`)."""

    samples: int = Field(description="samples taken (ablation: spots)")
    duration_s: float = Field(description="mission time, s")
    samples_per_hour: float = Field(
        description="samples / mission time, 1/h (0 when nothing is planned)"
    )
    time_by_kind_s: dict[str, float] = Field(
        description="total time of each activity kind, s (every kind, zeros included)"
    )
    share_by_kind: dict[str, float] = Field(
        description="share of the mission time of each activity kind, 0..1"
    )


class PlanDocument(_Record):
    """plan.json: the verdict of a mission plan, its figures of merit, trips, samples, legs,
    stops, activities, distinct arm moves and violations."""

    # left out when absent: plans that stopped before routing (schedule_check), and plans
    # written before the field existed
    _omit_if_none: ClassVar[tuple[str, ...]] = ("schedule_check", "figures_of_merit")

    mission: str = Field(description="mission name")
    mode: str = Field(description="`onboard_auger` or `trailer_ablation`")
    feasible: bool = Field(description="every leg routed and every cycle planned")
    verified: bool = Field(description="feasible, and every route and move simulated within limits")
    total_duration_s: float = Field(description="end of the last activity, s")
    binding_constraint: str | None = Field(
        description="infeasible: the constraint that failed first; feasible: the limit binding "
        "over the largest share of the motion time (`arm:<limit>`, `drive:<limit>`)"
    )
    binding_where: str = Field(description="where it binds, and its share of the mission time")
    schedule_method: str | None = Field(description="`exact`, `heuristic` or `brute_force`")
    estimated_cost_s: MaybeFloat = Field(description="the schedule's estimated cost, s")
    schedule_check: ScheduleCheckRecord | None = Field(
        default=None,
        description="the schedule's estimate against its routed legs (absent: planning stopped "
        "before routing)",
    )
    figures_of_merit: MeritRecord | None = Field(
        default=None,
        description="samples per hour and the time by activity kind (every plan has them; "
        "absent only in plan.json files written before they existed)",
    )
    trips: list[TripRecord] = Field(description="the trips, in order")
    samples: list[SampleRecord] = Field(description="the samples, in mission time order")
    legs: list[LegRecord] = Field(description="the drive legs, in order")
    stops: dict[str, StopRecord] = Field(description="the vehicle stop of each point, by id")
    activities: list[ActivityRecord] = Field(description="the timeline")
    moves: dict[str, MoveRecord] = Field(description="the distinct arm moves, by key")
    violations: list[Violation] = Field(description="everything that failed")
    stage_time_s: dict[str, float] = Field(
        description="wall (and `<stage>_cpu` CPU) time of each planning stage, s"
    )
    cache: dict[str, int] = Field(description="arm-move cache hits and misses, estimator calls")

    @field_serializer("violations")
    def _violations(self, value: list[Violation]) -> list[dict[str, str | float]]:
        return [v.to_json() for v in value]

    def to_json(self) -> dict[str, JsonValue]:
        """The JSON document (keys as in plan.json)."""
        out: dict[str, JsonValue] = self.model_dump(mode="python", by_alias=True)
        return out


def plan_json_schema() -> dict[str, JsonValue]:
    """The JSON Schema of plan.json (draft 2020-12)."""
    schema: dict[str, JsonValue] = PlanDocument.model_json_schema(by_alias=True)
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "planner plan.json"
    return schema


def write_plan_schema(path: Path) -> Path:
    """Write :func:`plan_json_schema` to ``path`` (the repository keeps it in
    ``missions/plan.schema.json``)."""
    path.write_text(json.dumps(plan_json_schema(), indent=2) + "\n", encoding="utf-8")
    return path
