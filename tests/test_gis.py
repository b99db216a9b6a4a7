"""GIS in and out: sample points from GeoJSON, CSV, GeoPackage and shapefile (written here with
pyogrio, in WGS84 and in UTM), errors that name the feature, and plan / route GeoJSON read back
with pyogrio and shapely (the readers QGIS uses: GDAL/OGR and GEOS)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pyogrio
import pyogrio.raw
import pytest
import shapely
import yaml
from pyproj import Geod, Transformer
from shapely.geometry import LineString, Point, shape
from typer.testing import CliRunner

from planner.cli.main import app
from planner.gis import (
    LegLine,
    PlanGeometry,
    PointsFileError,
    RadioRange,
    SamplePointOut,
    StopPoint,
    ZoneOut,
    circle_lonlat,
    plan_geojson,
    read_points,
    write_plan_geojson,
)
from planner.machines import repo_root
from planner.mission.schema import SamplePoint
from planner.routing.geojson import site_zones
from planner.routing.site import load_site

ROOT = repo_root()
MISSION = ROOT / "missions" / "auger_3x3.yaml"
SITE = ROOT / "missions" / "sites" / "hanford_200w.geojson"


@pytest.fixture(scope="module")
def inline_points() -> list[dict[str, Any]]:
    pts: list[dict[str, Any]] = yaml.safe_load(MISSION.read_text())["points"]
    return pts


def _soil_columns(soil: Any) -> dict[str, Any]:
    if isinstance(soil, dict):
        return {"soil_torque_Nm": soil["torque_Nm"], "soil_thrust_N": soil["thrust_N"]}
    return {"soil": soil}


def _write_geojson(path: Path, pts: list[dict[str, Any]], **extra: Any) -> Path:
    feats = []
    for p in pts:
        props = {"id": p["id"], "depth_m": p["depth_m"], **_soil_columns(p["soil"])}
        feats.append(
            {
                "type": "Feature",
                "properties": props,
                "geometry": {"type": "Point", "coordinates": [p["lon_deg"], p["lat_deg"]]},
            }
        )
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats, **extra}))
    return path


def _write_csv(path: Path, pts: list[dict[str, Any]], delimiter: str = ",") -> Path:
    cols = ["id", "lon_deg", "lat_deg", "depth_m", "soil", "soil_torque_Nm", "soil_thrust_N"]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh, delimiter=delimiter)
        w.writerow(cols)
        for p in pts:
            row = {**{k: v for k, v in p.items() if k != "soil"}, **_soil_columns(p["soil"])}
            w.writerow(["" if row.get(c) is None else repr(row[c]) if isinstance(row.get(c), float)
                        else row.get(c, "") for c in cols])  # fmt: skip
    return path


def _write_ogr(path: Path, pts: list[dict[str, Any]], driver: str, epsg: int) -> Path:
    lon = np.array([p["lon_deg"] for p in pts])
    lat = np.array([p["lat_deg"] for p in pts])
    if epsg != 4326:
        x, y = Transformer.from_crs("EPSG:4326", f"EPSG:{epsg}", always_xy=True).transform(lon, lat)
    else:
        x, y = lon, lat
    geoms = shapely.to_wkb(shapely.points(np.column_stack([x, y])))
    soil = [p["soil"] if isinstance(p["soil"], str) else None for p in pts]
    torque = [p["soil"]["torque_Nm"] if isinstance(p["soil"], dict) else np.nan for p in pts]
    thrust = [p["soil"]["thrust_N"] if isinstance(p["soil"], dict) else np.nan for p in pts]
    fields = ["id", "depth_m", "soil", "soil_torque_Nm", "soil_thrust_N"]
    data = [
        np.array([p["id"] for p in pts], dtype=object),
        np.array([p["depth_m"] for p in pts]),
        np.array(soil, dtype=object),
        np.array(torque),
        np.array(thrust),
    ]
    pyogrio.raw.write(
        path, geoms, data, fields, driver=driver, geometry_type="Point", crs=f"EPSG:{epsg}"
    )
    return path


def _same_as_inline(records: list[Any], inline: list[dict[str, Any]], tol_deg: float) -> None:
    assert [r.id for r in records] == [p["id"] for p in inline]
    for r, p in zip(records, inline, strict=True):
        got = SamplePoint.model_validate(r.as_mission_point())
        want = SamplePoint.model_validate(p)
        assert got.lon_deg == pytest.approx(want.lon_deg, abs=tol_deg)
        assert got.lat_deg == pytest.approx(want.lat_deg, abs=tol_deg)
        assert got.model_copy(update={"lon_deg": 0.0, "lat_deg": 0.0}) == want.model_copy(
            update={"lon_deg": 0.0, "lat_deg": 0.0}
        )


# ----------------------------------------------------------------------------- points in


def test_geojson_and_csv_points_equal_the_inline_mission_points(
    tmp_path: Path, inline_points: list[dict[str, Any]]
) -> None:
    gj = read_points(_write_geojson(tmp_path / "p.geojson", inline_points))
    _same_as_inline(gj, inline_points, 0.0)  # the same float, bit for bit
    for delim in (",", ";", "\t"):
        rows = read_points(_write_csv(tmp_path / f"p{ord(delim)}.csv", inline_points, delim))
        _same_as_inline(rows, inline_points, 0.0)


@pytest.mark.filterwarnings("ignore:Normalized/laundered field name")  # the DBF's 10 characters
@pytest.mark.parametrize(
    ("name", "driver", "epsg"),
    [
        ("p.gpkg", "GPKG", 4326),
        ("utm.gpkg", "GPKG", 32611),  # UTM zone 11N (Hanford): reprojected to WGS84
        ("p.shp", "ESRI Shapefile", 4326),
        ("utm.shp", "ESRI Shapefile", 32611),
    ],
)
def test_ogr_points_in_any_crs(
    tmp_path: Path, inline_points: list[dict[str, Any]], name: str, driver: str, epsg: int
) -> None:
    path = _write_ogr(tmp_path / name, inline_points, driver, epsg)
    # 1e-9 deg ≈ 0.1 mm: the UTM round trip, nothing more
    _same_as_inline(read_points(path), inline_points, 1e-9)


def test_geojson_2008_crs_member_is_honoured(
    tmp_path: Path, inline_points: list[dict[str, Any]]
) -> None:
    tr = Transformer.from_crs("EPSG:4326", "EPSG:32611", always_xy=True)
    utm = [
        {**p, "lon_deg": x, "lat_deg": y}
        for p in inline_points
        for x, y in [tr.transform(p["lon_deg"], p["lat_deg"])]
    ]
    crs = {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32611"}}
    path = _write_geojson(tmp_path / "utm.geojson", utm, crs=crs)
    _same_as_inline(read_points(path), inline_points, 1e-9)


def _collection(*features: dict[str, Any]) -> dict[str, Any]:
    return {"type": "FeatureCollection", "features": list(features)}


def _pt(pid: Any, lon: Any = -119.6266, lat: Any = 46.5546, **props: Any) -> dict[str, Any]:
    return {
        "type": "Feature",
        "properties": {"id": pid, **props},
        "geometry": {"type": "Point", "coordinates": [lon, lat]},
    }


@pytest.mark.parametrize(
    ("doc", "words"),
    [
        (
            _collection(
                _pt("A1"),
                {
                    "type": "Feature",
                    "properties": {"id": "Z"},
                    "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [1, 0], [0, 1]]]},
                },
            ),
            ["feature #1 (id Z)", "Polygon, not a Point"],
        ),
        (_collection(_pt("A1"), _pt(None)), ["feature #1", "has no id"]),
        (_collection(_pt("A1"), _pt("A1")), ["feature #1 (id A1)", "repeats feature #0"]),
        (_collection(_pt("A 1")), ["id 'A 1' is not a valid point id"]),
        (_collection(_pt("A1", soil="mud")), ["(id A1)", "soil 'mud' is unknown", "rocky"]),
        (_collection(_pt("A1", depth_m="deep")), ["(id A1)", "depth_m 'deep' is not a number"]),
        (_collection(_pt("A1", depth_m=-0.1)), ["depth_m -0.1 must be > 0"]),
        (_collection(_pt("A1", lon=46.55, lat=-119.6)), ["not a WGS84 position", "lon first"]),
        (_collection(_pt("A1", soil_torque_Nm=2.0)), ["soil_torque_Nm and soil_thrust_N"]),
        (_collection(), ["no features"]),
        ({"type": "Point", "coordinates": [0, 0]}, ["not a FeatureCollection"]),
    ],
)
def test_bad_geojson_points_name_file_and_feature(
    tmp_path: Path, doc: dict[str, Any], words: list[str]
) -> None:
    path = tmp_path / "bad.geojson"
    path.write_text(json.dumps(doc))
    with pytest.raises(PointsFileError) as err:
        read_points(path)
    msg = str(err.value)
    assert str(path) in msg
    for w in words:
        assert w in msg, msg


def test_bad_csv_and_files(tmp_path: Path) -> None:
    p = tmp_path / "a.csv"
    p.write_text("name,x_east,y_north\nA1,1,2\n")
    with pytest.raises(PointsFileError, match="lack id, lon_deg or lat_deg"):
        read_points(p)
    p.write_text("id,lon_deg,lat_deg,depth_m\nA1,-119.6,46.5,0.1\nA2,-119.6,north,0.1\n")
    with pytest.raises(PointsFileError, match=r"row 3 \(id A2\): latitude 'north' is not a number"):
        read_points(p)
    with pytest.raises(PointsFileError, match="no such file"):
        read_points(tmp_path / "missing.geojson")
    (tmp_path / "junk.gpkg").write_bytes(b"not a geopackage")
    with pytest.raises(PointsFileError, match="cannot read with OGR"):
        read_points(tmp_path / "junk.gpkg")
    (tmp_path / "j.geojson").write_text("{ nope")
    with pytest.raises(PointsFileError, match="not JSON"):
        read_points(tmp_path / "j.geojson")


def test_ogr_polygon_layer_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "zones.gpkg"
    poly = shapely.to_wkb(np.array([shapely.box(-119.63, 46.55, -119.62, 46.56)]))
    pyogrio.raw.write(
        path, poly, [np.array(["Z1"], dtype=object)], ["id"], driver="GPKG",
        geometry_type="Polygon", crs="EPSG:4326",
    )  # fmt: skip
    with pytest.raises(PointsFileError, match=r"feature #0 \(id Z1\): geometry is a Polygon"):
        read_points(path)


# ----------------------------------------------------------------------------- GeoJSON out


def _geometry() -> PlanGeometry:
    site = load_site(SITE)
    leg1 = [(-119.6271, 46.5538), (-119.6268, 46.5542), (-119.6266, 46.5546)]
    leg2 = [(-119.6266, 46.5546), (-119.6271, 46.5538)]
    return PlanGeometry(
        name="test plan",
        legs=[
            LegLine(1, "base->A1", leg1, 41.5, 60.2, 0.0, 0),
            LegLine(1, "A1->base", leg2, 40.0, 95.0, 300.0, 1),
        ],
        stops=[StopPoint("A1", -119.6266, 46.5546, 87.5, 1, ("A1",), 41.5, 290.0)],
        samples=[SamplePointOut("A1", -119.626621, 46.5546352, 0.1, "dry_normal", 1, 120.0)],
        zones=site_zones(site),
        radio=RadioRange(-119.6271, 46.5538, 1609.344, "radio"),
    )


def test_plan_geojson_reads_back_with_pyogrio_and_shapely(tmp_path: Path) -> None:
    geom = _geometry()
    path = write_plan_geojson(geom, tmp_path / "plan.geojson")
    doc = json.loads(path.read_text())
    assert doc["type"] == "FeatureCollection"
    layers = [f["properties"]["layer"] for f in doc["features"]]
    assert layers.count("leg") == 2 and layers.count("stop") == 1 and layers.count("sample") == 1
    assert layers.count("radio_range") == 1 and layers.count("zone") == len(geom.zones)
    # OGR (QGIS's reader) sees every feature, in WGS84, with typed columns
    info = pyogrio.read_info(path)
    assert info["features"] == len(doc["features"])
    assert "4326" in str(info["crs"])
    meta, _fid, wkb, fields = pyogrio.raw.read(path)
    cols = dict(zip(meta["fields"], fields, strict=True))
    geoms = shapely.from_wkb(wkb)
    legs = [g for g, lay in zip(geoms, cols["layer"], strict=True) if lay == "leg"]
    for g, want in zip(legs, geom.legs, strict=True):
        assert g.geom_type == "LineString"
        assert np.allclose(np.asarray(g.coords), np.asarray(want.lonlat), atol=1e-8, rtol=0)
    trips = [t for t, lay in zip(cols["trip"], cols["layer"], strict=True) if lay == "leg"]
    assert list(trips) == [1, 1]
    durations = [
        d for d, lay in zip(cols["duration_s"], cols["layer"], strict=True) if lay == "leg"
    ]
    assert list(durations) == [41.5, 40.0]
    heading = [
        h for h, lay in zip(cols["heading_deg"], cols["layer"], strict=True) if lay == "stop"
    ]
    assert list(heading) == [87.5]
    # RFC 7946: polygons valid, exterior rings anticlockwise, lon/lat in range
    for f in doc["features"]:
        g = shape(f["geometry"])
        assert g.is_valid, f["properties"]
        if g.geom_type == "Polygon":
            assert g.exterior.is_ccw
        xy = np.asarray(shapely.get_coordinates(g))
        assert np.all(np.abs(xy[:, 0]) <= 180) and np.all(np.abs(xy[:, 1]) <= 90)
    # the site's zones survive the round trip: back in the local frame, the same polygons
    site = load_site(SITE)
    for f in doc["features"]:
        if f["properties"].get("kind") != "boundary":
            continue
        ll = np.asarray(shape(f["geometry"]).exterior.coords)
        x, y = site.frame.to_local(ll[:, 0], ll[:, 1])
        back = shapely.Polygon(np.column_stack([x, y]))
        assert back.symmetric_difference(site.boundary).area < 1e-3  # m², of ~3e5 m²


def test_radio_circle_is_geodesic() -> None:
    lon0, lat0, r = -119.6271, 46.5538, 1609.344
    ring = circle_lonlat(lon0, lat0, r, n=90)
    assert ring[0] == ring[-1] and len(ring) == 91
    geod = Geod(ellps="WGS84")
    lons, lats = np.array(ring)[:, 0], np.array(ring)[:, 1]
    _, _, dist = geod.inv(np.full(lons.size, lon0), np.full(lons.size, lat0), lons, lats)
    assert np.allclose(dist, r, rtol=0, atol=1e-6)
    assert shapely.Polygon(ring).exterior.is_ccw
    assert shapely.Polygon(ring).contains(Point(lon0, lat0))
    with pytest.raises(ValueError):
        circle_lonlat(lon0, lat0, -1.0)


def test_leg_with_one_point_is_a_caller_bug() -> None:
    with pytest.raises(ValueError, match="needs 2"):
        plan_geojson(PlanGeometry(legs=[LegLine(1, "x", [(0.0, 0.0)], 1.0, 0.0)]))


def test_zone_holes_are_clockwise() -> None:
    outer = [(0.0, 0.0), (0.0, 1.0), (1.0, 1.0), (1.0, 0.0), (0.0, 0.0)]  # clockwise as given
    hole = [(0.2, 0.2), (0.8, 0.2), (0.8, 0.8), (0.2, 0.8), (0.2, 0.2)]  # anticlockwise
    doc = plan_geojson(PlanGeometry(zones=[ZoneOut("hazard", "h", [[outer, hole]], 2.0)]))
    poly = shape(doc["features"][0]["geometry"])
    assert poly.exterior.is_ccw and not poly.interiors[0].is_ccw
    assert poly.area == pytest.approx(1.0 - 0.36)


# ----------------------------------------------------------------------------- route --geojson


def test_route_geojson_matches_the_route_json(tmp_path: Path) -> None:
    site = load_site(SITE)
    lon, lat = site.frame.to_lonlat(-167.0, -125.0)
    glon, glat = site.frame.to_lonlat(-60.0, 60.0)
    out, gj = tmp_path / "r.json", tmp_path / "r.geojson"
    args = [
        "route", str(SITE), "--from", f"{float(lon):.7f},{float(lat):.7f},90",
        "--to", f"{float(glon):.7f},{float(glat):.7f},90", "--iterations", "150",
        "--time-budget", "20",
    ]  # fmt: skip
    res = CliRunner().invoke(app, [*args, "--json", str(out), "--geojson", str(gj)])
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    assert len(data["tracked_lonlat"]) > 10  # filled (it was always empty)
    tracked = LineString([tuple(p) for p in data["tracked_lonlat"]])
    planned = LineString([tuple(p[:2]) for p in data["path_lonlat"]])
    # the simulated path follows the plan: within 1 m (1e-5 deg ≈ 0.8 m of longitude here)
    assert planned.hausdorff_distance(tracked) < 1.5e-5
    doc = json.loads(gj.read_text())
    by_layer: dict[str, list[dict[str, Any]]] = {}
    for f in doc["features"]:
        by_layer.setdefault(f["properties"]["layer"], []).append(f)
    (leg,) = by_layer["leg"]
    assert np.allclose(
        leg["geometry"]["coordinates"], [p[:2] for p in data["path_lonlat"]], atol=1e-8, rtol=0
    )
    assert leg["properties"]["duration_s"] == pytest.approx(data["duration_s"])
    (trk,) = by_layer["tracked"]
    assert np.allclose(trk["geometry"]["coordinates"], data["tracked_lonlat"], atol=1e-8, rtol=0)
    assert [s["properties"]["name"] for s in by_layer["stop"]] == ["start", "goal"]
    assert by_layer["stop"][0]["properties"]["heading_deg"] == 90.0
    assert {z["properties"]["kind"] for z in by_layer["zone"]} == {
        "boundary", "base", "obstacle", "hazard"
    }  # fmt: skip
    (radio,) = by_layer["radio_range"]
    assert radio["properties"]["radius_m"] == pytest.approx(1609.344)
    # stdout form: only the GeoJSON on stdout
    res = CliRunner().invoke(app, [*args, "--geojson", "-"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["type"] == "FeatureCollection"
    assert math.isfinite(data["length_m"])


def test_mission_points_spec_gives_the_inline_points(
    tmp_path: Path, inline_points: list[dict[str, Any]]
) -> None:
    """What the mission stage will do with ``points: {file: ...}``: the same validated points."""
    from planner.gis import points_from_spec
    from planner.mission.schema import Mission

    _write_geojson(tmp_path / "samples.geojson", inline_points)
    raw = yaml.safe_load(MISSION.read_text())
    inline = Mission.model_validate({**raw, "site": {"map": "x.geojson"}})
    raw["points"] = points_from_spec({"file": "samples.geojson"}, tmp_path)
    from_file = Mission.model_validate({**raw, "site": {"map": "x.geojson"}})
    assert from_file.points == inline.points
    # defaults fill what the file leaves out; the file's own values win
    feats = []
    for k, p in enumerate(inline_points):
        props = {"id": p["id"], **({"depth_m": 0.05} if k == 0 else {})}
        geom = {"type": "Point", "coordinates": [p["lon_deg"], p["lat_deg"]]}
        feats.append({"type": "Feature", "properties": props, "geometry": geom})
    nodepth = tmp_path / "nodepth.geojson"
    nodepth.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    got = points_from_spec({"file": str(nodepth), "depth_m": 0.12}, "/elsewhere")
    assert [p["depth_m"] for p in got] == [0.05] + [0.12] * (len(feats) - 1)
    with pytest.raises(PointsFileError, match="expected"):
        points_from_spec({"path": "samples.geojson"}, tmp_path)
