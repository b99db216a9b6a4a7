"""``write_outputs(report_process=True)`` (what ``planner plan`` does): the report rendered in
a forked process is the page this process renders, and a report process that fails leaves the
report to this process."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from doubles import route_straight

import planner.mission.outputs as outputs
from planner.machines import repo_root
from planner.mission import MissionPlan, load_mission, plan_mission, write_outputs
from planner.mission.report import render_report

MISSION = repo_root() / "missions" / "auger_3x3.yaml"


@pytest.fixture(scope="module")
def plan() -> MissionPlan:
    m = load_mission(MISSION)
    m = m.model_copy(
        update={
            "points": m.points[:2],
            "planning": m.planning.model_copy(update={"verify": False}),
        }
    )
    return plan_mission(m, router=route_straight, workers=1)


def test_forked_report_is_the_same_page(plan: MissionPlan, tmp_path: Path) -> None:
    write_outputs(plan, tmp_path / "o", report_process=True)
    assert (tmp_path / "o" / "report.html").read_text(encoding="utf-8") == render_report(plan)
    assert (tmp_path / "o" / "plan.json").is_file()


def test_failed_report_process_falls_back(
    plan: MissionPlan, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(*_args: Any) -> None:
        raise RuntimeError("report process failed")

    monkeypatch.setattr(outputs, "_report_child", broken)
    write_outputs(plan, tmp_path / "o", report_process=True)
    assert (tmp_path / "o" / "report.html").read_text(encoding="utf-8") == render_report(plan)
