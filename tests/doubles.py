"""Test doubles shared by the tests (``from doubles import StraightRoute, route_straight``)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from planner.errors import Violation
from planner.mission.legs import Route
from planner.mission.prepare import Pose, Prepared
from planner.routing.route import write_leg_csv


def _empty() -> np.ndarray:
    return np.zeros(0)


@dataclass(frozen=True)
class StraightRoute:
    """A route along the straight line at 2 m/s (test double: routing has its own tests).

    Path arrays: shape (N,), site frame, m | rad; lon/lat/heading deg; time s. Its CSV has the
    leg-CSV columns (``planner.routing.route.LEG_CSV_COLUMNS``).
    """

    x_m: np.ndarray
    y_m: np.ndarray
    yaw_rad: np.ndarray
    duration_s: float
    length_m: float
    feasible: bool = True
    verified: bool = True
    reason: str = ""
    violations: tuple[Violation, ...] = ()
    binding: tuple[str, ...] = ()
    stopped_by: str = "direct"
    lon_deg: np.ndarray = field(default_factory=_empty)
    lat_deg: np.ndarray = field(default_factory=_empty)
    heading_deg: np.ndarray = field(default_factory=_empty)

    def write_csv(self, path: str | Path) -> Path:
        n = len(self.x_m)
        s_m = np.linspace(0.0, self.length_m, n)
        t_s = np.linspace(0.0, self.duration_s, n)
        v = np.full(n, 2.0)
        v[[0, -1]] = 0.0
        zeros, ones = np.zeros(n), np.ones(n)
        return write_leg_csv(
            path, t_s, s_m, self.x_m, self.y_m, self.yaw_rad, self.lon_deg, self.lat_deg,
            self.heading_deg, v, zeros, ones, ("top_speed",) * n,
        )  # fmt: skip


def route_straight(prep: Prepared, a: Pose, b: Pose) -> Route:
    """A :data:`~planner.mission.Router` that drives the straight line at 2 m/s."""
    n = 20
    xs, ys = np.linspace(a[0], b[0], n), np.linspace(a[1], b[1], n)
    length = float(math.hypot(b[0] - a[0], b[1] - a[1]))
    frame = prep.site.frame
    lon, lat = frame.to_lonlat(xs, ys)
    heading = np.array([frame.heading_from_yaw(o, t, a[2]) for o, t in zip(lon, lat, strict=True)])
    return StraightRoute(
        xs, ys, np.full(n, a[2]), length / 2.0, length, lon_deg=lon, lat_deg=lat,
        heading_deg=heading,
    )  # fmt: skip


def walled_site_geojson() -> dict[str, object]:
    """A 330 m × 330 m site whose centre (0, 0 in local metres) is closed in by a ring of walls
    ~90 m across: a goal there is reachable by no leg from outside."""
    lon0, lat0 = -119.6, 46.5

    def box(x0: float, y0: float, x1: float, y1: float) -> list[list[list[float]]]:
        return [[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]]

    d, w = 0.0004, 0.00005
    feats: list[dict[str, object]] = [
        {
            "type": "Feature",
            "properties": {"kind": "boundary"},
            "geometry": {
                "type": "Polygon",
                "coordinates": box(lon0 - 0.002, lat0 - 0.0015, lon0 + 0.002, lat0 + 0.0015),
            },
        }
    ]
    for b in (
        box(lon0 - d, lat0 - d, lon0 + d, lat0 - d + w),
        box(lon0 - d, lat0 + d - w, lon0 + d, lat0 + d),
        box(lon0 - d, lat0 - d, lon0 - d + w, lat0 + d),
        box(lon0 + d - w, lat0 - d, lon0 + d, lat0 + d),
    ):
        feats.append(
            {
                "type": "Feature",
                "properties": {"kind": "obstacle", "name": "wall"},
                "geometry": {"type": "Polygon", "coordinates": b},
            }
        )
    return {"type": "FeatureCollection", "features": feats}
