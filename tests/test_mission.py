"""Missions: file validation and errors, scheduler optimality, cycles, cache, timeline, outputs."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from doubles import straight_router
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
    prepare_mission,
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
    plan = plan_mission(m, router=straight_router)
    assert not plan.feasible
    assert plan.binding_constraint == "auger_torque"
    assert plan.violations[0].where == "point A1"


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
    # another slot of the fixture: the horizontal axis does not enter the dynamics, so its
    # vertical moves (down, thread, lift, drill, retract, deposit, unthread) are the slot-1
    # moves shifted; only the 4 moves along the fixture are new
    other = plan_auger_cycle(m, "A2", slot=1, cache=cache)
    new = [mv.label for mv in other.moves if not mv.cache_hit]
    assert new == ["stow to over tool 2", "over the point", "over liner 2", "back to stow"]
    np.testing.assert_allclose(other.moves[1].result.trajectory.q[:, 0], 0.07, atol=1e-12)
    misses = cache.misses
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
    plan = plan_mission(m, router=straight_router)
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


def test_outputs_never_half_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    m = load_mission(_write(tmp_path, _mission_dict(1)))
    plan = plan_mission(m, router=straight_router)
    out = tmp_path / "out"
    write_outputs(plan, out, report=False)
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}

    def boom(*args: object) -> None:
        raise OSError("disk full (simulated)")

    import planner.mission.outputs as outputs

    with monkeypatch.context() as mp:  # the trajectories are written, then plan.json fails
        mp.setattr(outputs, "write_json", boom)
        with pytest.raises(OSError):
            write_outputs(plan, out, report=False)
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


# ----------------------------------------------------------------------------- soil, parallel


def _drill(arm_overrides: dict[str, Any] | None, torque_Nm: float, verify: bool) -> Any:
    """A 10 mm drill from the surface with the seed's thrust, planned alone; (move, steady)."""
    from planner.machines import load_arm
    from planner.mission.cycle import LoadSpec, steady_drilling

    arm = load_arm("auger_arm", arm_overrides)
    surface, depth, pitch = 0.14, 0.010, 0.005
    per_rad = pitch / (2 * math.pi)
    q0 = np.array([0.36, surface, 0.0])
    q1 = np.array([0.36, surface - depth, depth / per_rad])
    load = LoadSpec(torque_Nm, 44.5, surface)
    move = MoveCache(arm, "toppra", verify, 0.1).plan("auger", "drill", q0, q1, 0.0, load=load)
    steady = steady_drilling(
        arm, load, np.array([0.36, surface - 0.007, 0.0]), np.array([0.0, -per_rad, 1.0]), 0.1
    )
    return move, steady


def test_drilling_time_follows_the_soil_torque_where_the_spindle_voltage_binds() -> None:
    # A 24 V supply on the spindle: V_max/Kb = 289 rad/s at the motor, under its 4800 rpm
    # rating, so the voltage binds and the speed under load (V_lim − Ra·i(τ))/(Kb·n) falls
    # with the soil torque: 5.02 rad/s dry (1.7 N·m), 4.96 rad/s rocky (5.1 N·m), seed 8.1.
    over = {"joints.spindle.motor.V_max_V": 24.0}
    dry, dry_ss = _drill(over, 1.7, verify=True)
    rocky, rocky_ss = _drill(over, 5.1, verify=True)
    for mv, ss in ((dry, dry_ss), (rocky, rocky_ss)):
        r = mv.result
        assert r.simulated and r.verified, [v.message for v in r.violations]  # with the loads
        assert r.binding.constraint == "voltage" and r.binding.joint == "spindle"
        assert ss.binding == "voltage"
        # planned speed deep in the soil (7 mm: past the loads' 5 mm ramp) vs the closed form
        tr = r.trajectory
        k = int(np.argmin(np.abs(tr.q[:, 1] - (0.14 - 0.007))))
        assert tr.qd[k, 2] == pytest.approx(ss.spindle_speed_rad_per_s, rel=2e-3)
    assert rocky_ss.spindle_speed_rad_per_s < dry_ss.spindle_speed_rad_per_s * 0.99

    # the extra time is the soil part of the path at the slower speed: at least the 5 mm
    # past the loads' ramp (2π rad of spindle), at most all 10 mm (4π rad) at the full load
    def extra(rad: float) -> float:
        return rad / rocky_ss.spindle_speed_rad_per_s - rad / dry_ss.spindle_speed_rad_per_s

    assert extra(2 * math.pi) * 0.9 < rocky.duration_s - dry.duration_s < extra(4 * math.pi) * 1.1
    # the simulated spindle current grows with the torque
    assert rocky.result.rms_current_A[2] > dry.result.rms_current_A[2]


def test_bundled_spindle_is_speed_bound_so_soil_changes_current_not_time() -> None:
    # The bundled 60 V supply drives the E-0642 past its 4800 rpm rating at up to ~140 N·m,
    # so the rated speed binds: 1.7 and 40 N·m drill in the same time (the batch finding).
    dry, dry_ss = _drill(None, 1.7, verify=False)
    hard, hard_ss = _drill(None, 40.0, verify=False)
    assert dry_ss.binding == hard_ss.binding == "speed"
    assert dry_ss.spindle_speed_rad_per_s == pytest.approx(4800 * 2 * math.pi / 60 / 50)
    assert hard.duration_s == pytest.approx(dry.duration_s, abs=2e-3)
    assert hard_ss.spindle_current_A > 4 * dry_ss.spindle_current_A


def test_soil_torque_beyond_the_spindle_current_limit_is_infeasible(tmp_path: Path) -> None:
    from planner.mission.cycle import check_auger_motor

    m = load_mission(_write(tmp_path, _mission_dict(1)))
    prep = prepare_mission(m)
    assert prep.auger is not None
    ok = check_auger_motor(prep.arm, prep.auger, m.auger, 140.0, 44.5, 0.1, "point A1")
    # (I_lim·Km − friction)·n: 35.9 A (40 A less 10 % and the feedback reserve) x 0.0836 N·m/A
    assert ok.max_torque_Nm == pytest.approx((35.9 * 0.08361 - 0.12) * 50, rel=0.01)
    with pytest.raises(InfeasibleError) as exc:
        check_auger_motor(prep.arm, prep.auger, m.auger, 150.0, 44.5, 0.1, "point A1")
    assert exc.value.constraint == "auger_torque" and exc.value.where == "point A1"
    assert "144" in exc.value.message  # says how much the spindle can drill


def test_parallel_planning_gives_the_serial_plan() -> None:
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    from planner.machines import load_arm
    from planner.mission.cycle import MoveRequest

    arm = load_arm("auger_arm")
    reqs = [
        MoveRequest("arm_move", f"m{k}", np.array([0.0, 0.33, 0.0]), np.array([0.0, z, 0.0]), p)
        for k, (z, p) in enumerate([(0.27, 0.0), (0.25, 0.0), (0.27, 0.3), (0.30, 0.3)])
    ]
    serial = MoveCache(arm)
    serial.prefetch(reqs)
    parallel = MoveCache(arm)
    with ProcessPoolExecutor(2, mp_context=get_context("fork")) as pool:
        parallel.prefetch(reqs, pool)
    for r in reqs:
        a, b = serial.plan_request(r), parallel.plan_request(r)
        assert a.cache_key == b.cache_key and not b.cache_hit
        assert a.result.verified and b.result.verified
        np.testing.assert_array_equal(a.result.trajectory.q, b.result.trajectory.q)
        np.testing.assert_array_equal(a.result.max_current_A, b.result.max_current_A)
        assert a.simulation is not None and b.simulation is not None
        np.testing.assert_array_equal(a.simulation.current_abs_A, b.simulation.current_abs_A)
        # the downsampled trace keeps the simulation's peaks
        np.testing.assert_array_equal(
            np.max(b.simulation.current_abs_A, axis=0), b.result.max_current_A
        )
        np.testing.assert_array_equal(
            np.max(np.abs(b.simulation.voltage_V), axis=0), b.result.max_voltage_V
        )
    assert serial.misses == parallel.misses == len(reqs)


def test_report_shows_simulated_currents_and_a_shared_store_replans_nothing(
    tmp_path: Path,
) -> None:
    from planner.mission.report import render_report

    data = _mission_dict(1)
    data["points"][0]["depth_m"] = 0.01
    data["planning"]["verify"] = True
    m = load_mission(_write(tmp_path, data))
    store: dict[str, Any] = {}
    plan = plan_mission(m, router=straight_router, workers=1, move_store=store)
    assert plan.verified
    page = render_report(plan)
    assert "forward simulation (1 kHz controller with the soil loads)" in page
    assert len(page) < 600_000  # self-contained, small: downsampled traces in PNGs
    s = plan.to_json()["samples"][0]
    assert s["drill"]["binding"] == "speed" and s["drill"]["torque_Nm"] == 1.7
    again = plan_mission(m, router=straight_router, workers=1, move_store=store)
    assert again.cache["misses"] == 0 and again.stage_time_s["arm_moves"] == 0.0
    assert again.total_duration_s == plan.total_duration_s


def test_stops_the_router_would_refuse_are_dropped(tmp_path: Path) -> None:
    # A point 0.1 m from where the stop search's outline-to-obstacle margin (0.5 m) and the
    # router's (margin + 0.25 m tracking allowance, circle cover) disagree: 3 of its 12 stops
    # used to be chosen and then no leg could start or end there.
    from planner.machines import load_vehicle
    from planner.mission.legs import routable_stops
    from planner.routing import LocalPose, plan_route, prepare_site

    data = _mission_dict(1)
    data["points"][0].update(lon_deg=-119.62635154872312, lat_deg=46.55478485733832)
    prep = prepare_mission(load_mission(_write(tmp_path, data)))
    ctx = prepare_site(prep.site, prep.terrain)
    before = prep.stops[0].candidates
    after = routable_stops(prep, ctx)[0]
    dropped = [c for c in before if c not in after.candidates]
    assert len(before) == 12 and len(dropped) == after.refused["router (footprint)"] == 3
    for c in dropped:  # the router itself refuses each as a start
        res = plan_route(
            ctx, LocalPose(*c.pose), LocalPose(*prep.base_pose), load_vehicle("guide_vehicle"),
            payload_kg=50.0, max_iterations=1, simulate=False,
        )  # fmt: skip
        assert not res.feasible and res.violations[0].constraint == "footprint"
        assert res.violations[0].where == "start"


def test_demo_command_plans_the_bundled_mission_into_out_demo(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The wiring of `planner demo` (make demo): the bundled mission, out/demo/, the summary.
    # Planning is made quick here (no verification, straight legs); the benchmark plans it
    # in full.
    import planner.cli.mission_cmd as cmd

    seen: list[Any] = []

    def quick(mission: Any, workers: int | None = None) -> Any:
        seen.append(mission)
        fast = mission.model_copy(
            update={"planning": mission.planning.model_copy(update={"verify": False})}
        )
        return plan_mission(fast, router=straight_router, workers=workers)

    monkeypatch.setattr(cmd, "plan_mission", quick)
    monkeypatch.chdir(tmp_path)
    res = RUNNER.invoke(app, ["demo"])
    assert res.exit_code == 0, res.output
    assert seen[0].name == "hanford_200w_auger_3x3" and len(seen[0].points) == 9
    assert "feasible" in res.output and "3 trips, 9 samples" in res.output
    assert "out/demo/report.html" in res.output
    j = json.loads((tmp_path / "out" / "demo" / "plan.json").read_text())
    assert j["feasible"] and len(j["samples"]) == 9
