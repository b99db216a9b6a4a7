"""The mission commands: `planner plan`, `planner check`, `planner demo`; exit codes, no
tracebacks."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from planner.cli.main import app
from planner.errors import InputError
from planner.mission import (
    Router,
    load_mission,
    plan_mission,
)

RUNNER = CliRunner()


def test_cli_plan_writes_outputs_and_exit_codes(
    tmp_path: Path, mission_dict: Callable[..., dict[str, Any]], write_yaml: Callable[..., Path]
) -> None:
    data = mission_dict(1)
    out = tmp_path / "plan"
    res = RUNNER.invoke(app, ["plan", str(write_yaml(data)), "--out", str(out)])
    assert res.exit_code == 0, res.output
    j = json.loads((out / "plan.json").read_text())
    assert j["feasible"] is True and len(j["trips"]) == 1
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and "http" not in html.split("<body>")[1]
    csvs = sorted(p.name for p in (out / "trajectories").iterdir())
    assert any(c.startswith("move_") for c in csvs) and "leg_000.csv" in csvs
    # soil beyond the motor: infeasible, exit 1, plan.json says where and why
    data["points"][0]["soil"] = {"torque_Nm": 400.0, "thrust_N": 44.5}
    res = RUNNER.invoke(app, ["plan", str(write_yaml(data, "bad.yaml")), "--out", str(out)])
    assert res.exit_code == 1, res.output
    j = json.loads((out / "plan.json").read_text())
    assert j["feasible"] is False and j["binding_constraint"] == "auger_torque"
    assert j["violations"][0]["where"] == "point A1"
    # bad input: exit 2, nothing written over the earlier output
    res = RUNNER.invoke(app, ["plan", str(tmp_path / "nope.yaml"), "--out", str(out)])
    assert res.exit_code == 2 and "no such file" in res.output
    assert json.loads((out / "plan.json").read_text())["feasible"] is False


def test_input_error_is_not_a_traceback(tmp_path: Path, write_yaml: Callable[..., Path]) -> None:
    res = RUNNER.invoke(app, ["check", str(write_yaml("- just\n- a list\n"))])
    assert res.exit_code == 2 and "mapping" in res.output
    with pytest.raises(InputError):
        load_mission(tmp_path / "missing.yaml")


def test_demo_command_plans_the_bundled_mission_into_out_demo(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, straight_router: Router
) -> None:
    # The wiring of `planner demo` (make demo): the bundled mission, out/demo/, the summary.
    # Planning is made quick here (no verification, straight legs); the benchmark plans it
    # in full.
    import planner.mission.plan as plan_module  # the CLI imports it when it plans

    seen: list[Any] = []

    def quick(mission: Any, workers: int | None = None, keeper: Any = None) -> Any:
        seen.append(mission)
        fast = mission.model_copy(
            update={"planning": mission.planning.model_copy(update={"verify": False})}
        )
        return plan_mission(fast, router=straight_router, workers=workers, keeper=keeper)

    monkeypatch.setattr(plan_module, "plan_mission", quick)
    monkeypatch.chdir(tmp_path)
    res = RUNNER.invoke(app, ["demo"])
    assert res.exit_code == 0, res.output
    assert seen[0].name == "hanford_200w_auger_3x3" and len(seen[0].points) == 9
    assert "feasible" in res.output and "3 trips, 9 samples" in res.output
    assert "out/demo/report.html" in res.output
    j = json.loads((tmp_path / "out" / "demo" / "plan.json").read_text())
    assert j["feasible"] and len(j["samples"]) == 9
