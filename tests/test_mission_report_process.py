"""``write_outputs(forked=True)`` (what ``planner plan`` does): the report and the trajectory
files written in forked processes are those this process writes, and what a failed process
did not write, this process writes."""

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


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*.*"))}


def test_forked_outputs_are_the_same_files(plan: MissionPlan, tmp_path: Path) -> None:
    write_outputs(plan, tmp_path / "o", forked=True)
    write_outputs(plan, tmp_path / "here")
    assert (tmp_path / "o" / "report.html").read_text(encoding="utf-8") == render_report(plan)
    forked, here = _files(tmp_path / "o"), _files(tmp_path / "here")
    forked.pop(".planner-output.json")
    here.pop(".planner-output.json")
    assert forked == here and any(k.startswith("trajectories/") for k in forked)


def test_failed_report_process_falls_back(
    plan: MissionPlan, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(*_args: Any) -> None:
        raise RuntimeError("report process failed")

    monkeypatch.setattr(outputs, "_child", broken)
    write_outputs(plan, tmp_path / "o", forked=True)
    assert (tmp_path / "o" / "report.html").read_text(encoding="utf-8") == render_report(plan)
    assert len(list((tmp_path / "o" / "trajectories").iterdir())) > 0
