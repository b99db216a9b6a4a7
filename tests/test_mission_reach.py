"""Infeasible points: the headline names the real cause (a point beyond the radio range), the
reachable points are still planned and the others listed, exit 1, and never "nan"."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import yaml
from typer.testing import CliRunner

from planner.cli.main import app
from planner.data import example_mission, missions_dir
from planner.mission import load_mission, plan_mission, prepare_mission
from planner.mission.reach import comms_unreachable
from planner.routing.site import load_site

RUNNER = CliRunner()
SITE = missions_dir() / "sites" / "hanford_200w.geojson"


def _mission(tmp_path: Path, ids: list[str], range_m: float | None, kind: str = "radio") -> Path:
    data: dict[str, Any] = yaml.safe_load(example_mission("auger_3x3").read_text())
    data["site"] = {"map": str(SITE)}
    data["points"] = [p for p in data["points"] if p["id"] in ids]
    data["comms"] = {"kind": kind, **({"range_m": range_m} if range_m is not None else {})}
    data["planning"] = {"route_max_iterations": 200, "verify": False}
    p = tmp_path / "m.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return p


def _distance_from_station_m(point_id: str) -> float:
    """Independent of the planner's code path: the site frame and the station only."""
    site = load_site(SITE)
    data = yaml.safe_load(example_mission("auger_3x3").read_text())
    pt = next(p for p in data["points"] if p["id"] == point_id)
    x, y = site.frame.to_local(pt["lon_deg"], pt["lat_deg"])
    assert site.station_xy_m is not None
    sx, sy = site.station_xy_m
    return math.hypot(float(x) - sx, float(y) - sy)


def test_check_names_the_point_beyond_the_radio_range(tmp_path: Path) -> None:
    p = _mission(tmp_path, ["A1", "A2", "B1"], 150.0)
    res = RUNNER.invoke(app, ["check", str(p)])
    assert res.exit_code == 1, res.output
    d = _distance_from_station_m("B1")
    assert d > 150.0
    assert f"B1 is {d:.0f} m from the base, beyond the 150 m radio range" in res.stderr
    assert "A1" not in res.stderr and "A2" not in res.stderr


def test_plan_plans_the_reachable_points_and_names_the_cause(tmp_path: Path) -> None:
    p = _mission(tmp_path, ["A1", "A2", "B1"], 150.0)
    out = tmp_path / "out"
    res = RUNNER.invoke(app, ["plan", str(p), "--out", str(out), "--workers", "1"])
    assert res.exit_code == 1, res.output
    headline = res.stdout.splitlines()[0]
    assert "NOT feasible" in headline and "B1 is" in headline and "150 m radio range" in headline
    assert "lower safety margins" not in res.stdout
    assert "nan" not in res.stdout.lower()
    plan = json.loads((out / "plan.json").read_text())
    assert plan["feasible"] is False
    assert sorted(s["id"] for s in plan["samples"]) == ["A1", "A2"]  # still planned
    assert plan["total_duration_s"] > 0 and len(plan["trips"]) >= 1
    v = plan["violations"][0]
    assert v["constraint"] == "comms_range" and v["where"] == "point B1"
    assert plan["binding_constraint"] == "comms_range"


def test_tether_length_named_too(tmp_path: Path) -> None:
    p = _mission(tmp_path, ["A1", "C1"], 150.0, kind="tether")
    prep = prepare_mission(load_mission(p))
    far = comms_unreachable(prep)
    assert [u.point_id for u in far] == ["C1"]
    assert "beyond the 150 m tether length" in far[0].message


def test_no_point_reachable_is_infeasible_with_every_point_listed(tmp_path: Path) -> None:
    p = _mission(tmp_path, ["B1", "C1"], 120.0)
    plan = plan_mission(load_mission(p), workers=1)
    assert not plan.feasible
    assert sorted(v.where for v in plan.violations) == ["point B1", "point C1"]
    assert all(v.constraint == "comms_range" for v in plan.violations)
    assert math.isfinite(plan.stage_time_s["total"])


def test_within_range_nothing_is_reported(tmp_path: Path) -> None:
    p = _mission(tmp_path, ["A1", "B1"], None)  # the vehicle's 1 mile radio
    assert comms_unreachable(prepare_mission(load_mission(p))) == []
