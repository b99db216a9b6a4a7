"""Sample points from GIS files: GeoJSON Point features, CSV lon/lat columns, and anything OGR
reads (GeoPackage, shapefile, …) through pyogrio.

Every reader returns :class:`PointRecord` values in WGS84 lon/lat degrees, one per feature or
row, in file order. Fields (GeoJSON/OGR properties or CSV columns; names case-insensitive):

- ``id`` (required): the point's name, letters, digits and ``_ . -``;
- ``depth_m`` (optional): sampling depth below the ground, m;
- ``soil`` (optional): ``dry_normal`` or ``rocky`` (the seed's presets), or give the loads as
  ``soil_torque_Nm`` and ``soil_thrust_N`` (N·m, N);
- ``stop_heading_deg`` (optional): force the vehicle heading at the point, deg clockwise from
  north;
- CSV only: the position as ``lon_deg``/``lat_deg`` (or ``lon``/``lat``, ``longitude``/
  ``latitude``), WGS84 degrees.

Shapefile field names cut to 10 characters (``soil_torqu``, ``soil_thrus``, ``stop_headi``)
are recognised. Files in another CRS (a GeoPackage in UTM, a shapefile with a .prj, a GeoJSON
2008 ``crs`` member) are transformed to WGS84 with pyproj. Errors name the file and the feature
(its id, or ``#index`` / ``row N`` when it has none) and say how to fix it.
"""

from __future__ import annotations

import csv
import json
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from pydantic import JsonValue

from planner.errors import InputError

if TYPE_CHECKING:
    from pyproj import Transformer

__all__ = [
    "ID_PATTERN",
    "SOIL_NAMES",
    "PointRecord",
    "PointsFileError",
    "points_from_spec",
    "read_points",
    "read_points_csv",
    "read_points_geojson",
    "read_points_ogr",
]

ID_PATTERN = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")
"""A point id: what the mission schema accepts (``SamplePoint.id``)."""
SOIL_NAMES = ("dry_normal", "rocky")
"""The soil presets a file may name (seed 8.1; planner.mission.schema.SOIL_PRESETS)."""

_LON_NAMES = ("lon_deg", "lon", "longitude", "long", "x")
_LAT_NAMES = ("lat_deg", "lat", "latitude", "y")
_Row = tuple[str, Mapping[str, object], float, float]
"""One point as read: (label for messages, its fields, lon or x, lat or y in the file's CRS)."""

_WGS84_NAMES = {
    "EPSG:4326",
    "OGC:CRS84",
    "URN:OGC:DEF:CRS:OGC:1.3:CRS84",
    "URN:OGC:DEF:CRS:EPSG::4326",
}


class PointsFileError(InputError):
    """A points file that cannot be used.

    Attributes:
        file: the file.
        feature: the failing feature (``id A3``, ``#4``, ``row 7``; "" for the whole file).
    """

    def __init__(self, file: str, feature: str, message: str, hint: str = "") -> None:
        self.file = file
        self.feature = feature
        where = f"{file}: {feature}" if feature else file
        super().__init__(f"{where}: {message}", hint)


@dataclass(frozen=True)
class PointRecord:
    """One sample point read from a file (WGS84; SI).

    Attributes:
        id: the point's name.
        lon_deg, lat_deg: WGS84 longitude and latitude, degrees.
        depth_m: sampling depth below the ground, m (None: the mission's default).
        soil: a preset name, ``{"torque_Nm": .., "thrust_N": ..}``, or None (the default).
        stop_heading_deg: forced vehicle heading at the stop, deg clockwise from north (None:
            the planner chooses).
        source: ``file: feature`` for messages.
    """

    id: str
    lon_deg: float
    lat_deg: float
    depth_m: float | None = None
    soil: str | dict[str, float] | None = None
    stop_heading_deg: float | None = None
    source: str = ""

    def as_mission_point(self) -> dict[str, JsonValue]:
        """The inline-YAML form of the point (``missions/README.md``), without unset fields, for
        the mission schema to validate exactly as it validates typed-in points."""
        out: dict[str, JsonValue] = {
            "id": self.id,
            "lon_deg": self.lon_deg,
            "lat_deg": self.lat_deg,
        }
        if self.depth_m is not None:
            out["depth_m"] = self.depth_m
        if isinstance(self.soil, dict):
            out["soil"] = {**self.soil}
        elif self.soil is not None:
            out["soil"] = self.soil
        if self.stop_heading_deg is not None:
            out["stop_heading_deg"] = self.stop_heading_deg
        return out


def read_points(path: str | Path, layer: str | None = None) -> list[PointRecord]:
    """Sample points from ``path``: ``.geojson``/``.json`` (Point features), ``.csv`` (lon/lat
    columns), anything else through OGR (``.gpkg``, ``.shp``, ``.fgb``, …; ``layer`` picks a
    layer of a multi-layer file, default the first).

    Raises:
        PointsFileError: missing or unreadable file, a feature that is not a point, a missing or
            repeated id, a value of the wrong type or out of range (naming the feature).
    """
    p = Path(path)
    if not p.is_file():
        raise PointsFileError(
            str(p),
            "",
            "no such file",
            "check the path (relative paths are relative to the mission file)",
        )
    suffix = p.suffix.lower()
    if suffix in (".geojson", ".json"):
        return read_points_geojson(p)
    if suffix in (".csv", ".txt"):
        return read_points_csv(p)
    return read_points_ogr(p, layer)


def points_from_spec(
    spec: Mapping[str, JsonValue], base_dir: str | Path, where: str = "points"
) -> list[dict[str, JsonValue]]:
    """The inline form of a mission's ``points: {file: ..., layer: ..., depth_m: ..., soil: ...}``
    (the mission stage calls it before validating the mission, so file points are checked
    exactly like typed-in ones). ``file`` is relative to ``base_dir`` (the mission's folder);
    ``depth_m``, ``soil`` and ``stop_heading_deg`` given here are defaults for points whose
    file gives none.

    Raises:
        PointsFileError: an unknown key, a missing ``file``, or any error of :func:`read_points`.
    """
    allowed = {"file", "layer", "depth_m", "soil", "stop_heading_deg"}
    unknown = sorted(set(spec) - allowed)
    file = spec.get("file")
    if unknown or not isinstance(file, str):
        raise PointsFileError(
            where, "", f"expected {{file, layer?, depth_m?, soil?, stop_heading_deg?}}, got "
            f"{sorted(spec)}", "e.g. points: {file: samples.geojson}",
        )  # fmt: skip
    path = Path(file)
    if not path.is_absolute():
        path = Path(base_dir) / path
    layer = spec.get("layer")
    records = read_points(path, None if layer is None else str(layer))
    defaults = {k: spec[k] for k in ("depth_m", "soil", "stop_heading_deg") if k in spec}
    return [{**defaults, **r.as_mission_point()} for r in records]


# --------------------------------------------------------------------------- GeoJSON


def read_points_geojson(path: str | Path) -> list[PointRecord]:
    """Point (or single-point MultiPoint) features of a GeoJSON FeatureCollection; WGS84
    (RFC 7946) unless a GeoJSON-2008 ``crs`` member names another CRS.

    Raises:
        PointsFileError: see :func:`read_points`.
    """
    p = Path(path)
    f = str(p)
    try:
        data: JsonValue = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise PointsFileError(f, "", f"cannot read: {exc}") from None
    except json.JSONDecodeError as exc:
        raise PointsFileError(
            f, "", f"not JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}"
        ) from None
    if not isinstance(data, dict):
        raise PointsFileError(f, "", "expected a GeoJSON object")
    if data.get("type") == "Feature":
        features: JsonValue = [data]
    elif data.get("type") == "FeatureCollection":
        features = data.get("features")
    else:
        raise PointsFileError(
            f,
            "",
            f"type {data.get('type')!r} is not a FeatureCollection",
            "save the points as a GeoJSON FeatureCollection of Point features",
        )
    if not isinstance(features, list) or not features:
        raise PointsFileError(f, "", "no features", "add one Point feature per sample point")
    to_wgs84 = _geojson_crs(data, f)
    rows: list[_Row] = []
    for k, feat in enumerate(features):
        label = f"feature #{k}"
        if not isinstance(feat, dict):
            raise PointsFileError(f, label, "is not a GeoJSON Feature object")
        props = feat.get("properties") or {}
        if not isinstance(props, dict):
            raise PointsFileError(f, label, "properties is not an object")
        pid = _find(props, ("id",))
        if pid is None and feat.get("id") is not None:
            pid = feat["id"]
        if pid is not None:
            label = f"feature #{k} (id {pid})"
        geom = feat.get("geometry")
        lon, lat = _point_of(geom, f, label)
        rows.append((label, {**props, "id": pid}, lon, lat))
    if to_wgs84 is not None:
        rows = _transform_rows(rows, to_wgs84)
    return _records(f, rows)


def _geojson_crs(data: Mapping[str, JsonValue], f: str) -> Transformer | None:
    crs = data.get("crs")
    if crs is None:
        return None
    name = None
    if isinstance(crs, dict):
        props = crs.get("properties")
        if isinstance(props, dict):
            name = props.get("name")
    if not isinstance(name, str):
        raise PointsFileError(
            f, "", "crs member is not a named CRS", "remove it (RFC 7946 GeoJSON is WGS84 lon/lat)"
        )
    if name.upper() in _WGS84_NAMES:
        return None
    return _transformer(name, f)


def _transformer(crs: str, f: str) -> Transformer | None:
    from pyproj import CRS, Transformer
    from pyproj.exceptions import CRSError

    try:
        src = CRS.from_user_input(crs)
    except CRSError as exc:
        raise PointsFileError(f, "", f"unknown CRS {crs!r}: {exc}") from None
    if src.equals(CRS.from_epsg(4326), ignore_axis_order=True):
        return None
    return Transformer.from_crs(src, "EPSG:4326", always_xy=True)


def _point_of(geom: JsonValue, f: str, label: str) -> tuple[float, float]:
    if not isinstance(geom, dict):
        raise PointsFileError(f, label, "has no geometry", "give every feature a Point geometry")
    kind = geom.get("type")
    coords = geom.get("coordinates")
    if kind == "MultiPoint" and isinstance(coords, list) and len(coords) == 1:
        coords = coords[0]
    elif kind != "Point":
        raise PointsFileError(
            f,
            label,
            f"geometry is a {kind}, not a Point",
            "sample points must be Point features (one per sample); keep polygons in the site map",
        )
    if not isinstance(coords, list) or len(coords) < 2:
        raise PointsFileError(f, label, "Point coordinates must be [lon, lat]")
    return _number(coords[0], f, label, "longitude"), _number(coords[1], f, label, "latitude")


# --------------------------------------------------------------------------- CSV


def read_points_csv(path: str | Path) -> list[PointRecord]:
    """One point per row: a header with ``id``, ``lon_deg``/``lat_deg`` (or ``lon``/``lat``,
    ``longitude``/``latitude``; WGS84 degrees) and the optional fields; comma, semicolon or tab
    separated; blank lines and lines starting with ``#`` are skipped.

    Raises:
        PointsFileError: see :func:`read_points`.
    """
    p = Path(path)
    f = str(p)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise PointsFileError(f, "", f"cannot read: {exc}") from None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if len(lines) < 2:
        raise PointsFileError(
            f,
            "",
            "needs a header line and at least one point",
            "e.g. id,lon_deg,lat_deg,depth_m,soil",
        )
    try:
        dialect: type[csv.Dialect] = csv.Sniffer().sniff(lines[0], delimiters=",;\t")
    except csv.Error:
        dialect = csv.excel
    reader = csv.reader(lines, dialect)
    header = [h.strip() for h in next(reader)]
    lower = [h.lower() for h in header]
    lon_col = next((c for c in _LON_NAMES if c in lower), None)
    lat_col = next((c for c in _LAT_NAMES if c in lower), None)
    if "id" not in lower or lon_col is None or lat_col is None:
        raise PointsFileError(
            f,
            "header",
            f"columns {header} lack id, lon_deg or lat_deg",
            "name the columns id, lon_deg, lat_deg (WGS84 degrees) and optionally depth_m, soil",
        )
    rows: list[_Row] = []
    for k, cells in enumerate(reader, start=2):
        label = f"row {k}"
        if len(cells) != len(header):
            raise PointsFileError(f, label, f"has {len(cells)} cells, the header {len(header)}")
        rec = {h: (c.strip() or None) for h, c in zip(lower, cells, strict=True)}
        if rec.get("id"):
            label = f"row {k} (id {rec['id']})"
        lon = _number(rec.get(lon_col), f, label, "longitude")
        lat = _number(rec.get(lat_col), f, label, "latitude")
        rows.append((label, rec, lon, lat))
    return _records(f, rows)


# --------------------------------------------------------------------------- OGR (pyogrio)


def read_points_ogr(path: str | Path, layer: str | None = None) -> list[PointRecord]:
    """Point features of an OGR data source (GeoPackage, shapefile, FlatGeobuf, …) via pyogrio,
    transformed from the layer's CRS to WGS84 (a layer without a CRS is taken as WGS84).

    Raises:
        PointsFileError: see :func:`read_points`.
    """
    import numpy as np
    import pyogrio
    import shapely

    p = Path(path)
    f = str(p)
    try:
        layers = pyogrio.list_layers(p)
        if layer is not None and layer not in [str(n) for n in layers[:, 0]]:
            raise PointsFileError(
                f, "", f"no layer {layer!r}", f"layers: {', '.join(str(n) for n in layers[:, 0])}"
            )
        meta, _idx, wkb, fields = pyogrio.raw.read(p, layer=layer)
    except PointsFileError:
        raise
    except Exception as exc:  # pyogrio's DataSourceError & co: the file is not readable by OGR
        raise PointsFileError(
            f,
            "",
            f"cannot read with OGR: {exc}",
            "give a GeoPackage, shapefile, GeoJSON or CSV of Point features",
        ) from None
    names = [str(n) for n in meta["fields"]]
    geoms = shapely.from_wkb(wkb) if wkb is not None else None
    if geoms is None or len(geoms) == 0:
        raise PointsFileError(f, "", "no features", "add one Point feature per sample point")
    to_wgs84 = _transformer(meta["crs"], f) if meta.get("crs") else None
    rows: list[_Row] = []
    for k, g in enumerate(geoms):
        props: dict[str, object] = {}
        for name, col in zip(names, fields, strict=True):
            v = col[k]
            if isinstance(v, np.generic):
                v = v.item()
            if isinstance(v, float) and math.isnan(v):
                v = None
            props[name] = v
        pid = _find(props, ("id",))
        label = f"feature #{k}" + (f" (id {pid})" if pid is not None else "")
        if g is None or g.is_empty:
            raise PointsFileError(f, label, "has no geometry", "give every feature a Point")
        if g.geom_type == "MultiPoint" and len(g.geoms) == 1:
            g = g.geoms[0]
        if g.geom_type != "Point":
            raise PointsFileError(
                f,
                label,
                f"geometry is a {g.geom_type}, not a Point",
                "sample points must be Point features (one per sample)",
            )
        rows.append((label, props, float(g.x), float(g.y)))
    if to_wgs84 is not None:
        rows = _transform_rows(rows, to_wgs84)
    return _records(f, rows)


# --------------------------------------------------------------------------- shared


def _transform_rows(rows: list[_Row], tr: Transformer) -> list[_Row]:
    xs, ys = tr.transform([r[2] for r in rows], [r[3] for r in rows])
    return [(r[0], r[1], float(x), float(y)) for r, x, y in zip(rows, xs, ys, strict=True)]


def _find(props: Mapping[str, object], names: Iterable[str]) -> object:
    low = {str(k).lower(): v for k, v in props.items()}
    for n in names:
        # A shapefile's DBF keeps 10 characters of a field name: soil_torque_Nm -> soil_torqu.
        for key in (n.lower(), n.lower()[:10]):
            v = low.get(key)
            if v is not None and not (isinstance(v, str) and not v.strip()):
                return v
    return None


def _number(value: object, f: str, label: str, what: str) -> float:
    if isinstance(value, bool):
        raise PointsFileError(f, label, f"{what} {value!r} is not a number")
    try:
        if not isinstance(value, int | float | str | bytes):
            raise TypeError(type(value).__name__)
        x = float(value)
    except (TypeError, ValueError):
        raise PointsFileError(
            f, label, f"{what} {value!r} is not a number", f"give the {what} as a number"
        ) from None
    if not math.isfinite(x):
        raise PointsFileError(f, label, f"{what} {value!r} is not finite")
    return x


def _optional_number(props: Mapping[str, object], name: str, f: str, label: str) -> float | None:
    v = _find(props, (name,))
    return None if v is None else _number(v, f, label, name)


def _records(f: str, rows: list[_Row]) -> list[PointRecord]:
    out: list[PointRecord] = []
    seen: dict[str, str] = {}
    for label, props, lon, lat in rows:
        if not (-180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0):
            raise PointsFileError(
                f,
                label,
                f"lon {lon:g}, lat {lat:g} is not a WGS84 position",
                "give lon in [-180, 180] and lat in [-90, 90] degrees (lon first), or declare "
                "the file's CRS",
            )
        raw_id = _find(props, ("id",))
        if raw_id is None:
            raise PointsFileError(f, label, "has no id", "give every point an id property")
        pid = str(int(raw_id)) if isinstance(raw_id, float) and raw_id.is_integer() else str(raw_id)
        if not ID_PATTERN.match(pid):
            raise PointsFileError(
                f,
                label,
                f"id {pid!r} is not a valid point id",
                "use 1-64 letters, digits, '_', '.' or '-'",
            )
        if pid in seen:
            raise PointsFileError(
                f, label, f"id {pid!r} repeats {seen[pid]}", "give every point its own id"
            )
        seen[pid] = label
        depth = _optional_number(props, "depth_m", f, label)
        if depth is not None and not depth > 0.0:
            raise PointsFileError(f, label, f"depth_m {depth:g} must be > 0 (m below ground)")
        heading = _optional_number(props, "stop_heading_deg", f, label)
        if heading is not None and not 0.0 <= heading < 360.0:
            raise PointsFileError(
                f, label, f"stop_heading_deg {heading:g} must be in [0, 360) (clockwise from north)"
            )
        out.append(
            PointRecord(pid, lon, lat, depth, _soil(props, f, label), heading, f"{f}: {label}")
        )
    return out


def _soil(props: Mapping[str, object], f: str, label: str) -> str | dict[str, float] | None:
    name = _find(props, ("soil",))
    torque = _optional_number(props, "soil_torque_Nm", f, label)
    thrust = _optional_number(props, "soil_thrust_N", f, label)
    if torque is not None or thrust is not None:
        if name is not None:
            raise PointsFileError(
                f,
                label,
                "gives both soil and soil_torque_Nm/soil_thrust_N",
                "give a preset name or the two loads, not both",
            )
        if torque is None or thrust is None:
            raise PointsFileError(f, label, "explicit soil needs soil_torque_Nm and soil_thrust_N")
        return {"torque_Nm": torque, "thrust_N": thrust}
    if name is None:
        return None
    s = str(name).strip()
    if s not in SOIL_NAMES:
        raise PointsFileError(
            f,
            label,
            f"soil {s!r} is unknown",
            f"use {' or '.join(SOIL_NAMES)}, or give soil_torque_Nm and soil_thrust_N",
        )
    return s
