"""Owned output folders (planner.outputs): ``--out`` never deletes or overwrites a file the
tool did not write; temporary folders of killed runs are removed by the next run."""

from __future__ import annotations

import fcntl
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from typer.testing import CliRunner

from planner.cli.main import app
from planner.data import missions_dir
from planner.outputs import (
    MARKER,
    OutputFolderError,
    check_output_dir,
    clean_stale_temps,
    publish_dir,
)

RUNNER = CliRunner()
SITE = missions_dir() / "sites" / "hanford_200w.geojson"


def _mission(folder: Path, name: str = "mission.yaml") -> Path:
    """A one-point auger mission without verification (about a second to plan)."""
    data: dict[str, Any] = {
        "name": "outputs_test",
        "mode": "onboard_auger",
        "site": {"map": str(SITE)},
        "base": {"lon_deg": -119.6271752, "lat_deg": 46.5538615, "heading_deg": 90.0},
        "points": [{"id": "A1", "lon_deg": -119.626621, "lat_deg": 46.5546352, "depth_m": 0.1}],
        "planning": {"route_max_iterations": 200, "verify": False},
    }
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return p


def _plan(mission: Path, out: Path | str, *extra: str) -> Any:
    return RUNNER.invoke(app, ["plan", str(mission), "--out", str(out), "--workers", "1", *extra])


def _files(folder: Path) -> dict[str, bytes]:
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()
    }


# --------------------------------------------------------------------------- the module


def _writer(files: dict[str, str]) -> Any:
    def write(tmp: Path) -> None:
        for rel, text in files.items():
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp / rel).write_text(text, encoding="utf-8")

    return write


def test_new_folder_is_published_whole_with_a_marker(tmp_path: Path) -> None:
    out = tmp_path / "o"
    res = publish_dir(out, "plan", _writer({"plan.json": "1", "trajectories/a.csv": "x"}))
    assert res.files == ("plan.json", "trajectories/a.csv")
    marker = json.loads((out / MARKER).read_text())
    assert marker["kind"] == "plan" and marker["files"] == ["plan.json", "trajectories/a.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]  # no temporary folder left


def test_rewrite_replaces_only_own_files_and_keeps_the_users(tmp_path: Path) -> None:
    out = tmp_path / "o"
    publish_dir(out, "plan", _writer({"plan.json": "1", "trajectories/a.csv": "x"}))
    (out / "notes.txt").write_text("mine")
    (out / "trajectories" / "my_plot.png").write_text("mine too")
    res = publish_dir(out, "plan", _writer({"plan.json": "2", "trajectories/b.csv": "y"}))
    assert res.removed == ("trajectories/a.csv",)
    assert (out / "plan.json").read_text() == "2"
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "trajectories" / "my_plot.png").read_text() == "mine too"
    assert not (out / "trajectories" / "a.csv").exists()


def test_foreign_folder_refused_unless_forced_and_never_overwritten(tmp_path: Path) -> None:
    out = tmp_path / "o"
    out.mkdir()
    (out / "data.csv").write_text("precious")
    with pytest.raises(OutputFolderError, match="not empty"):
        publish_dir(out, "plan", _writer({"plan.json": "1"}))
    publish_dir(out, "plan", _writer({"plan.json": "1"}), force=True)
    assert (out / "data.csv").read_text() == "precious" and (out / "plan.json").exists()
    # a file the output would write, that the tool did not write: refused even with force
    (out / "report.html").write_text("someone's report")
    with pytest.raises(OutputFolderError, match="not written by planner"):
        publish_dir(out, "plan", _writer({"report.html": "new"}), force=True)
    assert (out / "report.html").read_text() == "someone's report"


def test_existing_file_and_other_kind_refused(tmp_path: Path) -> None:
    f = tmp_path / "f.txt"
    f.write_text("keep")
    with pytest.raises(OutputFolderError, match="existing file"):
        check_output_dir(f, "plan", force=True)
    assert f.read_text() == "keep"
    other = tmp_path / "other"
    publish_dir(other, "dataset", _writer({"a.csv": "1"}))
    with pytest.raises(OutputFolderError, match="dataset output"):
        check_output_dir(other, "plan")
    with pytest.raises(OutputFolderError, match="dataset output"):  # not merged, even forced
        publish_dir(other, "plan", _writer({"plan.json": "1"}), force=True)
    assert sorted(p.name for p in other.iterdir()) == [MARKER, "a.csv"]


def test_a_failing_writer_changes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "o"
    publish_dir(out, "plan", _writer({"plan.json": "1"}))
    before = _files(out)

    def boom(tmp: Path) -> None:
        (tmp / "plan.json").write_text("half")
        raise OSError("disk full (simulated)")

    with pytest.raises(OSError):
        publish_dir(out, "plan", boom)
    assert _files(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


def test_stale_temp_folders_removed_live_ones_kept(tmp_path: Path) -> None:
    out = tmp_path / "o"
    # a killed run's temporary folder: its lock file is held by nobody
    dead = tmp_path / ".o.tmp-999999-1"
    (dead / "trajectories").mkdir(parents=True)
    (dead / ".lock").write_text('{"pid": 999999}')
    (dead / "trajectories" / "move.csv").write_text("x" * 1000)
    # a live run's: its lock is held (by another process, as a concurrent run would)
    live = tmp_path / ".o.tmp-1-2"
    live.mkdir()
    (live / ".lock").write_text("")
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import fcntl, os, sys, time; fd = os.open(sys.argv[1], os.O_RDWR); "
            "fcntl.flock(fd, fcntl.LOCK_EX); print('locked', flush=True); time.sleep(60)",
            str(live / ".lock"),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        # a folder of the same pattern that is not the tool's (no lock, user files): kept
        foreign = tmp_path / ".o.tmp-mine"
        foreign.mkdir()
        (foreign / "thesis.tex").write_text("keep")
        removed = clean_stale_temps(out)
        assert removed == [dead]
        assert live.is_dir() and (foreign / "thesis.tex").read_text() == "keep"
    finally:
        holder.kill()
        holder.wait()
    fd = os.open(live / ".lock", os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # free again once its holder is gone
    os.close(fd)
    assert clean_stale_temps(out) == [live]


def test_empty_temp_folder_of_a_run_killed_before_its_lock(tmp_path: Path) -> None:
    # a run killed between making its folder and its lock leaves it empty, its pid in the name
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    dead = tmp_path / f".o.tmp-{gone.pid}-1"
    dead.mkdir()
    # the same, but its process lives (a run about to make its lock): kept
    live = tmp_path / f".o.tmp-{os.getpid()}-2"
    live.mkdir()
    # empty, but not named by the tool (no pid): kept
    other = tmp_path / ".o.tmp-mine-3"
    other.mkdir()
    # named for a dead pid but not empty, without a lock: not known as the tool's, kept
    full = tmp_path / f".o.tmp-{gone.pid}-4"
    full.mkdir()
    (full / "notes.txt").write_text("keep")
    assert clean_stale_temps(tmp_path / "o") == [dead]
    assert live.is_dir() and other.is_dir() and (full / "notes.txt").read_text() == "keep"


def test_old_lockless_temp_folder_of_a_plan_is_removed(tmp_path: Path) -> None:
    old = tmp_path / ".o.tmp-1734000000000000000"  # as versions before the lock wrote them
    (old / "trajectories").mkdir(parents=True)
    (old / "plan.json").write_text("{}")
    past = time.time() - 3600
    os.utime(old, (past, past))
    assert clean_stale_temps(tmp_path / "o") == [old]


# --------------------------------------------------------------------------- the CLI


def test_plan_out_with_a_foreign_file(tmp_path: Path) -> None:
    mission = _mission(tmp_path / "m")
    out = tmp_path / "results"
    out.mkdir()
    (out / "field_notes.txt").write_text("do not lose me")
    res = _plan(mission, out)
    assert res.exit_code == 2, res.output
    assert "not empty" in res.stderr and "--force" in res.stderr
    assert _files(out) == {"field_notes.txt": b"do not lose me"}
    res = _plan(mission, out, "--force")
    assert res.exit_code == 0, res.output
    assert (out / "field_notes.txt").read_text() == "do not lose me"
    assert (out / "plan.json").is_file()
    # planning again (no --force needed now: it is a plan output) keeps the note too
    res = _plan(mission, out)
    assert res.exit_code == 0, res.output
    assert (out / "field_notes.txt").read_text() == "do not lose me"


def test_plan_out_is_the_mission_folder(tmp_path: Path) -> None:
    folder = tmp_path / "m"
    mission = _mission(folder)
    text = mission.read_bytes()
    res = _plan(mission, folder)
    assert res.exit_code == 2 and "not empty" in res.stderr, res.output
    assert mission.read_bytes() == text
    res = _plan(mission, folder, "--force")
    assert res.exit_code == 0, res.output
    assert mission.read_bytes() == text and (folder / "plan.json").is_file()
    res = _plan(mission, folder)  # now an earlier output: replanned, the mission kept
    assert res.exit_code == 0, res.output
    assert mission.read_bytes() == text


def test_plan_out_is_an_existing_file(tmp_path: Path) -> None:
    mission = _mission(tmp_path / "m")
    target = tmp_path / "plan_here"
    target.write_text("a file, not a folder")
    res = _plan(mission, target)
    assert res.exit_code == 2 and "existing file" in res.stderr, res.output
    assert target.read_text() == "a file, not a folder"
    res = _plan(mission, mission)  # the mission file itself as --out
    assert res.exit_code == 2
    assert mission.is_file() and "outputs_test" in mission.read_text()


def test_plan_out_dot(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    mission = _mission(tmp_path)
    monkeypatch.chdir(tmp_path)
    res = _plan(Path("mission.yaml"), ".")
    assert res.exit_code == 2 and "--force" in res.stderr, res.output  # before planning
    assert "planned in" not in res.stdout
    res = _plan(Path("mission.yaml"), ".", "--force")
    assert res.exit_code == 0, res.output
    assert mission.is_file() and (tmp_path / "plan.json").is_file()
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]


def test_plan_removes_a_killed_runs_temp_folder(tmp_path: Path) -> None:
    mission = _mission(tmp_path / "m")
    out = tmp_path / "out"
    dead = tmp_path / ".out.tmp-424242-1"
    (dead / "trajectories").mkdir(parents=True)
    (dead / ".lock").write_text('{"pid": 424242}')
    (dead / "trajectories" / "move_x.csv").write_bytes(b"0" * 100_000)
    res = _plan(mission, out)
    assert res.exit_code == 0, res.output
    assert not dead.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m", "out"]


def test_no_report_removes_the_stale_report_of_the_earlier_plan(tmp_path: Path) -> None:
    mission = _mission(tmp_path / "m")
    out = tmp_path / "out"
    assert _plan(mission, out).exit_code == 0
    assert (out / "report.html").is_file()
    assert _plan(mission, out, "--no-report").exit_code == 0
    assert not (out / "report.html").exists()  # it would describe another plan


def test_parent_not_writable_uses_a_temp_folder_inside(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``--out .`` where the parent is read-only (simulated: tests may run as root)."""
    out = tmp_path / "o"
    publish_dir(out, "plan", _writer({"plan.json": "1"}))
    real_mkdir = Path.mkdir

    def mkdir(self: Path, *args: Any, **kwargs: Any) -> None:
        if self.name.startswith((".o.tmp-", ".new.tmp-")):
            raise PermissionError(13, "Permission denied")
        real_mkdir(self, *args, **kwargs)

    monkeypatch.setattr(Path, "mkdir", mkdir)
    publish_dir(out, "plan", _writer({"plan.json": "2", "trajectories/a.csv": "x"}))
    assert (out / "plan.json").read_text() == "2"
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "plan.json", "trajectories"]
    with pytest.raises(OutputFolderError, match="cannot be written"):
        publish_dir(tmp_path / "new", "plan", _writer({"plan.json": "1"}))


def test_batch_out_never_takes_a_foreign_folder_or_file(tmp_path: Path) -> None:
    study = {
        "name": "outputs_batch",
        "case_function": "batch_case_fns:drill_or_fail",
        "axes": [{"path": "case.soil_torque_Nm", "values": [1.0, 2.0]}],
    }
    p = tmp_path / "study.yaml"
    p.write_text(yaml.safe_dump(study, sort_keys=False), encoding="utf-8")
    args = ["batch", str(p), "--workers", "0", "--no-progress", "--out"]
    # the study's own folder (holds the study file): refused, the file kept
    res = RUNNER.invoke(app, [*args, str(tmp_path)])
    assert res.exit_code == 2 and "not empty" in res.output
    assert p.is_file()
    f = tmp_path / "results.txt"
    f.write_text("keep")
    res = RUNNER.invoke(app, [*args, str(f)])
    assert res.exit_code == 2 and f.read_text() == "keep"
    out = tmp_path / "out"
    assert RUNNER.invoke(app, [*args, str(out)]).exit_code == 0
    (out / "my_notes.txt").write_text("mine")
    assert RUNNER.invoke(app, [*args, str(out)]).exit_code == 0  # resumed: nothing to do
    assert (out / "my_notes.txt").read_text() == "mine"
    # a killed run's temporary part file is removed by the next run
    (out / "parts" / ".part-000099.parquet.tmp").write_bytes(b"half")
    assert RUNNER.invoke(app, [*args, str(out)]).exit_code == 0
    assert not (out / "parts" / ".part-000099.parquet.tmp").exists()


def test_a_run_stopped_while_moving_files_in_leaves_every_file_listed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "o"
    publish_dir(out, "plan", _writer({"plan.json": "1", "trajectories/old.csv": "x"}))
    (out / "notes.txt").write_text("mine")
    real_replace = os.replace
    calls = {"n": 0}

    def replace_then_die(src: Any, dst: Any) -> None:
        if str(dst).endswith("new.csv") and not calls["n"]:
            calls["n"] += 1
            raise KeyboardInterrupt  # as a signal arriving between two moves
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace_then_die)
    with pytest.raises(KeyboardInterrupt):
        publish_dir(out, "plan", _writer({"plan.json": "2", "trajectories/new.csv": "y"}))
    monkeypatch.setattr(os, "replace", real_replace)
    listed = set(json.loads((out / MARKER).read_text())["files"])
    on_disk = {k for k in _files(out) if k not in (MARKER, "notes.txt")}
    assert on_disk <= listed  # every file of the tool is still known as the tool's
    publish_dir(out, "plan", _writer({"plan.json": "3", "trajectories/new.csv": "z"}))
    assert _files(out) == {
        MARKER: (out / MARKER).read_bytes(),
        "notes.txt": b"mine",
        "plan.json": b"3",
        "trajectories/new.csv": b"z",
    }
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]
