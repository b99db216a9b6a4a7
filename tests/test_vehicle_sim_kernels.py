"""The compiled pieces of the route simulation against their references: the cross-track
distance against shapely's point-to-line distance, the heading error's remainder against
CPython's ``math.remainder``."""

from __future__ import annotations

import math

import numpy as np
import shapely

from planner.routing.vehicle_sim import _polyline_distance, _remainder


def test_polyline_distance_matches_shapely() -> None:
    rng = np.random.default_rng(7)
    for n_vertices in (2, 3, 40):
        lx = np.cumsum(rng.uniform(-2.0, 3.0, n_vertices))
        ly = np.cumsum(rng.uniform(-2.0, 3.0, n_vertices))
        if n_vertices == 3:
            lx[2], ly[2] = lx[1], ly[1]  # a zero-length segment
        px = rng.uniform(lx.min() - 5, lx.max() + 5, 500)
        py = rng.uniform(ly.min() - 5, ly.max() + 5, 500)
        ours = _polyline_distance(px, py, lx, ly)
        ref = shapely.distance(
            shapely.LineString(np.column_stack([lx, ly])), shapely.points(px, py)
        )
        np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12)


def test_remainder_is_cpythons() -> None:
    rng = np.random.default_rng(3)
    xs = [*rng.uniform(-50.0, 50.0, 2000), 0.0, -0.0, math.pi, -math.pi, 3 * math.pi, 1e-300]
    for x in xs:
        assert _remainder(float(x), 2.0 * math.pi) == math.remainder(float(x), 2.0 * math.pi)
    for x, y in ((5.0, 2.0), (7.0, 2.0), (-5.0, 2.0), (2.5, 1.0), (3.5, 1.0)):  # ties: even
        assert _remainder(x, y) == math.remainder(x, y)
