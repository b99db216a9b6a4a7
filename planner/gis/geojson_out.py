"""Plan geometry as GeoJSON (RFC 7946: WGS84 lon/lat degrees, exterior rings anticlockwise),
for QGIS and any GIS: drive legs, vehicle stops, sample points, site zones and the radio range.

The inputs are plain dataclasses (no planner types), so any stage can build them: the mission
stage fills :class:`PlanGeometry` from a plan, ``planner route --geojson`` from one route.

Every feature has ``properties.layer`` (``leg``, ``stop``, ``sample``, ``zone``,
``radio_range``, ``tracked``): in QGIS, *Categorized* on ``layer`` styles them, or *Filter*
splits them. Properties keep one type per name across the file (OGR reads a column per name).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from pydantic import JsonValue

__all__ = [
    "COORD_DECIMALS",
    "LegLine",
    "PlanGeometry",
    "RadioRange",
    "SamplePointOut",
    "StopPoint",
    "ZoneOut",
    "circle_lonlat",
    "plan_geojson",
    "write_geojson",
]

COORD_DECIMALS = 8
"""Decimals kept in coordinates: 1e-8 deg ≈ 1 mm on the ground."""

LonLat = tuple[float, float]


@dataclass(frozen=True)
class LegLine:
    """One drive leg.

    Attributes:
        trip: trip number (1-based).
        leg: leg name, e.g. ``base->A1`` or ``A1->A2``.
        lonlat: the path, ((lon_deg, lat_deg), ...), at least 2 points, in driving order.
        duration_s: driving time of the leg, s.
        length_m: path length, m.
        start_s: mission time at which the leg starts, s (None: unknown).
        cusps: direction changes along the leg.
        feasible: the leg's route is feasible and verified.
    """

    trip: int
    leg: str
    lonlat: Sequence[LonLat]
    duration_s: float
    length_m: float
    start_s: float | None = None
    cusps: int = 0
    feasible: bool = True


@dataclass(frozen=True)
class StopPoint:
    """A vehicle stop (where the arm works).

    Attributes:
        name: stop name (usually the point it serves).
        lon_deg, lat_deg: vehicle reference point, WGS84 degrees.
        heading_deg: vehicle heading, degrees clockwise from true north.
        trip: trip number (1-based; 0 for the base).
        points: ids of the sample points served from this stop.
        arrive_s, depart_s: mission times, s (None: unknown).
    """

    name: str
    lon_deg: float
    lat_deg: float
    heading_deg: float
    trip: int
    points: Sequence[str] = ()
    arrive_s: float | None = None
    depart_s: float | None = None


@dataclass(frozen=True)
class SamplePointOut:
    """A sample point.

    Attributes:
        id: point id.
        lon_deg, lat_deg: WGS84 degrees.
        depth_m: sampling depth below the ground, m (None: not applicable).
        soil: soil name or description.
        trip: trip that takes it (None: not scheduled).
        sampled_s: mission time the sample is taken, s (None: unknown or not taken).
    """

    id: str
    lon_deg: float
    lat_deg: float
    depth_m: float | None = None
    soil: str = ""
    trip: int | None = None
    sampled_s: float | None = None


@dataclass(frozen=True)
class ZoneOut:
    """A site-map zone.

    Attributes:
        kind: ``boundary``, ``obstacle``, ``hazard`` or ``base``.
        name: the zone's name.
        rings: polygons, each ((exterior ring), (hole), ...) of (lon_deg, lat_deg).
        cost_per_m: hazard travel cost, s/m (0 for other kinds).
    """

    kind: str
    name: str
    rings: Sequence[Sequence[Sequence[LonLat]]]
    cost_per_m: float = 0.0


@dataclass(frozen=True)
class RadioRange:
    """The radio (or tether) range around the operator station.

    Attributes:
        lon_deg, lat_deg: centre (the operator station), WGS84 degrees.
        radius_m: range, m (geodesic distance on the WGS84 ellipsoid).
        kind: ``radio`` or ``tether``.
    """

    lon_deg: float
    lat_deg: float
    radius_m: float
    kind: str = "radio"


@dataclass(frozen=True)
class PlanGeometry:
    """Everything :func:`plan_geojson` draws. Each part may be empty."""

    name: str = "plan"
    legs: Sequence[LegLine] = ()
    stops: Sequence[StopPoint] = ()
    samples: Sequence[SamplePointOut] = ()
    zones: Sequence[ZoneOut] = ()
    radio: RadioRange | None = None
    tracked: Sequence[LegLine] = field(default=())
    """Simulated (tracked) paths, drawn as ``layer: tracked`` lines."""


def circle_lonlat(lon_deg: float, lat_deg: float, radius_m: float, n: int = 128) -> list[LonLat]:
    """A closed ring of ``n`` + 1 (lon, lat) points at geodesic distance ``radius_m`` from the
    centre (WGS84 ellipsoid, pyproj.Geod), anticlockwise (RFC 7946 exterior)."""
    from pyproj import Geod

    if not (radius_m > 0.0 and math.isfinite(radius_m)):
        raise ValueError(f"radius_m must be positive and finite, got {radius_m}")
    geod = Geod(ellps="WGS84")
    # Azimuths clockwise from north, taken in decreasing order: anticlockwise on the map.
    az = [360.0 * (1.0 - k / n) for k in range(n)]
    lons, lats, _ = geod.fwd([lon_deg] * n, [lat_deg] * n, az, [radius_m] * n)
    ring = [(float(a), float(b)) for a, b in zip(lons, lats, strict=True)]
    return [*ring, ring[0]]


def _r(x: float) -> float:
    return round(float(x), COORD_DECIMALS)


def _pt(p: LonLat) -> list[JsonValue]:
    return [_r(p[0]), _r(p[1])]


def _num(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _ring_area2(ring: Sequence[LonLat]) -> float:
    return sum(
        ring[k][0] * ring[k + 1][1] - ring[k + 1][0] * ring[k][1] for k in range(len(ring) - 1)
    )


def _oriented(ring: Sequence[LonLat], ccw: bool) -> list[JsonValue]:
    pts = list(ring)
    if pts and pts[0] != pts[-1]:
        pts.append(pts[0])
    if (_ring_area2(pts) > 0.0) != ccw:
        pts.reverse()
    return [_pt(p) for p in pts]


def _feature(geometry: dict[str, JsonValue], props: dict[str, JsonValue]) -> dict[str, JsonValue]:
    return {"type": "Feature", "properties": props, "geometry": geometry}


def _leg_feature(leg: LegLine, layer: str) -> dict[str, JsonValue]:
    if len(leg.lonlat) < 2:
        raise ValueError(f"leg {leg.leg!r} has {len(leg.lonlat)} points; a line needs 2")
    return _feature(
        {"type": "LineString", "coordinates": [_pt(p) for p in leg.lonlat]},
        {
            "layer": layer,
            "kind": layer,
            "name": leg.leg,
            "trip": int(leg.trip),
            "duration_s": _num(leg.duration_s),
            "length_m": _num(leg.length_m),
            "start_s": _num(leg.start_s),
            "cusps": int(leg.cusps),
            "feasible": bool(leg.feasible),
        },
    )


def plan_geojson(geom: PlanGeometry) -> dict[str, JsonValue]:
    """The GeoJSON FeatureCollection of ``geom``: zones first (drawn underneath), then the
    radio range, legs, tracked paths, stops and samples. Every feature has ``layer`` (``zone``,
    ``radio_range``, ``leg``, ``tracked``, ``stop``, ``sample``) and ``kind`` (what it is: the
    zone's kind, ``radio`` or ``tether``, else the layer's name).

    Raises:
        ValueError: a leg with fewer than 2 points or a non-positive radio radius (a bug in the
            caller: these are built from plans, not typed by users).
    """
    feats: list[JsonValue] = []
    for z in geom.zones:
        polys: list[JsonValue] = [
            [_oriented(ring, ccw=(k == 0)) for k, ring in enumerate(poly)] for poly in z.rings
        ]
        g: dict[str, JsonValue] = (
            {"type": "Polygon", "coordinates": polys[0]}
            if len(polys) == 1
            else {"type": "MultiPolygon", "coordinates": polys}
        )
        feats.append(
            _feature(
                g, {"layer": "zone", "kind": z.kind, "name": z.name, "cost_per_m": z.cost_per_m}
            )
        )
    if geom.radio is not None:
        r = geom.radio
        ring = circle_lonlat(r.lon_deg, r.lat_deg, r.radius_m)
        feats.append(
            _feature(
                {"type": "Polygon", "coordinates": [_oriented(ring, ccw=True)]},
                {
                    "layer": "radio_range",
                    "kind": r.kind,
                    "name": f"{r.kind} range",
                    "radius_m": r.radius_m,
                },
            )
        )
    feats.extend(_leg_feature(leg, "leg") for leg in geom.legs)
    feats.extend(_leg_feature(leg, "tracked") for leg in geom.tracked)
    for s in geom.stops:
        feats.append(
            _feature(
                {"type": "Point", "coordinates": _pt((s.lon_deg, s.lat_deg))},
                {
                    "layer": "stop",
                    "kind": "stop",
                    "name": s.name,
                    "trip": int(s.trip),
                    "heading_deg": _num(s.heading_deg),
                    "points": ",".join(s.points),
                    "arrive_s": _num(s.arrive_s),
                    "depart_s": _num(s.depart_s),
                },
            )
        )
    for p in geom.samples:
        feats.append(
            _feature(
                {"type": "Point", "coordinates": _pt((p.lon_deg, p.lat_deg))},
                {
                    "layer": "sample",
                    "kind": "sample",
                    "name": p.id,
                    "trip": p.trip,
                    "depth_m": _num(p.depth_m),
                    "soil": p.soil,
                    "sampled_s": _num(p.sampled_s),
                },
            )
        )
    return {"type": "FeatureCollection", "name": geom.name, "features": feats}


def write_geojson(doc: dict[str, JsonValue], path: str | Path) -> Path:
    """Write a GeoJSON document (atomically: a temporary file beside it, then renamed)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    tmp.replace(p)
    return p
