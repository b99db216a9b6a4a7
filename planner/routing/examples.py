"""Generate the bundled example site (``missions/sites/``): a map and its DEM, reproducibly.

``python -m planner.routing.examples`` rewrites ``hanford_200w.geojson``, ``hanford_200w_dem.asc``
and ``hanford_200w_dem.prj``. The site is invented but plausible: a 400 m × 300 m fenced
waste-site area in the style of the Hanford 200 West Area (Washington State; WGS84 around
46.555 N, 119.625 W), with a staging base in its south-west corner, twelve obstacles (tank
vaults, buildings, pipe racks, debris, a well head), two hazard zones and rolling ground with a
steep spoil heap. Open ground is left for sampling around (−60, 60), (90, −70), (140, 80) m and
(−120, −40) m from the centre. The DEM is an ESRI ASCII grid in UTM zone 11N (EPSG:32611),
2 m cells, with a ``.prj`` beside it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from pyproj import CRS, Transformer

from planner.routing.ompl_planner import OmplCarPlanner
from planner.routing.site import LocalFrame

__all__ = ["EXAMPLE_SITE", "example_dem_elevation_m", "sampled_legs", "write_example_site"]

EXAMPLE_SITE = "hanford_200w"
_LON0, _LAT0 = -119.625, 46.555
_UTM = "EPSG:32611"

# (name, centre x, centre y, length, width, rotation deg) in the local frame, metres
_OBSTACLES = (
    ("tank vault 241-A", -80.0, -20.0, 40.0, 22.0, 0.0),
    ("tank vault 241-B", -10.0, -10.0, 30.0, 20.0, 10.0),
    ("process building", 30.0, 95.0, 50.0, 28.0, 0.0),
    ("pipe rack north", -110.0, 105.0, 60.0, 6.0, 0.0),
    ("pipe rack east", 150.0, 10.0, 6.0, 70.0, 0.0),
    ("debris pile", 90.0, 10.0, 14.0, 12.0, 25.0),
    ("sample shed", -160.0, 30.0, 12.0, 10.0, 0.0),
    ("well head W-12", 40.0, -45.0, 4.0, 4.0, 45.0),
    ("transformer", -40.0, -95.0, 10.0, 8.0, 0.0),
    ("crib marker", 110.0, -115.0, 8.0, 8.0, 0.0),
    ("equipment cache", -150.0, -70.0, 16.0, 10.0, 30.0),
    ("vent stack", 175.0, 120.0, 6.0, 6.0, 0.0),
)
# (name, centre, half sizes, cost_per_m or None)
_HAZARDS = (
    ("contaminated trench", (20.0, -90.0), (45.0, 8.0), 5.0),
    ("crib 216-Z", (-35.0, 45.0), (18.0, 18.0), None),
)
_BASE = ((-185.0, -140.0), (-150.0, -112.0))
_BOUNDARY = ((-200.0, -150.0), (200.0, -150.0), (200.0, 150.0), (-170.0, 150.0), (-200.0, 120.0))
_SPOIL_HEAP = (60.0, 45.0, 7.0, 6.0)  # x, y, height, sigma (m): slopes up to ~35 deg


def _rect(cx: float, cy: float, length: float, width: float, rot_deg: float) -> list[list[float]]:
    c, s = math.cos(math.radians(rot_deg)), math.sin(math.radians(rot_deg))
    pts = []
    for dx, dy in ((-1, -1), (1, -1), (1, 1), (-1, 1), (-1, -1)):
        x, y = 0.5 * length * dx, 0.5 * width * dy
        pts.append([cx + c * x - s * y, cy + s * x + c * y])
    return pts


def example_dem_elevation_m(
    x_m: NDArray[np.float64], y_m: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Elevation of the example site at local points (same frame as the map), m."""
    hx, hy, hh, hs = _SPOIL_HEAP
    base = 205.0 + 0.012 * x_m - 0.008 * y_m + 1.2 * np.sin(x_m / 55.0) * np.cos(y_m / 70.0)
    heap = hh * np.exp(-((x_m - hx) ** 2 + (y_m - hy) ** 2) / (2 * hs * hs))
    return np.asarray(base + heap)


def write_example_site(folder: Path) -> list[Path]:
    """Write the map and DEM into ``folder``; return the files written."""
    folder.mkdir(parents=True, exist_ok=True)
    frame = LocalFrame(_LON0, _LAT0)

    def ring(pts: list[list[float]] | tuple[tuple[float, float], ...]) -> list[list[float]]:
        arr = np.asarray(pts, float)
        if not np.allclose(arr[0], arr[-1]):
            arr = np.vstack([arr, arr[:1]])
        lon, lat = frame.to_lonlat(arr[:, 0], arr[:, 1])
        return [[round(float(a), 8), round(float(b), 8)] for a, b in zip(lon, lat, strict=True)]

    def feature(
        kind: str,
        name: str,
        pts: list[list[float]] | tuple[tuple[float, float], ...],
        **extra: float,
    ) -> dict[str, object]:
        return {
            "type": "Feature",
            "properties": {"kind": kind, "name": name, **extra},
            "geometry": {"type": "Polygon", "coordinates": [ring(pts)]},
        }

    feats = [feature("boundary", "200 West fenced area", _BOUNDARY)]
    (bx0, by0), (bx1, by1) = _BASE
    feats.append(feature("base", "staging base", ((bx0, by0), (bx1, by0), (bx1, by1), (bx0, by1))))
    for name, cx, cy, length, width, rot in _OBSTACLES:
        feats.append(feature("obstacle", name, _rect(cx, cy, length, width, rot)))
    for name, (cx, cy), (hx, hy), cost in _HAZARDS:
        pts = _rect(cx, cy, 2 * hx, 2 * hy, 0.0)
        feats.append(
            feature("hazard", name, pts)
            if cost is None
            else feature("hazard", name, pts, cost_per_m=cost)
        )
    geo = {"type": "FeatureCollection", "name": EXAMPLE_SITE, "features": feats}
    site_path = folder / f"{EXAMPLE_SITE}.geojson"
    site_path.write_text(json.dumps(geo, indent=1) + "\n", encoding="utf-8")

    # DEM on a UTM grid that covers the boundary with 20 m to spare
    to_utm = Transformer.from_crs("EPSG:4326", _UTM, always_xy=True)
    to_ll = Transformer.from_crs(_UTM, "EPSG:4326", always_xy=True)
    bnd = np.asarray(_BOUNDARY)
    lon, lat = frame.to_lonlat(bnd[:, 0], bnd[:, 1])
    ux, uy = to_utm.transform(lon, lat)
    cell = 2.0
    x_ll = math.floor((min(ux) - 20.0) / cell) * cell
    y_ll = math.floor((min(uy) - 20.0) / cell) * cell
    ncols = math.ceil((max(ux) + 20.0 - x_ll) / cell)
    nrows = math.ceil((max(uy) + 20.0 - y_ll) / cell)
    cx = x_ll + cell * (np.arange(ncols) + 0.5)
    cy = y_ll + cell * (nrows - np.arange(nrows) - 0.5)  # first row is the northernmost
    gx, gy = np.meshgrid(cx, cy)
    glon, glat = to_ll.transform(gx.ravel(), gy.ravel())
    lx, ly = frame.to_local(np.asarray(glon), np.asarray(glat))
    z = example_dem_elevation_m(lx, ly).reshape(nrows, ncols)
    lines = [
        f"ncols {ncols}",
        f"nrows {nrows}",
        f"xllcorner {x_ll:.3f}",
        f"yllcorner {y_ll:.3f}",
        f"cellsize {cell:.3f}",
        "NODATA_value -9999",
    ]
    lines += [" ".join(f"{v:.3f}" for v in row) for row in z]
    dem_path = folder / f"{EXAMPLE_SITE}_dem.asc"
    dem_path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    prj_path = folder / f"{EXAMPLE_SITE}_dem.prj"
    prj_path.write_text(CRS.from_string(_UTM).to_wkt("WKT1_ESRI") + "\n", encoding="utf-8")
    return [site_path, dem_path, prj_path]


if __name__ == "__main__":  # pragma: no cover - a generator script
    from planner.data import missions_dir

    for written in write_example_site(missions_dir() / "sites"):
        print(written)


def sampled_legs(
    planner: OmplCarPlanner, n: int, seed: int
) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """``n`` legs (start, goal) between seeded random valid poses (x_m, y_m, yaw_rad) of
    ``planner``'s site, for benchmarks and tests: every third a short hop (5–30 m, as between
    the samples of one place), the others anywhere on the site."""
    rng = np.random.default_rng(seed)
    minx, miny, maxx, maxy = planner.site.boundary.bounds

    def pose(near: tuple[float, float] | None) -> tuple[float, float, float]:
        while True:
            if near is None:
                x, y = rng.uniform(minx, maxx), rng.uniform(miny, maxy)
            else:
                r, t = rng.uniform(5.0, 30.0), rng.uniform(-math.pi, math.pi)
                x, y = near[0] + r * math.cos(t), near[1] + r * math.sin(t)
            p = (float(x), float(y), float(rng.uniform(-math.pi, math.pi)))
            if planner.state_valid(*p):
                return p

    out = []
    for k in range(n):
        a = pose(None)
        out.append((a, pose((a[0], a[1]) if k % 3 == 0 else None)))
    return out
