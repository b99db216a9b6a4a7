"""Whole plans (planner.mission.plan): plan.json and the timeline, outputs written whole or not
at all, the report, a move store shared by plans, the stops the router accepts."""

from __future__ import annotations

import itertools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from planner.mission import (
    KINDS,
    Router,
    load_mission,
    plan_mission,
    prepare_mission,
    write_outputs,
)


def test_plan_small_mission_json_and_timeline(
    tmp_path: Path,
    mission_dict: Callable[..., dict[str, Any]],
    write_yaml: Callable[..., Path],
    straight_router: Router,
) -> None:
    data = mission_dict(4)
    m = load_mission(write_yaml(data))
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


def test_outputs_never_half_written(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    mission_dict: Callable[..., dict[str, Any]],
    write_yaml: Callable[..., Path],
    straight_router: Router,
) -> None:
    m = load_mission(write_yaml(mission_dict(1)))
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


def test_report_shows_simulated_currents_and_a_shared_store_replans_nothing(
    tmp_path: Path,
    mission_dict: Callable[..., dict[str, Any]],
    write_yaml: Callable[..., Path],
    straight_router: Router,
) -> None:
    from planner.mission.report import render_report

    data = mission_dict(1)
    data["points"][0]["depth_m"] = 0.01
    data["planning"]["verify"] = True
    m = load_mission(write_yaml(data))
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


def test_stops_the_router_would_refuse_are_dropped(
    tmp_path: Path, mission_dict: Callable[..., dict[str, Any]], write_yaml: Callable[..., Path]
) -> None:
    # A point 0.1 m from where the stop search's outline-to-obstacle margin (0.5 m) and the
    # router's (margin + 0.25 m tracking allowance, circle cover) disagree: 3 of its 12 stops
    # used to be chosen and then no leg could start or end there.
    from planner.machines import load_vehicle
    from planner.mission.legs import routable_stops
    from planner.routing import LocalPose, plan_route, prepare_site

    data = mission_dict(1)
    data["points"][0].update(lon_deg=-119.62635154872312, lat_deg=46.55478485733832)
    prep = prepare_mission(load_mission(write_yaml(data)))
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
