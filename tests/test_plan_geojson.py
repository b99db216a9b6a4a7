"""plan.geojson and the figures of merit from a mission plan (the library pieces the mission
stage calls): the GeoJSON opens with pyogrio and shapely and its legs are the leg CSVs' paths;
samples per hour and time by activity add up to the plan's own totals.

Planned quickly here (straight-line legs, no verification): the geometry, not the planning, is
under test; the full plan is exercised by the mission tests and the browser test."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pyogrio
import pyogrio.raw
import pytest
import shapely

from planner.gis import write_plan_geojson
from planner.machines import repo_root
from planner.mission import load_mission, plan_mission, write_outputs
from planner.mission.geo import plan_geometry
from planner.mission.merit import figures_of_merit, figures_of_merit_of
from planner.mission.plan import MissionPlan

MISSION = repo_root() / "missions" / "auger_3x3.yaml"


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> tuple[MissionPlan, Path]:
    m = load_mission(MISSION)
    m = m.model_copy(update={"planning": m.planning.model_copy(update={"verify": False})})
    plan = plan_mission(m, workers=1)  # real routes: the leg CSVs are what users get
    out = tmp_path_factory.mktemp("plan") / "out"
    write_outputs(plan, out, report=False)
    return plan, out


def test_plan_geojson_legs_match_the_leg_csvs(planned: tuple[MissionPlan, Path]) -> None:
    plan, out = planned
    path = out / "plan.geojson"  # written by write_outputs
    again = write_plan_geojson(plan_geometry(plan), out.parent / "plan.geojson")
    assert json.loads(again.read_text()) == json.loads(path.read_text())
    meta, _fid, wkb, fields = pyogrio.raw.read(path)
    cols = dict(zip(meta["fields"], fields, strict=True))
    geoms = shapely.from_wkb(wkb)
    layer = list(cols["layer"])
    legs = [(g, i) for i, (g, lay) in enumerate(zip(geoms, layer, strict=True)) if lay == "leg"]
    assert len(legs) == len(plan.legs)
    for (g, i), leg in zip(legs, plan.legs, strict=True):
        with (out / "trajectories" / f"leg_{leg.index:03d}.csv").open() as fh:
            rows = list(csv.DictReader(fh))
        assert float(rows[0]["t_s"]) == 0.0  # every leg CSV starts at t = 0
        want = np.array([[float(r["lon_deg"]), float(r["lat_deg"])] for r in rows])
        # the row at t = 0 stands where the path starts (steering set before moving off)
        keep = np.r_[True, np.any(np.diff(want, axis=0) != 0.0, axis=1)]
        want = want[keep]
        assert g.geom_type == "LineString"
        assert np.allclose(np.asarray(g.coords), want, rtol=0, atol=2e-8)  # CSV keeps 1e-8
        assert cols["trip"][i] == leg.trip + 1
        assert cols["duration_s"][i] == pytest.approx(leg.duration_s)
    samples = [i for i, lay in enumerate(layer) if lay == "sample"]
    assert sorted(cols["name"][i] for i in samples) == sorted(p.id for p in plan.mission.points)
    for i in samples:
        p = next(p for p in plan.mission.points if p.id == cols["name"][i])
        assert (geoms[i].x, geoms[i].y) == pytest.approx((p.lon_deg, p.lat_deg), abs=1e-8)
        assert 1 <= cols["trip"][i] <= len(plan.trips)
    stops = [i for i, lay in enumerate(layer) if lay == "stop"]
    assert len(stops) == len(plan.stops)
    assert all(0.0 <= cols["heading_deg"][i] < 360.0 for i in stops)
    (radio,) = [i for i, lay in enumerate(layer) if lay == "radio_range"]
    assert geoms[radio].contains(
        shapely.Point(plan.mission.base.lon_deg, plan.mission.base.lat_deg)
    )
    assert pyogrio.read_info(path)["features"] == len(json.loads(path.read_text())["features"])


def test_figures_of_merit_add_up(planned: tuple[MissionPlan, Path]) -> None:
    plan, _ = planned
    fom = figures_of_merit_of(plan)
    assert fom.samples == 9
    assert fom.samples_per_hour == pytest.approx(9 / (plan.total_duration_s / 3600.0))
    # the timeline is contiguous: the kinds' times add up to the mission time
    assert sum(fom.time_by_kind_s.values()) == pytest.approx(plan.total_duration_s, rel=1e-9)
    assert sum(fom.share_by_kind.values()) == pytest.approx(1.0, rel=1e-9)
    assert fom.time_by_kind_s["unload"] > 0 and fom.time_by_kind_s["drive"] > 0
    assert "samples/h" in fom.headline() and json.dumps(fom.to_json())


def test_figures_of_merit_by_hand() -> None:
    fom = figures_of_merit([("drive", 1800.0), ("unload", 1440.0), ("drive", 360.0)], 12, 3600.0,
                           ("drive", "arm_move", "unload"))  # fmt: skip
    assert fom.samples_per_hour == 12.0
    assert list(fom.time_by_kind_s) == ["drive", "arm_move", "unload"]
    assert fom.share_by_kind == {"drive": 0.6, "arm_move": 0.0, "unload": 0.4}
    assert fom.headline() == "12.0 samples/h; drive 60 %, unload 40 %"
    assert figures_of_merit([], 0, 0.0).samples_per_hour == 0.0
    with pytest.raises(ValueError):
        figures_of_merit([("drive", -1.0)], 1, 10.0)


def test_figures_written_and_foreign_files_kept(
    planned: tuple[MissionPlan, Path], tmp_path: Path
) -> None:
    from planner.errors import InputError
    from planner.mission.figures import write_figures

    plan, _ = planned
    written = write_figures(plan, tmp_path / "fig")
    names = [p.name for p in written]
    assert names[:2] == ["map.png", "gantt.png"]
    for p in written:
        assert p.read_bytes().startswith(b"\x89PNG") and p.stat().st_size > 5_000
    assert write_figures(plan, tmp_path / "fig") == written  # ours: rewritten
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "gantt.png").write_bytes(b"my own chart")
    with pytest.raises(InputError, match="not written by planner"):
        write_figures(plan, tmp_path / "mine")
    assert (tmp_path / "mine" / "gantt.png").read_bytes() == b"my own chart"
    assert not (tmp_path / "mine" / "map.png").exists()
