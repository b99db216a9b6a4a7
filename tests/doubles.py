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
