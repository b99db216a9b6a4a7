"""``write_outputs(forked=True)`` (what ``planner plan`` does): the report and the trajectory
files written in forked processes are those this process writes, and what a failed process
did not write, this process writes."""

from __future__ import annotations

import os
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


def test_report_drawn_in_two_processes_is_the_same_page(plan: MissionPlan, tmp_path: Path) -> None:
    from planner.mission.report import write_report

    write_report(plan, tmp_path / "split.html", forked=True)
    assert (tmp_path / "split.html").read_text(encoding="utf-8") == render_report(plan)


def test_report_drawn_here_when_the_forked_half_fails(
    plan: MissionPlan, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import planner.mission.report as report

    real = report._map_figure
    parent = os.getpid()

    def fails_in_the_child(p: MissionPlan) -> str:
        if os.getpid() != parent:
            raise RuntimeError("the forked half failed")
        return real(p)

    monkeypatch.setattr(report, "_map_figure", fails_in_the_child)
    report.write_report(plan, tmp_path / "split.html", forked=True)
    monkeypatch.undo()
    assert (tmp_path / "split.html").read_text(encoding="utf-8") == render_report(plan)


def test_the_early_report_writer_writes_the_same_report(plan: MissionPlan, tmp_path: Path) -> None:
    from planner.mission.report_writer import ReportWriter

    writer = ReportWriter.start()
    assert writer is not None
    write_outputs(plan, tmp_path / "o", forked=True, report_writer=writer)
    writer.stop()
    assert writer.proc.exitcode == 0  # it wrote the report (else this process would have)
    assert (tmp_path / "o" / "report.html").read_text(encoding="utf-8") == render_report(plan)


def test_an_unused_report_writer_ends_when_stopped() -> None:
    from planner.mission.report_writer import ReportWriter

    writer = ReportWriter.start()
    assert writer is not None and writer.proc.is_alive()
    writer.stop()
    assert not writer.proc.is_alive()


def test_the_report_of_the_writers_view_is_the_same_page(tmp_path: Path) -> None:
    """The view sent to the writer leaves out the simulated moves' 1 kHz samples; the report
    never reads them (the bundled mission, fully verified and routed)."""
    import pickle

    from planner.mission.report_writer import report_view

    full = plan_mission(load_mission(MISSION), workers=1)
    view = report_view(full)
    assert any(mv.simulation is not None for mv in full.moves.values())
    assert len(pickle.dumps(view)) < 0.5 * len(pickle.dumps(full))
    assert render_report(view) == render_report(full)
