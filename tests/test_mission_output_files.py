"""What ``write_outputs`` puts in a plan folder besides plan.json (issue 14): ``plan.geojson``,
one ROS 2 JointTrajectory YAML per distinct arm move, leg CSVs with one column set from t = 0;
the figures of merit in plan.json, the headline, the report and the study table; and
``plan_mission``'s progress with counts.

Planned with verification off and the straight-line stand-in router (the files, not the
planning, are under test; real routes' CSVs are checked in tests/test_plan_geojson.py).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pandas as pd
import pyogrio
import pyogrio.raw
import pytest
import yaml
from doubles import route_straight

from planner.batch.cases import CaseOutcome
from planner.batch.loading import load_study
from planner.batch.runner import outcome_of
from planner.batch.store import OUTCOME_COLUMNS
from planner.batch.summary import write_summary
from planner.cli.mission_cmd import _summary, summary_json
from planner.cli.progress import StageProgress
from planner.machines import repo_root
from planner.mission import KINDS, MissionPlan, load_mission, plan_mission, write_outputs
from planner.mission.legs import LegPlan
from planner.mission.outputs import ROS_STRIDE
from planner.mission.report import render_report
from planner.mission.results import plan_json_schema
from planner.routing.route import LEG_CSV_COLUMNS

MISSION = repo_root() / "missions" / "auger_3x3.yaml"


def _mission(n_points: int = 4) -> Any:
    m = load_mission(MISSION)
    return m.model_copy(
        update={
            "points": m.points[:n_points],
            "planning": m.planning.model_copy(update={"verify": False}),
        }
    )


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> tuple[MissionPlan, Path, list[Any]]:
    calls: list[Any] = []

    def progress(stage: str, done: int | None = None, total: int | None = None) -> None:
        calls.append((stage, done, total))

    plan = plan_mission(_mission(), router=route_straight, workers=1, progress=progress)
    out = tmp_path_factory.mktemp("plan") / "out"
    write_outputs(plan, out, report=False)
    return plan, out, calls


def _rows(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
        return list(reader.fieldnames or []), rows


# --------------------------------------------------------------------------- files


def test_plan_geojson_is_written_with_the_plan(
    planned: tuple[MissionPlan, Path, list[Any]],
) -> None:
    plan, out, _ = planned
    meta, _fid, _wkb, fields = pyogrio.raw.read(out / "plan.geojson")
    cols = dict(zip(meta["fields"], fields, strict=True))
    layer = list(cols["layer"])
    assert layer.count("leg") == len([leg for leg in plan.legs if leg.length_m > 0])
    names = [n for n, lay in zip(cols["name"], layer, strict=True) if lay == "sample"]
    assert sorted(names) == sorted(p.id for p in plan.mission.points)


def test_every_move_has_a_ros_joint_trajectory(
    planned: tuple[MissionPlan, Path, list[Any]],
) -> None:
    plan, out, _ = planned
    assert plan.prepared is not None
    names = [j.name for j in plan.prepared.arm.joints]
    assert plan.moves
    for key, mv in plan.moves.items():
        doc = yaml.safe_load((out / "trajectories" / f"move_{key}.ros.yaml").read_text())
        assert doc["joint_names"] == names
        tr = mv.result.trajectory
        pts = doc["points"]
        assert len(pts) == math.ceil(tr.time_s.size / ROS_STRIDE) + (
            (tr.time_s.size - 1) % ROS_STRIDE != 0
        )
        t = np.array(
            [p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in pts]
        )
        assert t[0] == 0.0 and np.all(np.diff(t) > 0)
        assert t[-1] == pytest.approx(float(tr.time_s[-1]), abs=1e-9)
        q = np.array([p["positions"] for p in pts])
        assert np.array_equal(q[0], tr.q[0]) and np.array_equal(q[-1], tr.q[-1])
        assert np.array_equal(np.array([p["velocities"] for p in pts])[-1], tr.qd[-1])
        assert all(len(p["effort"]) == len(names) for p in pts)


def test_leg_csvs_share_one_column_set_from_t0(
    planned: tuple[MissionPlan, Path, list[Any]],
) -> None:
    plan, out, _ = planned
    for leg in plan.legs:
        cols, rows = _rows(out / "trajectories" / f"leg_{leg.index:03d}.csv")
        assert tuple(cols) == LEG_CSV_COLUMNS
        assert float(rows[0]["t_s"]) == 0.0
        assert float(rows[-1]["t_s"]) == pytest.approx(leg.duration_s, abs=1e-3)


def test_a_leg_that_does_not_move_has_the_same_columns(
    planned: tuple[MissionPlan, Path, list[Any]], tmp_path: Path
) -> None:
    plan, _, _ = planned
    first = plan.legs[0]
    pose = first.path_xy_m[0]
    still = LegPlan(0, 0, "base", "base", 0.0, True, True, 0.0, None, np.array([pose, pose]))
    write_outputs(replace(plan, legs=[still]), tmp_path / "o", report=False)
    cols, rows = _rows(tmp_path / "o" / "trajectories" / "leg_000.csv")
    assert tuple(cols) == LEG_CSV_COLUMNS and len(rows) == 2
    assert all(float(r["t_s"]) == 0.0 and float(r["v_m_per_s"]) == 0.0 for r in rows)
    assert float(rows[0]["x_m"]) == pytest.approx(pose[0], abs=1e-3)
    base = plan.mission.base
    assert float(rows[0]["lon_deg"]) == pytest.approx(base.lon_deg, abs=1e-7)
    assert float(rows[0]["heading_deg"]) == pytest.approx(base.heading_deg, abs=1e-3)


# --------------------------------------------------------------------------- figures of merit


def test_figures_of_merit_in_plan_json(planned: tuple[MissionPlan, Path, list[Any]]) -> None:
    plan, out, _ = planned
    doc = json.loads((out / "plan.json").read_text())
    jsonschema.validate(doc, plan_json_schema())
    fom = doc["figures_of_merit"]
    assert fom["samples"] == len(plan.samples) == 4
    assert fom["duration_s"] == pytest.approx(plan.total_duration_s)
    assert fom["samples_per_hour"] == pytest.approx(4 * 3600.0 / plan.total_duration_s)
    assert list(fom["time_by_kind_s"]) == list(KINDS)
    # the activities are back to back: their times add up to the mission time
    assert sum(fom["time_by_kind_s"].values()) == pytest.approx(plan.total_duration_s)
    assert sum(fom["share_by_kind"].values()) == pytest.approx(1.0)
    drive = sum(a.duration_s for a in plan.activities if a.kind == "drive")
    assert fom["time_by_kind_s"]["drive"] == pytest.approx(drive)
    assert plan.samples_per_hour == pytest.approx(fom["samples_per_hour"])


def test_figures_of_merit_in_headline_report_and_json(
    planned: tuple[MissionPlan, Path, list[Any]],
) -> None:
    plan, out, _ = planned
    rate = f"{plan.samples_per_hour:.1f} samples/h"
    headline = _summary(plan, out).splitlines()
    assert headline[1].startswith(rate) and "drive" in headline[1]
    assert "plan.geojson" in headline[-1]
    assert summary_json(plan, out)["figures_of_merit"]["samples_per_hour"] == pytest.approx(
        plan.samples_per_hour
    )
    page = render_report(plan)
    assert "samples per hour" in page and f"{plan.samples_per_hour:.1f}" in page


def test_study_table_gains_samples_per_hour(
    planned: tuple[MissionPlan, Path, list[Any]], tmp_path: Path
) -> None:
    plan, _, _ = planned
    assert "samples_per_hour" in OUTCOME_COLUMNS
    assert outcome_of(plan)["samples_per_hour"] == pytest.approx(plan.samples_per_hour)
    assert outcome_of({"feasible": True, "samples_per_hour": 12.5})["samples_per_hour"] == 12.5
    assert math.isnan(float(outcome_of(CaseOutcome(True, 10.0, "x"))["samples_per_hour"]))
    study_path = tmp_path / "s.yaml"
    study_path.write_text(
        yaml.safe_dump(
            {
                "name": "rates",
                "case_function": "planner.batch.cases:auger_drill_case",
                "axes": [{"path": "case.soil_torque_Nm", "name": "torque", "values": [1.0, 2.0]}],
            }
        )
    )
    study, _ = load_study(study_path)
    table = pd.DataFrame(
        {
            "case_id": ["a", "b", "c"],
            "torque": [1.0, 2.0, 2.0],
            "feasible": pd.array([True, True, False], dtype="boolean"),
            "total_duration_s": [100.0, 200.0, math.nan],
            "binding_constraint": pd.array(["drive:x", "drive:x", "route"], dtype="string"),
            "samples_per_hour": [10.0, 20.0, math.nan],
            "error": pd.array([None, None, None], dtype="string"),
            "compute_time_s": [0.1, 0.1, 0.1],
        }
    )
    page = write_summary(study, table, tmp_path / "summary.html").read_text()
    assert "median samples/h" in page and "<td>15</td>" in page
    # a results table from before the column: the page still renders, one figure fewer
    old = write_summary(study, table.drop(columns="samples_per_hour"), tmp_path / "old.html")
    assert old.read_text().count("<img") == page.count("<img") - 1


# --------------------------------------------------------------------------- progress


def test_progress_counts_legs_and_moves(planned: tuple[MissionPlan, Path, list[Any]]) -> None:
    plan, _, calls = planned
    # the legs are routed in rounds (the schedule is re-optimised on routed times): each round
    # counts its new legs from 0 to all of them; the first round routes every leg of the plan
    routing = [(d, t) for s, d, t in calls if s == "routing" and t is not None]
    assert routing[0] == (0, len(plan.legs))
    rounds: list[list[tuple[int, int]]] = []
    for d, t in routing:
        if d == 0:
            rounds.append([])
        rounds[-1].append((d, t))
    for r in rounds:
        total = r[0][1]
        assert r == [(k, total) for k in range(total + 1)]
    moves = [(d, t) for s, d, t in calls if s == "arm moves" and t is not None]
    assert moves and moves[-1] == (len(plan.moves), len(plan.moves))
    assert [d for d, _ in moves] == list(range(1, len(plan.moves) + 1))
    stages = [s for s, d, _ in calls if d is None]
    assert stages == ["scheduling", "routing", "arm moves"]


def test_a_stage_name_callback_still_works() -> None:
    heard: list[str] = []
    plan_mission(_mission(2), router=route_straight, workers=1, progress=heard.append)
    assert heard == ["scheduling", "routing", "arm moves"]


def test_stage_progress_takes_the_counts() -> None:
    with StageProgress("m", enabled=False) as bar:
        plan_mission(_mission(2), router=route_straight, workers=1, progress=bar)
    assert [s for s, _ in bar.stages] == ["scheduling", "routing", "arm moves"]
