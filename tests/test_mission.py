"""Missions: file validation and errors, scheduler optimality, cycles, cache, timeline, outputs."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from planner.cli.main import app
from planner.errors import InfeasibleError, InputError, PlannerError
from planner.machines import repo_root
from planner.mission import (
    KINDS,
    MissionError,
    MoveCache,
    Timeline,
    load_mission,
    mission_json_schema,
    plan_auger_cycle,
    plan_mission,
    write_outputs,
)
from planner.mission.scheduler import (
    TravelEstimator,
    brute_force_schedule,
    choose_stops,
    schedule_trips,
    trip_cost,
)

ROOT = repo_root()
SITE = ROOT / "missions" / "sites" / "hanford_200w.geojson"
RUNNER = CliRunner()


def _mission_dict(n_points: int = 2, **extra: Any) -> dict[str, Any]:
    data = yaml.safe_load((ROOT / "missions" / "auger_3x3.yaml").read_text())
    data["site"] = {"map": str(SITE)}  # level ground: faster, and the DEM is not under test
    data["points"] = data["points"][:n_points]
    data["planning"] = {"route_time_budget_s": 0.3, "route_max_iterations": 300, "verify": False}
    data.update(extra)
    return data


def _write(tmp_path: Path, data: dict[str, Any] | str, name: str = "m.yaml") -> Path:
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
    return p


def _straight_router(prep: Any, a: tuple[float, ...], b: tuple[float, ...]) -> Any:
    """A route along the straight line at 2 m/s (test double: routing has its own tests)."""
    n = 20
    xs, ys = np.linspace(a[0], b[0], n), np.linspace(a[1], b[1], n)
    length = float(math.hypot(b[0] - a[0], b[1] - a[1]))
    return SimpleNamespace(
        feasible=True,
        verified=True,
        reason="",
        violations=(),
        x_m=xs,
        y_m=ys,
        yaw_rad=np.full(n, a[2]),
        duration_s=length / 2.0,
        length_m=length,
    )


# ----------------------------------------------------------------------------- schema & errors


def test_published_schema_is_up_to_date() -> None:
    published = json.loads((ROOT / "missions" / "mission.schema.json").read_text())
    assert published == mission_json_schema(), (
        "run write_mission_schema(Path('missions/mission.schema.json'))"
    )


def test_every_schema_field_is_documented() -> None:
    schema = mission_json_schema()
    missing = []
    for name, d in schema["$defs"].items():
        for field, spec in d.get("properties", {}).items():
            if "description" not in spec and "$ref" not in spec and "allOf" not in spec:
                missing.append(f"{name}.{field}")
    for field, spec in schema["properties"].items():
        if "description" not in spec and "$ref" not in spec:
            missing.append(field)
    assert not missing, missing


def test_bundled_missions_load() -> None:
    m = load_mission(ROOT / "missions" / "auger_3x3.yaml")
    assert m.mode == "onboard_auger" and len(m.points) == 9
    assert m.points[2].soil_loads() == (5.1, 44.5)  # rocky, seed 8.1
    a = load_mission(ROOT / "missions" / "trailer_ablation.yaml")
    assert a.mode == "trailer_ablation" and a.samples_per_trip is None


def test_yaml_syntax_error_names_line_and_column(tmp_path: Path) -> None:
    p = _write(tmp_path, "name: x\nmode: onboard_auger\npoints: [\n  {id: a,\n")
    res = RUNNER.invoke(app, ["check", str(p)])
    assert res.exit_code == 2
    assert "line" in res.output and "column" in res.output
    assert "Traceback" not in res.output


def test_unknown_field_lists_allowed_keys(tmp_path: Path) -> None:
    data = _mission_dict()
    data["safety"] = {"obstacle_margn_m": 0.5}
    with pytest.raises(MissionError) as exc:
        load_mission(_write(tmp_path, data))
    assert exc.value.field == "safety.obstacle_margn_m"
    assert "obstacle_margin_m" in str(exc.value)  # the allowed keys are listed


def test_missing_field_and_bad_mode(tmp_path: Path) -> None:
    data = _mission_dict()
    del data["base"]
    data["mode"] = "drone"
    with pytest.raises(MissionError) as exc:
        load_mission(_write(tmp_path, data))
    text = str(exc.value)
    assert "base: required field missing" in text
    assert "onboard_auger" in text and "trailer_ablation" in text  # allowed values


def test_bad_soil_and_duplicate_ids(tmp_path: Path) -> None:
    data = _mission_dict()
    data["points"][0]["soil"] = "muddy"
    with pytest.raises(MissionError, match=r"points\.0\.soil"):
        load_mission(_write(tmp_path, data))
    data = _mission_dict()
    data["points"][1]["id"] = data["points"][0]["id"]
    with pytest.raises(MissionError, match="unique"):
        load_mission(_write(tmp_path, data))


def test_overrides_by_point_id(tmp_path: Path) -> None:
    m = load_mission(_write(tmp_path, _mission_dict()), {"points.A2.depth_m": 0.05})
    assert m.points[1].depth_m == 0.05
    with pytest.raises(MissionError, match="no item"):
        load_mission(_write(tmp_path, _mission_dict()), {"points.ZZ.depth_m": 0.05})


@pytest.mark.parametrize(
    ("lonlat", "words"),
    [
        ((-119.60, 46.5546), "outside the site boundary"),
        # inside obstacle "tank vault 241-A", centre (-80, -20) m local
        (None, "inside obstacle"),
    ],
)
def test_point_off_site_or_on_obstacle_is_bad_input(
    tmp_path: Path, lonlat: tuple[float, float] | None, words: str
) -> None:
    from planner.routing.site import load_site

    data = _mission_dict()
    if lonlat is None:
        lon, lat = load_site(SITE).frame.to_lonlat(-80.0, -20.0)
        lonlat = (float(lon), float(lat))
    data["points"][0]["lon_deg"], data["points"][0]["lat_deg"] = lonlat
    res = RUNNER.invoke(app, ["check", str(_write(tmp_path, data))])
    assert res.exit_code == 2, res.output
    assert words in res.output and "points[0]" in res.output


def test_depth_beyond_the_arm_is_bad_input(tmp_path: Path) -> None:
    data = _mission_dict()
    data["points"][0]["depth_m"] = 0.20
    res = RUNNER.invoke(app, ["check", str(_write(tmp_path, data))])
    assert res.exit_code == 2
    assert "0.140 m" in res.output and "depth_m" in res.output


def test_check_accepts_the_bundled_mission() -> None:
    res = RUNNER.invoke(app, ["check", str(ROOT / "missions" / "auger_3x3.yaml")])
    assert res.exit_code == 0, res.output
    assert "9 points" in res.output


def test_soil_beyond_the_auger_motor(tmp_path: Path) -> None:
    # spindle: E-0642 (assumed), 40 A peak x 0.0836 N·m/A x 50:1 = 167 N·m at the joint
    data = _mission_dict(1)
    data["points"][0]["soil"] = {"torque_Nm": 400.0, "thrust_N": 44.5}
    m = load_mission(_write(tmp_path, data))
    with pytest.raises(InfeasibleError) as exc:
        plan_auger_cycle(m)
    assert exc.value.constraint == "auger_torque" and "A1" in exc.value.where
    plan = plan_mission(m, router=_straight_router)
    assert not plan.feasible
    assert plan.binding_constraint == "auger_torque"
    assert plan.violations[0]["where"] == "point A1"


# ----------------------------------------------------------------------------- scheduler


def _random_matrix(rng: np.random.Generator, n: int) -> np.ndarray:
    P = rng.uniform(0.0, 200.0, (n + 1, 2))
    T = np.linalg.norm(P[:, None] - P[None], axis=2) + rng.uniform(0.0, 20.0, (n + 1, n + 1))
    np.fill_diagonal(T, 0.0)
    return T


@pytest.mark.parametrize("n", [1, 2, 4, 5, 7])
def test_scheduler_exact_matches_brute_force(n: int) -> None:
    rng = np.random.default_rng(100 + n)
    for _ in range(3):
        T = _random_matrix(rng, n)
        for cap in (3, None):
            got = schedule_trips(T, cap, 300.0)
            ref = brute_force_schedule(T, cap, 300.0)
            assert got.method == "exact"
            assert got.cost_s == pytest.approx(ref.cost_s, rel=1e-12)
            # the reported cost is the cost of the reported trips
            assert got.cost_s == pytest.approx(sum(trip_cost(T, t, 300.0) for t in got.trips))


def test_scheduler_heuristic_is_sane() -> None:
    rng = np.random.default_rng(7)
    ratios = []
    for _ in range(4):
        T = _random_matrix(rng, 10)
        exact = schedule_trips(T, 3, 300.0, exact_max_points=10)
        heur = schedule_trips(T, 3, 300.0, exact_max_points=1)
        assert heur.method == "heuristic"
        ratios.append(heur.cost_s / exact.cost_s)
    assert min(ratios) >= 1.0 - 1e-12  # never better than the optimum
    assert max(ratios) <= 1.10  # savings + local search lands within 10 % here
    big = _random_matrix(rng, 60)
    sched = schedule_trips(big, 3, 300.0)
    flat = sorted(i for t in sched.trips for i in t)
    assert flat == list(range(60))  # every point exactly once
    assert max(len(t) for t in sched.trips) <= 3
    assert len(sched.trips) == 20  # a per-trip service time of 300 s fills every trip


def test_viterbi_stop_choice_is_optimal() -> None:
    est = TravelEstimator(9.75, 2.5, 8.6, 10.0, forward_only=False)
    base = (0.0, 0.0, 0.0)
    rng = np.random.default_rng(3)
    cands = [[(30.0 + 5 * k, 10.0 * k, float(h)) for h in rng.uniform(-3, 3, 3)] for k in range(3)]
    picks, cost = choose_stops(base, cands, est)
    best = min(
        est(base, a) + est(a, b) + est(b, c) + est(c, base) for a, b, c in itertools.product(*cands)
    )
    assert cost == pytest.approx(best)
    chosen = [cands[k][p] for k, p in enumerate(picks)]
    assert est(base, chosen[0]) + est(chosen[0], chosen[1]) + est(chosen[1], chosen[2]) + est(
        chosen[2], base
    ) == pytest.approx(best)


# ----------------------------------------------------------------------------- timeline, cache


def test_timeline_refuses_unknown_kinds_and_gaps() -> None:
    tl = Timeline()
    tl.add("drive", 3.0, 0, None, True, "x")
    tl.add("auger", 2.0, 0, "p", True, "y")
    tl.check()
    with pytest.raises(PlannerError):
        tl.add("fly", 1.0, 0, None, True, "z")
    from dataclasses import replace

    tl.activities[1] = replace(tl.activities[1], start_s=3.5)
    with pytest.raises(PlannerError, match="starts at"):
        tl.check()


def test_move_cache_reuses_identical_moves(tmp_path: Path) -> None:
    m = load_mission(_write(tmp_path, _mission_dict(2)))
    from planner.machines import load_arm

    cache = MoveCache(load_arm("auger_arm"), "toppra", verify=False)
    first = plan_auger_cycle(m, "A1", slot=0, cache=cache)
    misses = cache.misses
    assert misses == len(first.moves)  # nothing to reuse inside one cycle
    again = plan_auger_cycle(m, "A2", slot=0, cache=cache)  # same depth and soil as A1
    assert cache.misses == misses and cache.hits == len(again.moves)
    assert all(mv.cache_hit for mv in again.moves)
    # the spindle angle does not enter the dynamics: a cycle from another spindle angle reuses
    # every move, shifted, and starts where it is asked to
    from planner.mission.cycle import auger_geometry, plan_auger_cycle_moves
    from planner.mission.poses import load_mount

    arm = cache.arm
    geom = auger_geometry(arm, m.auger, m.safety, float(load_mount(arm, None, 0.36).origin_m[2]))
    q0 = geom.q_stow + np.array([0.0, 0.0, 7.5])
    shifted = plan_auger_cycle_moves(cache, geom, 0, 0.10, 1.7, 44.5, m.auger, q_start=q0)
    assert cache.misses == misses
    np.testing.assert_allclose(shifted.moves[0].result.trajectory.q[0], q0, atol=1e-9)
    for a, b in itertools.pairwise(shifted.moves):
        np.testing.assert_allclose(a.result.trajectory.q[-1], b.result.trajectory.q[0], atol=1e-6)


def test_auger_cycle_drills_with_the_pitch_and_is_verified(tmp_path: Path) -> None:
    data = _mission_dict(1)
    data["points"][0]["depth_m"] = 0.01  # short drill: a short simulation
    data["planning"]["verify"] = True
    m = load_mission(_write(tmp_path, data))
    cyc = plan_auger_cycle(m)
    kinds = [mv.kind for mv in cyc.moves]
    assert kinds == [
        "arm_move", "arm_move", "thread_tool", "arm_move", "arm_move", "auger", "retract",
        "arm_move", "deposit", "thread_tool", "arm_move",
    ]  # fmt: skip
    drill = cyc.moves[5].result.trajectory
    dq = drill.q[-1] - drill.q[0]
    # 10 mm + 20 mm approach at 5 mm/rev: spindle turns 2π·0.030/0.005 rad
    assert dq[2] == pytest.approx(2 * math.pi * 0.030 / 0.005, rel=1e-9)
    assert dq[1] == pytest.approx(-0.030, abs=1e-12)
    assert cyc.verified, [v.message for mv in cyc.moves for v in mv.result.violations]
    for mv in cyc.moves:
        assert np.all(mv.result.max_voltage_V <= mv.result.voltage_limit_V + 1e-6)


# ----------------------------------------------------------------------------- full plans, CLI


def test_plan_small_mission_json_and_timeline(tmp_path: Path) -> None:
    data = _mission_dict(4)
    m = load_mission(_write(tmp_path, data))
    plan = plan_mission(m, router=_straight_router)
    assert plan.feasible
    plan.timeline.check()
    j = plan.to_json()
    for key in ("feasible", "total_duration_s", "trips", "samples", "activities", "violations"):
        assert key in j
    assert {tuple(sorted(t)) for t in (trip["sample_ids"] for trip in j["trips"])}
    assert all(len(t["sample_ids"]) <= 3 for t in j["trips"])
    assert sorted(s["id"] for s in j["samples"]) == ["A1", "A2", "A3", "B1"]
    for s in j["samples"]:
        assert set(s) >= {"id", "trip", "start_s", "end_s", "depth_m", "verified"}
    acts = j["activities"]
    assert {a["kind"] for a in acts} <= set(KINDS)
    assert acts[0]["start_s"] == 0.0
    for a, b in itertools.pairwise(acts):
        assert b["start_s"] == a["end_s"]  # no gap, no overlap
    assert acts[-1]["end_s"] == pytest.approx(j["total_duration_s"])
    for t in j["trips"]:
        inside = [a for a in acts if a["trip"] == t["index"]]
        assert inside[0]["start_s"] == t["start_s"] and inside[-1]["end_s"] == t["end_s"]
    # identical moves planned once: 4 samples, 3 slots
    assert plan.cache["hits"] > 0
    assert len(plan.moves) == plan.cache["misses"]


def test_outputs_never_half_written(tmp_path: Path) -> None:
    m = load_mission(_write(tmp_path, _mission_dict(1)))
    plan = plan_mission(m, router=_straight_router)
    out = tmp_path / "out"
    write_outputs(plan, out, report=False)
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}

    def boom(stage: str) -> None:
        raise OSError("disk full (simulated)")

    with pytest.raises(OSError):
        write_outputs(plan, out, report=False, _fail_after=boom)
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".out")] == []


def test_cli_plan_writes_outputs_and_exit_codes(tmp_path: Path) -> None:
    data = _mission_dict(1)
    out = tmp_path / "plan"
    res = RUNNER.invoke(app, ["plan", str(_write(tmp_path, data)), "--out", str(out)])
    assert res.exit_code == 0, res.output
    j = json.loads((out / "plan.json").read_text())
    assert j["feasible"] is True and len(j["trips"]) == 1
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and "http" not in html.split("<body>")[1]
    csvs = sorted(p.name for p in (out / "trajectories").iterdir())
    assert any(c.startswith("move_") for c in csvs) and "leg_000.csv" in csvs
    # soil beyond the motor: infeasible, exit 1, plan.json says where and why
    data["points"][0]["soil"] = {"torque_Nm": 400.0, "thrust_N": 44.5}
    res = RUNNER.invoke(app, ["plan", str(_write(tmp_path, data, "bad.yaml")), "--out", str(out)])
    assert res.exit_code == 1, res.output
    j = json.loads((out / "plan.json").read_text())
    assert j["feasible"] is False and j["binding_constraint"] == "auger_torque"
    assert j["violations"][0]["where"] == "point A1"
    # bad input: exit 2, nothing written over the earlier output
    res = RUNNER.invoke(app, ["plan", str(tmp_path / "nope.yaml"), "--out", str(out)])
    assert res.exit_code == 2 and "no such file" in res.output
    assert json.loads((out / "plan.json").read_text())["feasible"] is False


def test_input_error_is_not_a_traceback(tmp_path: Path) -> None:
    res = RUNNER.invoke(app, ["check", str(_write(tmp_path, "- just\n- a list\n"))])
    assert res.exit_code == 2 and "mapping" in res.output
    with pytest.raises(InputError):
        load_mission(tmp_path / "missing.yaml")
