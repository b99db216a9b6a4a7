"""Arm moves and their 1 kHz CSVs kept on disk by content address
(planner.mission.kept_moves): a later plan loads what an earlier one planned, and the plan and
its files are the same as without them."""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from planner.machines.loader import repo_root
from planner.mission import kept_moves, load_mission, plan_mission
from planner.mission.kept_moves import KeptCsvs, KeptMoves
from planner.mission.outputs import write_outputs
from planner.mission.plan import MissionPlan
from planner.mission.schema import Mission
from planner.trajectory.result import MoveResult

MISSION = repo_root() / "missions" / "auger_3x3.yaml"


@pytest.fixture(scope="module")
def mission_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The bundled auger mission cut to its first two points."""
    data = yaml.safe_load(MISSION.read_text(encoding="utf-8"))
    data["site"] = {"map": str(repo_root() / "missions" / "sites" / "hanford_200w.geojson")}
    data["points"] = data["points"][:2]
    path = tmp_path_factory.mktemp("kept") / "m.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def mission(mission_file: Path) -> Mission:
    return load_mission(mission_file)


def _content(plan: MissionPlan) -> dict[str, object]:
    doc = plan.to_json()
    doc.pop("stage_time_s")  # wall and CPU times: the only part that differs run to run
    return doc


@pytest.fixture(scope="module")
def reference(mission: Mission) -> MissionPlan:
    return plan_mission(mission, workers=1)


def test_a_later_plan_loads_every_move_and_plans_the_same(
    tmp_path: Path, mission: Mission, reference: MissionPlan
) -> None:
    kept = KeptMoves(tmp_path / "moves")
    first = plan_mission(mission, workers=1, keeper=kept)
    distinct = len(first.moves)
    assert distinct > 0 and kept.saved == distinct and kept.loaded == 0
    assert len(list((tmp_path / "moves").glob("*.pkl"))) == distinct

    again = KeptMoves(tmp_path / "moves")
    second = plan_mission(mission, workers=1, keeper=again)
    assert again.loaded == distinct and again.saved == 0
    assert second.stage_time_s["arm_moves_cpu"] == 0.0  # nothing planned
    # the same plan as with nothing kept, down to every sample of every move
    assert _content(second) == _content(first) == _content(reference)
    assert second.cache == reference.cache  # a loaded move still counts as this plan's
    for key, mv in reference.moves.items():
        tr, kt = mv.result.trajectory, second.moves[key].result.trajectory
        np.testing.assert_array_equal(tr.q, kt.q)
        np.testing.assert_array_equal(tr.voltage_V, kt.voltage_V)


def test_a_broken_or_foreign_file_is_planned_again(
    tmp_path: Path, mission: Mission, reference: MissionPlan
) -> None:
    kept = KeptMoves(tmp_path / "moves")
    plan_mission(mission, workers=1, keeper=kept)
    files = sorted((tmp_path / "moves").glob("*.pkl"))
    files[0].write_bytes(files[0].read_bytes()[:100])  # truncated
    _key, entry = pickle.loads(files[1].read_bytes())
    files[1].write_bytes(pickle.dumps(("0" * 16, entry)))  # another key's move under this name
    files[2].write_bytes(b"not a pickle")
    again = KeptMoves(tmp_path / "moves")
    plan = plan_mission(mission, workers=1, keeper=again)
    assert again.loaded == len(files) - 3 and again.saved == 3
    assert _content(plan) == _content(reference)


def test_the_file_name_follows_the_code_and_the_key(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    kept = KeptMoves(tmp_path)
    a = kept.path("0123456789abcdef")
    assert kept.path("0123456789abcdef") == a != kept.path("0123456789abcdee")
    assert len(a.stem) == 64
    monkeypatch.setattr(kept_moves, "code_fingerprint", lambda: "another planner")
    assert kept.path("0123456789abcdef") != a  # an edit of the planner: another file


def test_the_fingerprint_hashes_the_planner_source() -> None:
    fp = kept_moves.code_fingerprint()
    assert len(fp) == 64 and fp == kept_moves.code_fingerprint()


def test_kept_csvs_are_the_same_bytes_and_not_formatted_again(
    tmp_path: Path, reference: MissionPlan, monkeypatch: pytest.MonkeyPatch
) -> None:
    plain = write_outputs(reference, tmp_path / "plain", report=False)
    csvs = KeptCsvs(tmp_path / "csv")
    first = write_outputs(reference, tmp_path / "first", report=False, kept_csvs=csvs)
    assert len(list((tmp_path / "csv").glob("*.csv"))) == len(reference.moves)

    def refuse(self: MoveResult, path: Path | str) -> Path:
        raise AssertionError("a kept CSV was formatted again")

    monkeypatch.setattr(MoveResult, "write_csv", refuse)
    second = write_outputs(reference, tmp_path / "second", report=False, kept_csvs=csvs)
    names = sorted(p.name for p in (plain / "trajectories").iterdir())
    assert names == sorted(p.name for p in (second / "trajectories").iterdir())
    for name in names:
        want = (plain / "trajectories" / name).read_bytes()
        assert (first / "trajectories" / name).read_bytes() == want
        assert (second / "trajectories" / name).read_bytes() == want


def test_another_trajectory_is_another_csv(tmp_path: Path, reference: MissionPlan) -> None:
    csvs = KeptCsvs(tmp_path)
    mv = next(iter(reference.moves.values()))
    tr = mv.result.trajectory
    arrays = (tr.time_s, tr.q, tr.qd, tr.qdd, tr.voltage_V)
    moved = (tr.time_s, tr.q + 1e-12, tr.qd, tr.qdd, tr.voltage_V)
    assert csvs.path(arrays) == csvs.path(tuple(np.copy(a) for a in arrays))
    assert csvs.path(arrays) != csvs.path(moved)


def test_the_command_twice_writes_the_same_files(
    tmp_path: Path, mission_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from planner.cli.main import app

    monkeypatch.setenv("PLANNER_CACHE_DIR", str(tmp_path / "cache"))
    runner = CliRunner()
    outs = []
    for k in range(2):
        out = tmp_path / f"out{k}"
        args = ["plan", str(mission_file), "--out", str(out), "--no-progress"]
        res = runner.invoke(app, args)
        assert res.exit_code == 0, res.output
        outs.append(out)
    cache = Path(os.environ["PLANNER_CACHE_DIR"])
    assert list((cache / "moves").glob("*.pkl")) and list((cache / "csv").glob("*.csv"))
    a, b = (json.loads((o / "plan.json").read_text(encoding="utf-8")) for o in outs)
    a.pop("stage_time_s")
    b.pop("stage_time_s")
    assert a == b
    for p in sorted((outs[0] / "trajectories").iterdir()):
        assert p.read_bytes() == (outs[1] / "trajectories" / p.name).read_bytes()
    assert (outs[0] / "report.html").read_bytes() == (outs[1] / "report.html").read_bytes()
