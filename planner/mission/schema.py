"""The mission file: what a field engineer writes to ask for a plan (YAML, validated here).

Every field carries its unit in its name (``depth_m``, ``unload_s``, ``heading_deg``) and a
description; :func:`mission_json_schema` publishes the JSON Schema built from these models to
``missions/mission.schema.json`` (``write_mission_schema``), and a test keeps that file current.

Paths (``site.map``, ``site.terrain``, ``points.file``, ``machines.*``) are relative to the mission
file. ``points`` may name a GIS file instead of listing the points (:class:`PointsFile`): the
loader reads it through :func:`planner.gis.points_from_spec` before validation, so
:class:`Mission` itself always holds the points inline. Values
the seed does not give are defaults marked "assumed" in their description; override any of them
in the mission file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, JsonValue, field_validator, model_validator

__all__ = [
    "SOIL_PRESETS",
    "AugerSpec",
    "BasePose",
    "CommsSpec",
    "ExplicitSoil",
    "Machines",
    "Mission",
    "MountSpec",
    "PlanningSpec",
    "PointsFile",
    "SafetySpec",
    "SamplePoint",
    "ServiceTimes",
    "SiteSpec",
    "TerrainFile",
    "VerticalUnit",
    "mission_json_schema",
    "write_mission_schema",
]

# Seed 8.1: "for dry normal soil the torque required was about 15 lb-in (1.7 N-m) ... about
# 45 lb-in (5.1 N-m) for dry normal soil with rocks. The thrust force of about 10 lbs".
SOIL_PRESETS: dict[str, tuple[float, float]] = {
    "dry_normal": (1.7, 44.5),
    "rocky": (5.1, 44.5),
}
"""Soil name -> (auger torque N·m, thrust N), seed 8.1."""


class _Strict(BaseModel):
    # allow_inf_nan=False: every number of a mission is finite; .inf / .nan in any field is
    # refused naming that field (NaN would otherwise pass every bound check, inf many)
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ExplicitSoil(_Strict):
    """Soil given by the loads it puts on the auger, measured or estimated by the user."""

    torque_Nm: float = Field(
        gt=0.0, description="torque the auger needs to turn in this soil, N·m (seed 8.1: 1.7–5.1)"
    )
    thrust_N: float = Field(
        ge=0.0, description="downward force the auger needs to penetrate, N (seed 8.1: ~44.5)"
    )


SoilSpec = Annotated[
    Literal["dry_normal", "rocky"] | ExplicitSoil,
    Field(
        description="soil at the point: the seed's presets `dry_normal` (1.7 N·m, 44.5 N) or "
        "`rocky` (5.1 N·m, 44.5 N), or explicit `{torque_Nm, thrust_N}`"
    ),
]


class SamplePoint(_Strict):
    """One sampling point (auger mode: one soil sample; ablation mode: one ablation spot)."""

    id: str = Field(
        pattern=r"^[A-Za-z0-9_.-]+$",
        max_length=64,
        description="unique name of the point (letters, digits, `_ . -`), used in plan.json",
    )
    lon_deg: float = Field(ge=-180.0, le=180.0, description="longitude, WGS84 degrees")
    lat_deg: float = Field(ge=-90.0, le=90.0, description="latitude, WGS84 degrees")
    depth_m: float = Field(
        default=0.10,
        gt=0.0,
        le=1.0,
        description="auger mode: sampling depth below the ground, m; the auger arm reaches 0.140 m "
        "(seed 8.1), checked against the arm and its mounting. Ignored in ablation mode",
    )
    soil: SoilSpec = "dry_normal"
    stop_heading_deg: float | None = Field(
        default=None,
        ge=0.0,
        lt=360.0,
        description="force the vehicle heading at this point's stop, degrees clockwise from north;"
        " null: the planner chooses it",
    )

    def soil_loads(self) -> tuple[float, float]:
        """(torque N·m, thrust N) at this point."""
        if isinstance(self.soil, ExplicitSoil):
            return self.soil.torque_Nm, self.soil.thrust_N
        return SOIL_PRESETS[self.soil]


class PointsFile(_Strict):
    """Sample points read from a GIS file (``points: {file: samples.geojson}``): GeoJSON Point
    features, CSV lon/lat columns, or a GeoPackage / shapefile layer (see missions/README.md).

    The file's features carry ``id`` and optionally ``depth_m``, ``soil``
    (``soil_torque_Nm``/``soil_thrust_N``) and ``stop_heading_deg``; the values given here are
    defaults for features without them. The points are then checked exactly as inline ones.
    """

    file: str = Field(
        description="`.geojson`/`.json` (Point features), `.csv` (columns id, lon_deg, lat_deg, "
        "depth_m?, soil?), or `.gpkg`/`.shp`/any OGR format; relative to the mission file"
    )
    layer: str | None = Field(
        default=None, description="layer of a multi-layer file (GeoPackage); null: the first"
    )
    depth_m: float | None = Field(
        default=None,
        gt=0.0,
        le=1.0,
        description="depth of the points whose feature gives none, m; null: 0.10 m",
    )
    soil: SoilSpec | None = Field(
        default=None, description="soil of the points whose feature gives none; null: dry_normal"
    )
    stop_heading_deg: float | None = Field(
        default=None,
        ge=0.0,
        lt=360.0,
        description="vehicle heading at the stop of points whose feature gives none, degrees "
        "clockwise from north; null: the planner chooses",
    )


class BasePose(_Strict):
    """Where the vehicle starts and ends each trip: the protected area by the truck."""

    lon_deg: float = Field(ge=-180.0, le=180.0, description="longitude, WGS84 degrees")
    lat_deg: float = Field(ge=-90.0, le=90.0, description="latitude, WGS84 degrees")
    heading_deg: float = Field(
        default=0.0, ge=0.0, lt=360.0, description="heading, degrees clockwise from north"
    )


VerticalUnit = Literal["m", "cm", "mm", "ft", "us_ft"]
"""Units of DEM heights (``planner.routing.terrain.VERTICAL_UNITS``; ft: international foot,
us_ft: US survey foot)."""


class TerrainFile(_Strict):
    """An elevation raster with a declared vertical unit (``terrain: {file, vertical_unit}``)."""

    file: str = Field(
        description="elevation raster (GeoTIFF or ESRI ASCII grid with .prj), relative to the "
        "mission file"
    )
    vertical_unit: VerticalUnit | None = Field(
        default=None,
        description="unit of the heights: `m`, `cm`, `mm`, `ft` (0.3048 m) or `us_ft` (US survey "
        "foot, 1200/3937 m); null: the unit the file declares, else metres",
    )


class SiteSpec(_Strict):
    """The site map and terrain (paths relative to the mission file)."""

    map: str = Field(
        description="GeoJSON site map (RFC 7946, lon/lat): polygons with properties.kind "
        "`boundary`, `obstacle` or `hazard` (see the routing docs)"
    )
    terrain: str | TerrainFile | None = Field(
        default=None,
        description="elevation raster (GeoTIFF or ESRI ASCII grid with .prj), or `{file, "
        "vertical_unit}` to declare the unit of its heights; null: level ground",
    )

    @property
    def terrain_file(self) -> str | None:
        """The DEM's path (None: level ground)."""
        return self.terrain.file if isinstance(self.terrain, TerrainFile) else self.terrain

    @property
    def terrain_vertical_unit(self) -> str | None:
        """The declared vertical unit of the DEM (None: the file's own, else metres)."""
        return self.terrain.vertical_unit if isinstance(self.terrain, TerrainFile) else None


class Machines(_Strict):
    """Machine descriptions: bundled names or paths to model files, with overrides."""

    vehicle: str = Field(default="guide_vehicle", description="vehicle model (name or path)")
    arm: str | None = Field(
        default=None,
        description="arm model (name or path); null: `auger_arm` in onboard_auger mode, "
        "`trailer_arm` in trailer_ablation mode",
    )
    vehicle_overrides: dict[str, object] = Field(
        default_factory=dict,
        description="dotted-path overrides of the vehicle model, e.g. "
        "`{limits.max_speed_m_per_s: 2.0}` (numbers SI; see `planner model`)",
    )
    vehicle_payload_kg: float = Field(
        default=50.0,
        ge=0.0,
        description="load the vehicle carries besides itself, kg (assumed: the auger arm, "
        "fixture, tools and electronics, ~50 kg); sets the power-limited speed on grades",
    )
    arm_overrides: dict[str, object] = Field(
        default_factory=dict,
        description="dotted-path overrides of the arm model, e.g. "
        "`{joints.spindle.motor.V_max_V: 48}`",
    )


class CommsSpec(_Strict):
    """The link from the operator's station at the base to the vehicle."""

    kind: Literal["radio", "tether"] = Field(
        default="radio", description="`radio` (1.6 km, seed ch. 1) or `tether` (30.5 m umbilical)"
    )
    range_m: float | None = Field(
        default=None,
        gt=0.0,
        description="radio range or tether length from the base, m; null: the vehicle model's "
        "comms value for that kind",
    )


class ServiceTimes(_Strict):
    """Times of the work that is not motion planned here (all assumed: the seed gives none)."""

    unload_s: float = Field(
        default=120.0, ge=0.0, description="unload the liners with samples at the base, s"
    )
    tool_liner_change_s: float = Field(
        default=180.0,
        ge=0.0,
        description="fit three clean tools and empty liners in the fixture at the base, s",
    )
    ablation_dwell_s: float = Field(
        default=30.0, ge=0.0, description="ablation mode: laser dwell per spot in contact, s"
    )
    settle_s: float = Field(
        default=2.0,
        ge=0.0,
        description="wait after the vehicle stops before the arm moves (parking brake, sway), s",
    )


class SafetySpec(_Strict):
    """Safety margins."""

    obstacle_margin_m: float = Field(
        default=0.5, ge=0.0, description="clearance of the vehicle footprint from obstacles, m"
    )
    point_clearance_m: float = Field(
        default=0.3,
        ge=0.0,
        description="clearance of the vehicle (and trailer) footprint from every other sampling "
        "point at a stop, so the wheels never drive over a point to be sampled, m",
    )
    ground_clearance_m: float = Field(
        default=0.02,
        ge=0.0,
        description="height of the auger tip above the ground before drilling and when moving, m",
    )
    max_contact_force_N: float = Field(
        default=60.0,
        gt=0.0,
        description="ablation mode: bound on the cell's contact force on the ground, N",
    )
    contact_force_N: float = Field(
        default=30.0,
        gt=0.0,
        description="ablation mode: contact force aimed for during the dwell, N",
    )

    @model_validator(mode="after")
    def _check(self) -> SafetySpec:
        if self.contact_force_N > self.max_contact_force_N:
            raise ValueError(
                f"contact_force_N ({self.contact_force_N}) exceeds max_contact_force_N "
                f"({self.max_contact_force_N})"
            )
        return self


class AugerSpec(_Strict):
    """The auger sampling tool and the fixture on the vehicle (seed 8.2.2; values assumed)."""

    pitch_m_per_rev: float = Field(
        default=0.005,
        gt=0.0,
        le=0.05,
        description="feed of the auger per spindle turn while drilling, m/rev (assumed: 5 mm, a "
        "1 in wood bit's lead screw in soil); the drill move descends pitch/(2π) m per rad",
    )
    thread_pitch_m_per_rev: float = Field(
        default=0.002,
        gt=0.0,
        le=0.01,
        description="pitch of the screw-type arm end that threads into the tool's nut, m/rev "
        "(assumed: M16 × 2)",
    )
    thread_turns: float = Field(
        default=4.0, gt=0.0, le=20.0, description="turns to thread a tool on (assumed), rev"
    )
    tool_slots_m: list[float] = Field(
        default=[0.0, 0.07, 0.14],
        min_length=1,
        max_length=6,
        description="joint-1 (horizontal) positions of the tools in the fixture, m (assumed: "
        "three tools 70 mm apart; seed 8.2.1: the horizontal stroke spans the three tools)",
    )
    drill_position_m: float = Field(
        default=0.36,
        description="joint-1 position at which the arm drills, m (assumed: 30 mm short of the "
        "370 mm stroke, beyond the vehicle's rear bumper)",
    )
    engage_vertical_m: float = Field(
        default=0.27,
        description="joint-2 position at which the arm end meets a tool's nut in the fixture, m "
        "(assumed); threading on goes down from here by thread_turns × thread_pitch",
    )
    travel_vertical_m: float = Field(
        default=0.33,
        description="joint-2 position for moves across the fixture (top of the stroke), m",
    )
    sample_mass_kg: float = Field(
        default=0.3,
        ge=0.0,
        description="mass of soil held in the tube after drilling, a payload at the tool, kg "
        "(assumed)",
    )


class MountSpec(_Strict):
    """Where the arm's base frame {0} sits on its carrier (all assumed; see config/).

    Carrier frame: origin at the vehicle's rear-axle midpoint on the ground (the trailer's axle
    midpoint in ablation mode), x forward, y left, z up.
    """

    origin_m: list[float] = Field(
        default=[-0.05, -0.15, 0.41],
        min_length=3,
        max_length=3,
        description="origin of arm frame {0} in the carrier frame [x, y, z], m (assumed for the "
        "auger arm: at the rear, 0.41 m up, so that the lowest tool tip is 140 mm below level "
        "ground, seed 8.1)",
    )
    axis_yaw_deg: float = Field(
        default=180.0,
        description="auger arm: direction of the horizontal joint axis z0 in the carrier frame, "
        "degrees anticlockwise from carrier x (180: towards the rear); trailer arm: yaw of x0",
    )
    work_reach_m: float = Field(
        default=0.9,
        gt=0.0,
        description="trailer arm: distance of a spot from the column along x0 at the stop, m "
        "(assumed: mid reach); the auger arm uses auger.drill_position_m",
    )


class PlanningSpec(_Strict):
    """How hard the planner works."""

    route_time_budget_s: float | None = Field(
        default=None,
        gt=0.0,
        le=3600.0,
        description="wall-clock cap of the route search per drive leg, s; null (the default): "
        "none, the iteration cap alone stops the search, so the plan never depends on the "
        "machine's load. A leg stopped by a cap you set says so (plan.json: "
        "legs[].search_stopped_by = time_budget)",
    )
    route_max_iterations: int = Field(
        default=600,
        ge=1,
        description="RRT* iteration cap per leg, for the legs the site roadmap does not join and "
        "for the retries (each with another seed); a search that stops on it is deterministic",
    )
    seed: int = Field(default=0, ge=0, description="seed of every random generator")
    exact_max_points: int = Field(
        default=10,
        ge=1,
        le=12,
        description="schedule exactly (DP over trips) up to this many points; above it, savings "
        "+ local search",
    )
    trajectory_method: Literal["toppra", "ocp"] = Field(
        default="toppra", description="time-optimal parametrisation of every arm move"
    )
    verify: bool = Field(
        default=True, description="verify every arm move and drive leg by forward simulation"
    )
    headroom: float = Field(
        default=0.1,
        ge=0.0,
        lt=0.5,
        description="fraction of every motor's V_max and peak current kept free for the feedback "
        "controller when planning arm moves (assumed: 10 %; with none the simulated execution "
        "overshoots the peak current by a few %)",
    )
    heading_candidates: int = Field(
        default=12, ge=1, le=72, description="vehicle headings tried for each stop"
    )


class Mission(_Strict):
    """A sampling mission: site, base, machines, mode, points, service times, margins."""

    name: str = Field(min_length=1, description="name of the mission")
    description: str = Field(default="", description="free text")
    mode: Literal["onboard_auger", "trailer_ablation"] = Field(
        description="`onboard_auger`: the vehicle carries the auger arm and three tools (≤ 3 "
        "samples a trip); `trailer_ablation`: the vehicle tows the ablation trailer, forward only"
    )
    site: SiteSpec
    base: BasePose
    machines: Machines = Field(default_factory=Machines)
    comms: CommsSpec = Field(default_factory=CommsSpec)
    points: list[SamplePoint] = Field(
        min_length=1,
        description="sampling points, inline; or `{file: samples.geojson | samples.csv | "
        "samples.gpkg, layer?, depth_m?, soil?}` to read them from a GIS file (PointsFile)",
    )
    service: ServiceTimes = Field(default_factory=ServiceTimes)
    safety: SafetySpec = Field(default_factory=SafetySpec)
    auger: AugerSpec = Field(default_factory=AugerSpec)
    mount: MountSpec | None = Field(
        default=None,
        description="arm mounting on its carrier; null: config/arm_mounts.yaml for the arm",
    )
    planning: PlanningSpec = Field(default_factory=PlanningSpec)

    @field_validator("points")
    @classmethod
    def _unique_ids(cls, points: list[SamplePoint]) -> list[SamplePoint]:
        ids = [p.id for p in points]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise ValueError(f"point ids must be unique; repeated: {dup}")
        return points

    @property
    def samples_per_trip(self) -> int | None:
        """Capacity of a trip: the number of tools (auger mode); None: unlimited (ablation)."""
        return len(self.auger.tool_slots_m) if self.mode == "onboard_auger" else None


class _MissionFile(Mission):
    """A sampling mission: site, base, machines, mode, points, service times, margins."""

    # the file as written: points inline or from a GIS file (the loader reads the file)
    model_config = ConfigDict(title="Mission")
    points: Annotated[list[SamplePoint], Field(min_length=1)] | PointsFile = Field(  # type: ignore[assignment]
        description="sampling points, inline; or `{file: samples.geojson | samples.csv | "
        "samples.gpkg, layer?, depth_m?, soil?}` to read them from a GIS file (PointsFile)",
    )


def mission_json_schema() -> dict[str, JsonValue]:
    """The JSON Schema of the mission file (draft 2020-12), from the pydantic models: the file
    as written (``points`` inline or a :class:`PointsFile`)."""
    schema: dict[str, JsonValue] = _MissionFile.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["$id"] = "https://example.invalid/planner/mission.schema.json"
    return schema


def write_mission_schema(path: Path) -> Path:
    """Write the JSON Schema to ``path`` (``missions/mission.schema.json`` in the repo)."""
    path.write_text(json.dumps(mission_json_schema(), indent=2) + "\n", encoding="utf-8")
    return path
