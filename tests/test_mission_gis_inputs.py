"""Mission files that read their points from GIS files (``points: {file}``) and declare the
vertical unit of their DEM (``site.terrain: {file, vertical_unit}``).

Acceptance (issue 14): the bundled auger mission with its points in a GeoJSON file, and in a
CSV file, plans identically to its inline twin. Planned with verification off and the
straight-line stand-in router (routing and verification have their own tests; what is under
test is that the file points reach the planner exactly as typed-in ones).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from doubles import route_straight
from typer.testing import CliRunner

from planner.cli.main import app
from planner.machines import repo_root
from planner.mission import MissionError, load_mission, plan_mission, prepare_mission
from planner.mission.schema import TerrainFile, VerticalUnit
from planner.routing.terrain import VERTICAL_UNITS

MISSIONS = repo_root() / "missions"
RUNNER = CliRunner()
# wall clock and the work the planner did to get there: not part of what is planned
TIMING = {"stage_time_s"}


def _inline_tree() -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load((MISSIONS / "auger_3x3.yaml").read_text())
    for k in ("map", "terrain"):
        data["site"][k] = str(MISSIONS / data["site"][k])
    data["planning"]["verify"] = False
    return data


def _write_mission(folder: Path, data: dict[str, Any], name: str = "mission.yaml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return p


def _soil_props(soil: object) -> dict[str, Any]:
    if isinstance(soil, dict):
        return {"soil_torque_Nm": soil["torque_Nm"], "soil_thrust_N": soil["thrust_N"]}
    return {"soil": soil}


def _write_geojson(path: Path, points: list[dict[str, Any]]) -> Path:
    features = [
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [p["lon_deg"], p["lat_deg"]]},
            "properties": {"id": p["id"], "depth_m": p["depth_m"], **_soil_props(p["soil"])},
        }
        for p in points
    ]
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return path


def _write_csv(path: Path, points: list[dict[str, Any]]) -> Path:
    cols = ["id", "lon_deg", "lat_deg", "depth_m", "soil", "soil_torque_Nm", "soil_thrust_N"]
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, cols)
        w.writeheader()
        for p in points:
            # repr: the shortest text that reads back as the same float
            row = {k: repr(v) if isinstance(v, float) else v for k, v in p.items() if k in cols}
            row.update(
                {k: repr(float(v)) for k, v in _soil_props(p["soil"]).items() if k != "soil"}
            )
            if isinstance(p["soil"], dict):
                row.pop("soil", None)
            w.writerow(row)
    return path


def _plan_doc(mission_path: Path) -> dict[str, Any]:
    plan = plan_mission(load_mission(mission_path), router=route_straight, workers=1)
    doc = plan.to_json()
    return {k: v for k, v in doc.items() if k not in TIMING}


@pytest.fixture(scope="module")
def inline_doc(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    folder = tmp_path_factory.mktemp("inline")
    return _plan_doc(_write_mission(folder, _inline_tree()))


@pytest.mark.parametrize("kind", ["geojson", "csv"])
def test_points_from_a_file_plan_like_the_inline_twin(
    kind: str, inline_doc: dict[str, Any], tmp_path: Path
) -> None:
    data = _inline_tree()
    points = data["points"]
    writer = _write_geojson if kind == "geojson" else _write_csv
    (tmp_path / "pts").mkdir()
    writer(tmp_path / "pts" / f"samples.{kind}", points)
    data["points"] = {"file": f"pts/samples.{kind}"}  # relative to the mission file
    path = _write_mission(tmp_path, data)
    m = load_mission(path)
    twin = load_mission(_write_mission(tmp_path, _inline_tree(), "twin.yaml"))
    assert m.points == twin.points
    doc = _plan_doc(path)
    assert doc == inline_doc


def test_points_file_defaults_fill_what_the_features_lack(tmp_path: Path) -> None:
    data = _inline_tree()
    bare = [
        {"id": p["id"], "lon_deg": p["lon_deg"], "lat_deg": p["lat_deg"]} for p in data["points"]
    ]
    path = tmp_path / "bare.csv"
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, ["id", "lon_deg", "lat_deg"])
        w.writeheader()
        w.writerows({k: repr(v) if isinstance(v, float) else v for k, v in p.items()} for p in bare)
    data["points"] = {"file": "bare.csv", "depth_m": 0.12, "soil": "rocky"}
    m = load_mission(_write_mission(tmp_path, data))
    assert all(p.depth_m == 0.12 and p.soil == "rocky" for p in m.points)
    assert [(p.lon_deg, p.lat_deg) for p in m.points] == [
        (p["lon_deg"], p["lat_deg"]) for p in bare
    ]


def test_overrides_address_file_points_by_id(tmp_path: Path) -> None:
    data = _inline_tree()
    _write_geojson(tmp_path / "s.geojson", data["points"])
    data["points"] = {"file": "s.geojson"}
    m = load_mission(_write_mission(tmp_path, data), {"points.B2.depth_m": 0.05})
    assert next(p for p in m.points if p.id == "B2").depth_m == 0.05


def test_a_bad_feature_is_named_with_its_file(tmp_path: Path) -> None:
    data = _inline_tree()
    pts = [dict(p) for p in data["points"]]
    pts[4]["depth_m"] = "deep"  # B2
    _write_geojson(tmp_path / "bad.geojson", pts)
    data["points"] = {"file": "bad.geojson"}
    path = _write_mission(tmp_path, data)
    with pytest.raises(MissionError) as exc:
        load_mission(path)
    text = str(exc.value)
    assert str(path) in text and "bad.geojson" in text and "B2" in text and "depth_m" in text
    assert exc.value.field == "points"
    res = RUNNER.invoke(app, ["check", str(path)])
    assert res.exit_code == 2 and "bad.geojson" in res.output and "B2" in res.output
    assert "Traceback" not in res.output


def test_a_point_out_of_range_in_a_file_is_refused_like_an_inline_one(tmp_path: Path) -> None:
    data = _inline_tree()
    pts = [dict(p) for p in data["points"]]
    pts[0]["depth_m"] = 3.0  # the schema's bound (le 1.0), not the file reader's
    _write_csv(tmp_path / "deep.csv", pts)
    data["points"] = {"file": "deep.csv"}
    with pytest.raises(MissionError) as exc:
        load_mission(_write_mission(tmp_path, data))
    assert "points" in str(exc.value) and "depth_m" in str(exc.value)


def test_missing_points_file_and_unknown_key(tmp_path: Path) -> None:
    data = _inline_tree()
    data["points"] = {"file": "nowhere.geojson"}
    with pytest.raises(MissionError, match=r"nowhere\.geojson"):
        load_mission(_write_mission(tmp_path, data))
    data["points"] = {"file": "nowhere.geojson", "colour": "red"}
    with pytest.raises(MissionError, match=r"points: expected \{file"):
        load_mission(_write_mission(tmp_path, data))


# --------------------------------------------------------------------------- terrain


def test_terrain_with_a_declared_vertical_unit(tmp_path: Path) -> None:
    data = _inline_tree()
    data["points"] = data["points"][:1]
    plain_m = load_mission(_write_mission(tmp_path, data, "m.yaml"))
    assert plain_m.site.terrain_vertical_unit is None  # the plain string form still works
    plain = prepare_mission(plain_m).terrain
    for suffix in (".asc", ".prj"):  # a relative file: relative to the mission file
        src = Path(data["site"]["terrain"]).with_suffix(suffix)
        (tmp_path / "dem").mkdir(exist_ok=True)
        (tmp_path / "dem" / src.name).write_bytes(src.read_bytes())
    dem = tmp_path / "dem" / Path(data["site"]["terrain"]).name
    data["site"]["terrain"] = {"file": f"dem/{dem.name}", "vertical_unit": "ft"}
    m = load_mission(_write_mission(tmp_path, data, "ft.yaml"))
    assert isinstance(m.site.terrain, TerrainFile)
    assert m.site.terrain_file == str(dem.resolve()) and m.site.terrain_vertical_unit == "ft"
    ft = prepare_mission(m).terrain
    assert ft.vertical_unit == "ft"
    ok = np.isfinite(plain.z_m) & np.isfinite(ft.z_m)
    assert ok.any() and np.ptp(plain.z_m[ok]) > 0.1
    assert np.allclose(ft.z_m[ok], 0.3048 * plain.z_m[ok], rtol=1e-9, atol=1e-9)


def test_terrain_unit_unknown_is_refused_at_its_field(tmp_path: Path) -> None:
    data = _inline_tree()
    data["site"]["terrain"] = {"file": data["site"]["terrain"], "vertical_unit": "furlong"}
    with pytest.raises(MissionError) as exc:
        load_mission(_write_mission(tmp_path, data))
    assert "site.terrain" in exc.value.field


def test_schema_units_are_the_terrain_readers() -> None:
    assert set(VerticalUnit.__args__) == set(VERTICAL_UNITS)  # type: ignore[attr-defined]
