"""GIS files in and out: sample points from GeoJSON, CSV, GeoPackage or shapefile
(:mod:`~planner.gis.points`), and plan geometry as RFC 7946 GeoJSON for QGIS
(:mod:`~planner.gis.geojson_out`). Plain inputs and outputs (WGS84 lon/lat degrees, SI), no
planner stage imported, so every stage can use them."""

from __future__ import annotations

from pathlib import Path

from planner.gis.geojson_out import (
    LegLine,
    PlanGeometry,
    RadioRange,
    SamplePointOut,
    StopPoint,
    ZoneOut,
    circle_lonlat,
    plan_geojson,
    write_geojson,
)
from planner.gis.points import PointRecord, PointsFileError, points_from_spec, read_points

__all__ = [
    "LegLine",
    "PlanGeometry",
    "PointRecord",
    "PointsFileError",
    "RadioRange",
    "SamplePointOut",
    "StopPoint",
    "ZoneOut",
    "circle_lonlat",
    "plan_geojson",
    "points_from_spec",
    "read_points",
    "write_geojson",
    "write_plan_geojson",
]


def write_plan_geojson(geom: PlanGeometry, path: str | Path) -> Path:
    """``plan.geojson``: :func:`plan_geojson` of ``geom`` written to ``path`` (atomically)."""
    return write_geojson(plan_geojson(geom), path)
