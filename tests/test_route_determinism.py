"""Plans never depend on a wall-clock cap unless the user sets one, and say so when one
stopped a route search."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import yaml
from typer.testing import CliRunner

from planner.cli.main import app
from planner.data import example_mission, missions_dir
from planner.mission.schema import PlanningSpec
from planner.routing.roadmap import Roadmap

RUNNER = CliRunner()
SITE = missions_dir() / "sites" / "hanford_200w.geojson"


def _mission(tmp_path: Path, planning: dict[str, Any]) -> Path:
    data: dict[str, Any] = yaml.safe_load(example_mission("auger_3x3").read_text())
    data["site"] = {"map": str(SITE)}
    data["points"] = [p for p in data["points"] if p["id"] in ("A1", "C1")]
    data["planning"] = {"verify": False, **planning}
    p = tmp_path / "m.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return p


def _plan(tmp_path: Path, mission: Path, name: str) -> tuple[Any, dict[str, Any]]:
    out = tmp_path / name
    res = RUNNER.invoke(app, ["plan", str(mission), "--out", str(out), "--workers", "1"])
    assert res.exit_code in (0, 1), res.output
    return res, json.loads((out / "plan.json").read_text())


def test_no_wall_clock_cap_by_default() -> None:
    assert PlanningSpec().route_time_budget_s is None


def test_default_plan_is_stopped_by_iterations_only_and_repeatable(tmp_path: Path) -> None:
    m = _mission(tmp_path, {"route_max_iterations": 300})
    res1, a = _plan(tmp_path, m, "a")
    _, b = _plan(tmp_path, m, "b")
    stops = {leg["search_stopped_by"] for leg in a["legs"]}
    assert "time_budget" not in stops and stops & {"iterations", "direct", "roadmap"}
    assert "wall-clock cap" not in res1.stdout
    for la, lb in zip(a["legs"], b["legs"], strict=True):
        assert la["duration_s"] == lb["duration_s"] and la["length_m"] == lb["length_m"]
    assert a["total_duration_s"] == b["total_duration_s"]


def test_a_user_cap_that_stops_a_search_is_said(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the cap bounds RRT*, which routes the legs the site's roadmap joins no path for: here
    # every leg, as if the roadmap found none
    monkeypatch.setattr(Roadmap, "query", lambda *_a: None)
    m = _mission(tmp_path, {"route_max_iterations": 1_000_000, "route_time_budget_s": 0.05})
    res, plan = _plan(tmp_path, m, "capped")
    capped = [leg["index"] for leg in plan["legs"] if leg["search_stopped_by"] == "time_budget"]
    assert capped, "no leg needed a search: the test mission does not exercise the cap"
    assert "stopped on the wall-clock cap planning.route_time_budget_s" in res.stdout
    assert f"leg(s) {', '.join(map(str, capped))}" in res.stdout
