"""Batch studies: study files, case ids, the results store, resume, the pool, Dask, the CLI."""

from __future__ import annotations

import hashlib
import importlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from planner.batch import (
    auger_drill_case,
    case_id_for,
    drill_steady,
    expand_cases,
    load_study,
    run_study,
    study_json_schema,
)
from planner.batch.runner import WORKER_DIED
from planner.batch.study import Case, StudyError
from planner.cli.main import app
from planner.dynamics import ActuatorSet, RigidBody
from planner.machines import load_arm, repo_root

TESTS = Path(__file__).resolve().parent
sys.path.insert(0, str(TESTS))  # the workers import the test case functions from here
FNS = importlib.import_module("batch_case_fns").__name__
ROOT = repo_root()
STUDIES = ROOT / "missions" / "studies"
OUTCOME = ["feasible", "total_duration_s", "binding_constraint", "error"]


def _write(tmp: Path, name: str, data: dict[str, Any]) -> Path:
    p = tmp / name
    p.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return p


def _drill_study(n_torque: int = 4, **extra: Any) -> dict[str, Any]:
    """A small grid of the closed-form drilling case (test case function)."""
    axes: list[dict[str, Any]] = [
        {
            "path": "models.auger_arm.joints.spindle.transmission.ratio",
            "name": "gear_ratio",
            "values": [10, 50],
        },
        {
            "path": "case.soil_torque_Nm",
            "name": "soil_torque_Nm",
            "range": {"low": 1.0, "high": 20.0, "unit": "N*m", "steps": n_torque},
        },
    ]
    axes += extra.pop("axes", [])
    return {
        "name": "drill_test",
        "case_function": f"{FNS}:drill_or_fail",
        "axes": axes,
        **extra,
    }


def _same_table(a: pd.DataFrame, b: pd.DataFrame) -> None:
    cols = [c for c in a.columns if c != "compute_time_s"]
    assert list(a.columns) == list(b.columns)
    pd.testing.assert_frame_equal(a[cols].reset_index(drop=True), b[cols].reset_index(drop=True))


# --------------------------------------------------------------------------- the physics


def test_drill_steady_matches_the_actuator_model() -> None:
    """The screen's top speed puts the binding limit exactly at its planning value in the
    (independent) vectorised actuator model — the no-load (rated) speed on the bundled 60 V
    supply, the voltage limit (V_max less the 10 % headroom) on a 24 V one — and its currents
    are the model's currents."""
    from planner.trajectory import PlanningLimits

    cases = (
        ({"joints.spindle.transmission.ratio": 50.0}, 0.005, "speed:spindle"),
        ({"joints.spindle.motor.V_max_V": 24.0}, 0.005, "voltage:spindle"),
        ({"joints.spindle.transmission.ratio": 50.0}, 1.0, "speed:vertical"),
    )
    for over, lead, binds in cases:
        arm = load_arm("auger_arm", over)
        act = ActuatorSet(arm)
        body = RigidBody(arm, payload_kg=0.0)
        lim = PlanningLimits.from_actuators(act, 0.1, 0.1)
        r = drill_steady(arm, 5.1, 44.5, 0.14, lead)
        assert r.feasible and r.binding == binds, r
        assert r.feed_m_per_s == pytest.approx(lead / (2 * math.pi) * r.spindle_speed_rad_per_s)
        # drilling goes down: the vertical joint moves along -d2 (y0 points down) against the
        # thrust, the spindle against the torque; gravity as the rigid body has it
        qd = np.array([0.0, -r.feed_m_per_s, r.spindle_speed_rad_per_s])
        q = np.array([0.3, 0.1, 0.0])
        tau = body.rnea(q, qd, np.zeros(3)) + np.array([0.0, -44.5, 5.1])
        st = act.voltage_for(qd, np.zeros(3), tau)
        k = 2 if binds.endswith("spindle") else 1
        if binds.startswith("speed"):
            assert abs(qd[k]) == pytest.approx(lim.speed[k], rel=1e-12)
        else:
            assert abs(st.voltage_V[k]) == pytest.approx(lim.voltage_V[k], rel=1e-9)
            assert lim.voltage_V[k] == pytest.approx(0.9 * 24.0)
        assert np.all(np.abs(st.voltage_V[1:]) <= lim.voltage_V[1:] * (1 + 1e-9))
        assert abs(st.current_A[2]) == pytest.approx(r.spindle_current_A, rel=1e-9)
        assert abs(st.current_A[1]) == pytest.approx(r.vertical_current_A, rel=1e-9)
        assert r.duration_s == pytest.approx(0.14 / r.feed_m_per_s)
    # the bundled arm drills 140 mm (28 turns at 5 mm) at the E-0642's 4800 rpm through 50:1
    r = drill_steady(load_arm("auger_arm"), 1.7, 44.5, 0.14, 0.005)
    assert r.duration_s == pytest.approx(28 * 50 / (4800 / 60))  # 17.5 s
    # 20 N·m through 10:1 asks the E-0642 for more than its continuous current
    weak = load_arm("auger_arm", {"joints.spindle.transmission.ratio": 10.0})
    r = drill_steady(weak, 20.0, 44.5, 0.14, 0.005)
    assert not r.feasible and r.binding == "current_cont:spindle"
    assert r.spindle_current_A > weak.joint("spindle").motor.I_cont_A
    # beyond the planning current (I_peak less headroom and reserve) the soil is refused
    r = drill_steady(weak, 60.0, 44.5, 0.14, 0.005)
    assert not r.feasible and r.binding == "auger_torque:spindle"


# --------------------------------------------------------------------------- studies and ids


def test_case_ids_are_stable_across_order_and_process(tmp_path: Path) -> None:
    params = {"models.auger_arm.joints.spindle.transmission.ratio": 50, "case.x": "rocky"}
    # canonical JSON: sorted keys, numbers as floats, no spaces
    canon = '{"case.x":"rocky","models.auger_arm.joints.spindle.transmission.ratio":50.0}'
    assert case_id_for(params) == hashlib.sha256(canon.encode()).hexdigest()[:16]
    assert case_id_for(dict(reversed(list(params.items())))) == case_id_for(params)
    # a value in a unit is its SI value: 5.1 N·m written in N·m or as SI
    assert case_id_for({"a": {"value": 2.0, "unit": "km"}}) == case_id_for({"a": 2000.0})
    # the same ids in another process (another hash seed) and with the axes swapped
    data = _drill_study(3)
    p1 = _write(tmp_path, "a.yaml", data)
    p2 = _write(tmp_path, "b.yaml", {**data, "axes": list(reversed(data["axes"]))})
    ids1 = {c.case_id for c in expand_cases(*load_study(p1))}
    ids2 = {c.case_id for c in expand_cases(*load_study(p2))}
    assert ids1 == ids2 and len(ids1) == 6
    code = (
        f"import sys; sys.path.insert(0, {str(TESTS)!r});"
        "from planner.batch import load_study, expand_cases;"
        f"print(' '.join(sorted(c.case_id for c in expand_cases(*load_study({str(p1)!r})))))"
    )
    env = {**os.environ, "PYTHONHASHSEED": "123"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    assert out.stdout.split() == sorted(ids1)


def test_lhs_is_seeded_and_stratified(tmp_path: Path) -> None:
    data = _drill_study(sampling={"method": "lhs", "n": 16, "seed": 7})
    data["axes"][1]["range"].pop("steps")
    data["axes"][0] = {
        "path": data["axes"][0]["path"],
        "name": "gear_ratio",
        "range": {"low": 10.0, "high": 100.0},
    }
    p = _write(tmp_path, "lhs.yaml", data)
    a = expand_cases(*load_study(p))
    b = expand_cases(*load_study(p))
    assert [c.case_id for c in a] == [c.case_id for c in b] and len(a) == 16
    # Latin hypercube: each of the 16 equal bins of each axis holds exactly one sample
    for col, lo, hi in (("gear_ratio", 10.0, 100.0), ("soil_torque_Nm", 1.0, 20.0)):
        u = np.array([(c.params[col] - lo) / (hi - lo) for c in a])
        assert sorted(np.floor(u * 16).astype(int)) == list(range(16))
    other = _write(
        tmp_path, "lhs2.yaml", {**data, "sampling": {"method": "lhs", "n": 16, "seed": 8}}
    )
    assert {c.case_id for c in expand_cases(*load_study(other))} != {c.case_id for c in a}


def test_schema_is_published_and_current() -> None:
    published = json.loads((STUDIES / "study.schema.json").read_text(encoding="utf-8"))
    assert published == study_json_schema(), (
        "run: python -c 'from planner.batch.study import write_study_schema; write_study_schema()'"
    )


def test_bundled_studies_load() -> None:
    files = sorted(STUDIES.glob("*.yaml"))
    assert files
    for f in files:
        study, path = load_study(f)
        assert len(expand_cases(study, path)) >= 10, f.name


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (
            {"path": "models.auger_arm.joints.spindel.transmission.ratio", "values": [50]},
            ["axes[2]", "spindel", "spindle"],
        ),
        (
            {"path": "case.soil_torque_Nm", "range": {"low": 5.0, "high": 5.0, "steps": 3}},
            ["axes[2]", "range is empty"],
        ),
        (
            {"path": "case.thrust_N", "values": [{"value": 40.0, "unit": "mm"}]},
            ["axes[2] (case.thrust_N)", "force", "'mm'"],
        ),
        (
            {
                "path": "models.auger_arm.joints.spindle.motor.Ra_ohm",
                "values": [{"value": 2.0, "unit": "V"}],
            },
            ["axes[2]", "Ra_ohm", "resistance"],
        ),
        ({"path": "case.no_such_param", "values": [1]}, ["axes[2]", "no_such_param"]),
        ({"path": "nowhere.x", "values": [1]}, ["axes[2]", "namespace"]),
    ],
)
def test_bad_study_files_name_the_axis(
    tmp_path: Path, change: dict[str, Any], words: list[str]
) -> None:
    data = _drill_study(2, axes=[change])
    p = _write(tmp_path, "bad.yaml", data)
    with pytest.raises(StudyError) as err:
        load_study(p)
    for w in words:
        assert w in str(err.value)
    res = CliRunner().invoke(app, ["batch", str(p), "--dry-run", "--json"])
    assert res.exit_code == 2
    assert "axes[2]" in res.output and "Traceback" not in res.output


def test_dry_run_json_counts_and_writes_nothing(tmp_path: Path) -> None:
    p = _write(tmp_path, "s.yaml", _drill_study(5))
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["batch", str(p), "--out", str(out), "--dry-run", "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output) == {"cases": 10}
    assert not out.exists()


# --------------------------------------------------------------------------- running


def test_pool_records_failures_and_dead_workers(tmp_path: Path) -> None:
    """A case that raises is a row with its error; a case that kills its worker twice is a row
    with that error; neither stops the study; the others are the in-process results."""
    data = _drill_study(
        4,
        axes=[
            {"path": "case.fail_above_Nm", "values": [12.0]},
            {"path": "case.kill_above_Nm", "values": [18.0]},
        ],
    )
    p = _write(tmp_path, "s.yaml", data)
    study, path = load_study(p)
    pool = run_study(study, path, tmp_path / "pool", workers=2, progress=False).table
    torque = pool["soil_torque_Nm"]
    killed = pool[torque > 18.0]
    assert len(killed) == 2 and (killed["error"] == WORKER_DIED).all()
    raised = pool[(torque > 12.0) & (torque <= 18.0)]
    assert len(raised) == 2 and raised["error"].str.startswith("ValueError: refusing").all()
    ok = pool[torque <= 12.0]
    assert ok["error"].isna().all() and len(ok) == 4
    # the rows that worked are the in-process results of the plain drilling case
    ref = _write(
        tmp_path,
        "ref.yaml",
        {**_drill_study(4), "case_function": "planner.batch.cases:auger_drill_case"},
    )
    inline = run_study(*load_study(ref), tmp_path / "inline", workers=0, progress=False).table
    cols = ["gear_ratio", "soil_torque_Nm", *OUTCOME]
    _same_table(ok[cols], inline[inline["soil_torque_Nm"] <= 12.0][cols])
    html = (tmp_path / "pool" / "summary.html").read_text(encoding="utf-8")
    assert html.count("data:image/png;base64,") == 3


def _batch_cmd(study: Path, out: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "planner.cli.main",
        "batch",
        str(study),
        "--out",
        str(out),
        "--no-progress",
        *extra,
    ]


def test_resume_after_sigkill_gives_the_uninterrupted_table(tmp_path: Path) -> None:
    data = _drill_study(15, axes=[{"path": "case.delay_s", "values": [0.1]}])
    p = _write(tmp_path, "slow.yaml", data)
    study, path = load_study(p)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": f"{TESTS}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.Popen(
        _batch_cmd(p, out, "--workers", "1"),
        env=env,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 60
        while not list((out / "parts").glob("part-*.parquet")):
            assert proc.poll() is None, "the study ended before it could be interrupted"
            assert time.monotonic() < deadline
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the study and its workers, mid-run
        proc.wait()
    assert not (out / "results.parquet").exists()
    n_before = len(pd.concat(pd.read_parquet(f) for f in (out / "parts").glob("part-*.parquet")))
    assert 0 < n_before < 30
    res = subprocess.run(
        [*_batch_cmd(p, out, "--workers", "2"), "--json"], env=env, capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    assert info["skipped"] == n_before and info["computed"] == 30 - n_before
    resumed = pd.read_parquet(out / "results.parquet")
    whole = run_study(study, path, tmp_path / "whole", workers=0, progress=False).table
    _same_table(resumed, whole)
    assert resumed["case_id"].is_unique and len(resumed) == 30


def test_changed_study_is_refused_unless_forced(tmp_path: Path) -> None:
    p = _write(tmp_path, "s.yaml", _drill_study(2))
    out = tmp_path / "out"
    runner = CliRunner()
    assert runner.invoke(app, ["batch", str(p), "--out", str(out), "--workers", "0"]).exit_code == 0
    data = _drill_study(3)  # a changed study: 1, 10.5, 20 N·m instead of 1, 20
    _write(tmp_path, "s.yaml", data)
    res = runner.invoke(app, ["batch", str(p), "--out", str(out), "--workers", "0"])
    assert res.exit_code == 2 and "different version" in res.output and "--force" in res.output
    res = runner.invoke(
        app, ["batch", str(p), "--out", str(out), "--workers", "0", "--force", "--json"]
    )
    assert res.exit_code == 0, res.output
    info = json.loads(res.output)
    assert info["cases"] == 6 and info["skipped"] == 4 and info["computed"] == 2


def test_dask_local_cluster_gives_the_pool_results(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    p = _write(
        tmp_path, "s.yaml", _drill_study(6, axes=[{"path": "case.fail_above_Nm", "values": [15.0]}])
    )
    study, path = load_study(p)
    pool = run_study(study, path, tmp_path / "pool", workers=2, progress=False).table
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        run = run_study(
            study, path, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False
        )
    assert run.backend.startswith("dask:")
    _same_table(run.table, pool)
    assert run.table["error"].notna().sum() == 4  # 16.2 and 20 N·m at both ratios


def test_case_sees_its_overrides() -> None:
    case = Case(
        case_id="x",
        index=0,
        params={},
        overrides={
            "models.auger_arm.joints.spindle.transmission.ratio": 20.0,
            "case.soil_torque_Nm": {"value": 45.0, "unit": "lb-in"},
        },
    )
    out = auger_drill_case(case)
    arm = load_arm("auger_arm", {"joints.spindle.transmission.ratio": 20.0})
    ref = drill_steady(arm, 45.0 * 4.4482216152605 * 0.0254, 44.5, 0.14, 0.005)
    assert out.feasible == ref.feasible and out.total_duration_s == pytest.approx(ref.duration_s)


# --------------------------------------------------------------------------- real missions


def _one_point_mission(tmp: Path) -> Path:
    """The first point of the bundled auger mission alone, unverified: a mission case in ~1 s."""
    base = yaml.safe_load(
        (ROOT / "missions" / "studies" / "base" / "auger_one_trip.yaml").read_text()
    )
    base["site"] = {"map": str(ROOT / "missions" / "sites" / "hanford_200w.geojson")}
    base["points"] = base["points"][:1]
    base["planning"] = {"route_time_budget_s": 0.2, "seed": 0, "verify": False}
    return _write(tmp, "one.yaml", base)


def test_mission_cases_match_the_mission_planner(tmp_path: Path) -> None:
    """The default case function plans the mission with the case's overrides: its rows are what
    the mission planner gives for the same overrides through its own loader."""
    from planner.mission import load_mission, plan_mission

    mission = _one_point_mission(tmp_path)
    study = {
        "name": "one_point_soil",
        "mission": "one.yaml",
        "axes": [
            {
                "path": "mission.points.*.soil.torque_Nm",
                "name": "soil_torque_Nm",
                "values": [1.7, {"value": 1770.0, "unit": "lb-in"}],  # 200 N·m: beyond the motor
            }
        ],
    }
    s, p = load_study(_write(tmp_path, "study.yaml", study))
    table = run_study(s, p, tmp_path / "out", workers=0, progress=False).table
    assert table["error"].isna().all(), table["error"].tolist()
    assert table["feasible"].tolist() == [True, False]
    assert table["binding_constraint"].iat[1] == "auger_torque"
    for row, torque in zip(table.itertuples(), (1.7, 1770.0 * 0.1129848290276167), strict=True):
        assert row.soil_torque_Nm == pytest.approx(torque, rel=1e-12)
        direct = plan_mission(
            load_mission(mission, {"points.A1.soil": {"torque_Nm": torque, "thrust_N": 44.5}})
        )
        assert row.feasible == direct.feasible
        assert row.total_duration_s == pytest.approx(direct.total_duration_s, rel=1e-9)
        assert row.binding_constraint == direct.binding_constraint


def test_generated_sites_are_deterministic_and_usable() -> None:
    from shapely.geometry import Point

    from planner.batch.missions import generate_site
    from planner.batch.study import SiteGenerator
    from planner.routing.site import site_from_geojson

    gen = SiteGenerator(seed=3, n_points=8, n_obstacles=4).model_dump()
    a, b = generate_site(gen), generate_site(gen)
    assert a == b and generate_site({**gen, "seed": 4}) != a
    site = site_from_geojson(a["geojson"])
    assert len(site.obstacles) == 4 and site.base is not None
    xs, ys = site.frame.to_local(
        np.array([p["lon_deg"] for p in a["points"]]), np.array([p["lat_deg"] for p in a["points"]])
    )
    for x, y in zip(xs, ys, strict=True):
        p = Point(float(x), float(y))
        assert site.where(float(x), float(y)) == "open ground"
        assert min(o.polygon.distance(p) for o in site.obstacles) >= gen["clearance_m"] - 1e-6
        assert site.boundary.exterior.distance(p) >= 8.0 - 1e-6


def test_worker_warm_up_plans_its_move_and_route() -> None:
    """The fork server's warm-up (planner.batch.warm) really runs: it raises here if the stack
    could not plan its move or route (in the fork server a failure only costs time)."""
    from planner.batch import warm
    from planner.batch.runner import _mp_context

    warm.warm_up()
    if sys.platform.startswith("linux"):
        assert warm.tune_malloc()
    ctx = _mp_context("planner.batch.cases:mission_case")
    assert ctx.get_start_method() in ("forkserver", "spawn")
