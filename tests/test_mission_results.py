"""plan.json: the published schema is current, every plan validates against it, and the typed
records read back what was written."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import jsonschema
import numpy as np
import pytest
import yaml

from planner.data import example_mission
from planner.errors import Violation
from planner.machines import repo_root
from planner.mission import (
    PlanDocument,
    load_mission,
    plan_json_schema,
    plan_mission,
    write_outputs,
)
from planner.mission.results import SampleRecord, StopRecord

GOLDEN = Path(__file__).resolve().parent / "golden"
SCHEMA = repo_root() / "missions" / "plan.schema.json"


def test_published_plan_schema_is_up_to_date() -> None:
    published = json.loads(SCHEMA.read_text(encoding="utf-8"))
    assert published == plan_json_schema(), (
        'run: python -c "from pathlib import Path; from planner.mission import '
        "write_plan_schema; write_plan_schema(Path('missions/plan.schema.json'))\""
    )


@pytest.mark.parametrize("name", ["auger_3x3", "trailer_ablation"])
def test_bundled_plans_validate_and_read_back(name: str) -> None:
    doc = json.loads((GOLDEN / f"{name}.plan.json").read_text(encoding="utf-8"))
    jsonschema.validate(doc, plan_json_schema())
    typed = PlanDocument.model_validate(doc)
    assert typed.to_json() == doc  # the records hold exactly what the file says


def test_schema_rejects_a_wrong_plan() -> None:
    doc = json.loads((GOLDEN / "trailer_ablation.plan.json").read_text(encoding="utf-8"))
    doc["samples"][0]["depth_mm"] = 3.0
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(doc, plan_json_schema())
    del doc["samples"][0]["depth_mm"]
    doc["legs"][0]["feasible"] = "yes"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(doc, plan_json_schema())


def test_optional_keys_are_left_out_and_missing_figures_are_null() -> None:
    s = SampleRecord(
        id="A1", trip=0, start_s=0.0, end_s=1.0, depth_m=0.0, verified=True, tool_slot=None
    )
    assert "drill" not in s.model_dump() and s.model_dump()["tool_slot"] is None
    stop = StopRecord(
        lon_deg=0.0,
        lat_deg=0.0,
        heading_deg=0.0,
        x_m=0.0,
        y_m=0.0,
        clearance_points_m=math.inf,  # no other point
        clearance_obstacles_m=1.0,
    )
    assert stop.clearance_points_m is None


def test_one_violation_type_keeps_the_json_shapes() -> None:
    mission_level = Violation("stop_pose", "point A1", "no stop")
    assert mission_level.to_json() == {
        "constraint": "stop_pose",
        "where": "point A1",
        "message": "no stop",
    }
    arm = Violation("voltage", "joint elbow, t = 0.100 s", "too much", "elbow", 0.1, 26.0, 24.0)
    assert arm.to_json()["joint"] == "elbow" and arm.to_json()["limit"] == 24.0
    from planner.routing import Violation as RoutingViolation
    from planner.trajectory import Violation as TrajectoryViolation

    assert RoutingViolation is Violation and TrajectoryViolation is Violation


@dataclass(frozen=True)
class _NoRoute:
    """A router's answer when no path exists (test double)."""

    feasible: bool = False
    verified: bool = False
    reason: str = "unreachable at goal: cut off"
    violations: tuple[Violation, ...] = (Violation("unreachable", "goal", "cut off"),)
    duration_s: float = math.nan
    length_m: float = math.nan
    x_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    y_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    yaw_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    binding: tuple[str, ...] = ()
    stopped_by: str = "iterations"

    def write_csv(self, path: str | Path) -> Path:
        Path(path).write_text("t_s\n", encoding="utf-8")
        return Path(path)


def test_an_infeasible_plan_validates_and_says_which_leg(tmp_path: Path) -> None:
    data = yaml.safe_load(example_mission("trailer_ablation").read_text(encoding="utf-8"))
    data["site"] = {"map": str(repo_root() / "missions" / "sites" / "hanford_200w.geojson")}
    data["points"] = data["points"][:1]
    data["planning"] = {"verify": False}
    p = tmp_path / "m.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    plan = plan_mission(load_mission(p), router=lambda prep, a, b: _NoRoute(), workers=1)
    assert not plan.feasible and plan.binding_constraint == "route:unreachable"
    assert plan.violations[0].where.startswith("leg 0 (base → ")
    write_outputs(plan, tmp_path / "out", report=False)
    doc = json.loads((tmp_path / "out" / "plan.json").read_text(encoding="utf-8"))
    jsonschema.validate(doc, plan_json_schema())
    assert doc["legs"][0]["length_m"] is None  # no route: no length (NaN is not JSON)
    assert doc["violations"][0] == {
        "constraint": "route:unreachable",
        "where": plan.violations[0].where,
        "message": "unreachable at goal: cut off",
    }
