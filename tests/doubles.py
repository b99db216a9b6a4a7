"""Test doubles shared by the tests (``from doubles import StraightRoute, route_straight``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.errors import Violation
from planner.mission import Prepared, Route
from planner.mission.prepare import Pose


@dataclass(frozen=True)
class StraightRoute:
    """A route along the straight line at 2 m/s."""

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

    def write_csv(self, path: str | Path) -> Path:
        p = Path(path)
        rows = zip(self.x_m, self.y_m, self.yaw_rad, strict=True)
        p.write_text("x_m,y_m,yaw_rad\n" + "".join(f"{x},{y},{w}\n" for x, y, w in rows))
        return p


def route_straight(prep: Prepared, a: Pose, b: Pose) -> Route:
    """A :data:`~planner.mission.Router` that drives the straight line at 2 m/s."""
    n = 20
    xs, ys = np.linspace(a[0], b[0], n), np.linspace(a[1], b[1], n)
    length = float(math.hypot(b[0] - a[0], b[1] - a[1]))
    return StraightRoute(xs, ys, np.full(n, a[2]), length / 2.0, length)
