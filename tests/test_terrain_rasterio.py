"""The DEM reader against small GeoTIFFs written here with rasterio: a known inclined plane in UTM
(another CRS than the site's), stored as scaled integers with an offset, with nodata cells, in
metres, international feet and US survey feet."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
import rasterio
from pyproj import Transformer
from rasterio.transform import from_origin
from typer.testing import CliRunner

from planner.cli.main import app
from planner.machines import repo_root
from planner.routing.site import Site, load_site
from planner.routing.terrain import VERTICAL_UNITS, TerrainError, load_terrain

SITE = repo_root() / "missions" / "sites" / "hanford_200w.geojson"
UTM = "EPSG:32611"
# The plane, in UTM metres: z = Z0 + GX·(E − E0) + GY·(N − N0).
Z0, GX, GY = 200.0, 0.03, -0.05


def _nearest_cell_m(cell_m: float) -> float:
    """Largest error of a nearest-cell lookup on the plane: |∇z| · half the cell diagonal."""
    return float(np.hypot(GX, GY)) * cell_m * np.sqrt(0.5) + 2e-3


@pytest.fixture(scope="module")
def site() -> Site:
    return load_site(SITE)


def _utm_box(site: Site, pad_m: float = 60.0) -> tuple[float, float, float, float]:
    minx, miny, maxx, maxy = site.boundary.bounds
    xs = np.array([minx, maxx, maxx, minx]) + np.array([-1, 1, 1, -1]) * pad_m
    ys = np.array([miny, miny, maxy, maxy]) + np.array([-1, -1, 1, 1]) * pad_m
    lon, lat = site.frame.to_lonlat(xs, ys)
    e, n = Transformer.from_crs("EPSG:4326", UTM, always_xy=True).transform(lon, lat)
    return float(np.min(e)), float(np.min(n)), float(np.max(e)), float(np.max(n))


def _plane_m(e: np.ndarray, n: np.ndarray, e0: float, n0: float) -> np.ndarray:
    return Z0 + GX * (e - e0) + GY * (n - n0)


def _write(
    path: Path,
    site: Site,
    unit_m: float = 1.0,
    scale: float = 1.0,
    offset: float = 0.0,
    dtype: str = "float32",
    nodata: float | None = None,
    holes: list[tuple[int, int]] | None = None,
    band_unit: str | None = None,
    cell: float = 5.0,
    crs: str = UTM,
) -> tuple[Path, float, float]:
    """A GeoTIFF of the plane over the site, in UTM (cell in m) or WGS84 lon/lat (``crs``
    EPSG:4326, cell in degrees), heights stored in ``unit_m`` metres per unit as
    raw = (z/unit − offset)/scale. Returns (path, E0, N0) of the plane (UTM)."""
    e_min, n_min, e_max, n_max = _utm_box(site)
    x_min, y_min, x_max, y_max = e_min, n_min, e_max, n_max
    if crs != UTM:
        to_ll = Transformer.from_crs(UTM, crs, always_xy=True)
        xs, ys = to_ll.transform([e_min, e_max, e_max, e_min], [n_min, n_min, n_max, n_max])
        x_min, y_min, x_max, y_max = min(xs), min(ys), max(xs), max(ys)
    w, h = int(np.ceil((x_max - x_min) / cell)), int(np.ceil((y_max - y_min) / cell))
    X, Y = np.meshgrid(x_min + cell * (np.arange(w) + 0.5), y_max - cell * (np.arange(h) + 0.5))
    E, N = X, Y
    if crs != UTM:
        E, N = Transformer.from_crs(crs, UTM, always_xy=True).transform(X, Y)
    raw = (_plane_m(np.asarray(E), np.asarray(N), e_min, n_min) / unit_m - offset) / scale
    if np.dtype(dtype).kind == "i":
        raw = np.rint(raw)
    data = raw.astype(dtype)
    for r, c in holes or []:
        data[r, c] = nodata
    profile = {
        "driver": "GTiff", "height": h, "width": w, "count": 1, "dtype": dtype, "crs": crs,
        "transform": from_origin(x_min, y_max, cell, cell), "nodata": nodata,
    }  # fmt: skip
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(data, 1)
        ds.scales = (scale,)
        ds.offsets = (offset,)
        if band_unit is not None:
            ds.units = (band_unit,)
    return path, e_min, n_min


def _expected(
    site: Site, terrain_x: np.ndarray, terrain_y: np.ndarray, e0: float, n0: float
) -> np.ndarray:
    lon, lat = site.frame.to_lonlat(terrain_x, terrain_y)
    e, n = Transformer.from_crs("EPSG:4326", UTM, always_xy=True).transform(lon, lat)
    return _plane_m(np.asarray(e), np.asarray(n), e0, n0)


def _inside(site: Site, n: int = 400) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    minx, miny, maxx, maxy = site.boundary.bounds
    import shapely

    x = rng.uniform(minx, maxx, 4 * n)
    y = rng.uniform(miny, maxy, 4 * n)
    keep = shapely.contains_xy(site.boundary, x, y)
    return x[keep][:n], y[keep][:n]


def test_plane_in_utm_comes_back_in_the_site_frame(tmp_path: Path, site: Site) -> None:
    path, e0, n0 = _write(tmp_path / "plane.tif", site)
    t = load_terrain(path, site, cell_m=2.0)
    x, y = _inside(site)
    # nearest cell of the 2 m grid, plus float32 storage
    err = np.abs(t.elevation_m(x, y) - _expected(site, x, y, e0, n0))
    assert err.max() < _nearest_cell_m(2.0)
    # at the grid nodes themselves, bilinear on a plane is exact up to the UTM/local curvature
    gx = t.x0_m + t.cell_m * np.arange(t.z_m.shape[1])
    gy = t.y0_m + t.cell_m * np.arange(t.z_m.shape[0])
    X, Y = np.meshgrid(gx, gy)
    import shapely

    inner = shapely.contains_xy(site.boundary, X, Y)
    err = np.abs(t.z_m - _expected(site, X, Y, e0, n0).reshape(X.shape))[inner]
    assert err.max() < 2e-3
    # grade: the plane's steepest slope, atan(|∇z|), everywhere inside
    slope = t.max_slope_rad()[inner]
    assert np.allclose(slope, np.arctan(np.hypot(GX, GY)), atol=2e-3)
    assert t.vertical_unit == "m" and "assumed" in t.source


def test_geographic_dem_is_reprojected(tmp_path: Path, site: Site) -> None:
    # 4e-5 deg: about 3 m east and 4.4 m north at 46.55° N
    path, e0, n0 = _write(tmp_path / "ll.tif", site, cell=4e-5, crs="EPSG:4326")
    t = load_terrain(path, site, cell_m=2.0)
    x, y = _inside(site)
    err = np.abs(t.elevation_m(x, y) - _expected(site, x, y, e0, n0))
    assert err.max() < _nearest_cell_m(2.0)


@pytest.mark.parametrize(
    ("unit", "band_unit", "declared"),
    [
        ("ft", "ft", None),  # the file says feet
        ("ft", "foot", None),
        ("us_ft", "US survey foot", None),
        ("ft", None, "ft"),  # the file says nothing; the user declares feet
        ("us_ft", None, "us_ft"),
        ("m", "metre", None),
    ],
)
def test_vertical_units_scale_and_offset(
    tmp_path: Path, site: Site, unit: str, band_unit: str | None, declared: str | None
) -> None:
    # int16 raw counts of 1 cm around an offset: the reader must apply both
    path, e0, n0 = _write(
        tmp_path / "dem.tif", site, unit_m=VERTICAL_UNITS[unit], scale=0.01,
        offset=round(Z0 / VERTICAL_UNITS[unit]),
        dtype="int16", band_unit=band_unit,
    )  # fmt: skip
    t = load_terrain(path, site, cell_m=2.0, vertical_unit=declared)
    x, y = _inside(site)
    err = np.abs(t.elevation_m(x, y) - _expected(site, x, y, e0, n0))
    assert err.max() < _nearest_cell_m(2.0) + 0.01 * VERTICAL_UNITS[unit]  # + one count
    assert t.vertical_unit == unit


def test_declared_unit_wins_over_the_file_with_a_warning(
    tmp_path: Path, site: Site, caplog: pytest.LogCaptureFixture
) -> None:
    path, e0, n0 = _write(tmp_path / "dem.tif", site, unit_m=VERTICAL_UNITS["us_ft"],
                          band_unit="ft")  # fmt: skip
    with caplog.at_level(logging.WARNING, logger="planner"):
        t = load_terrain(path, site, cell_m=4.0, vertical_unit="us_ft")
    assert "using the declared us_ft" in caplog.text
    x, y = _inside(site)
    assert np.max(np.abs(t.elevation_m(x, y) - _expected(site, x, y, e0, n0))) < _nearest_cell_m(4)


def test_nodata_is_masked(tmp_path: Path, site: Site) -> None:
    # holes in the padding around the site: ignored, and no -9999 leaks into the site
    path, e0, n0 = _write(
        tmp_path / "holes.tif", site, nodata=-9999.0, holes=[(0, 0), (1, 1), (0, 5), (2, 0)]
    )
    t = load_terrain(path, site, cell_m=2.0)
    assert float(t.z_m.min()) > 150.0
    x, y = _inside(site)
    err = np.abs(t.elevation_m(x, y) - _expected(site, x, y, e0, n0))
    assert err.max() < _nearest_cell_m(2.0)
    # a hole inside the site: the DEM does not cover it, and the error says where
    with rasterio.open(path) as ds:
        h, w = ds.height, ds.width
    holes = [(h // 2 + i, w // 2 + j) for i in range(4) for j in range(4)]
    path2, _, _ = _write(tmp_path / "hole_in.tif", site, nodata=-9999.0, holes=holes)
    with pytest.raises(TerrainError, match=r"does not cover the site: \d+\.\d % .*lon -119"):
        load_terrain(path2, site, cell_m=2.0)


def test_bad_units_are_refused(tmp_path: Path, site: Site) -> None:
    path, _, _ = _write(tmp_path / "furlong.tif", site, band_unit="furlong")
    with pytest.raises(TerrainError, match="'furlong', a unit this reader does not know"):
        load_terrain(path, site)
    t = load_terrain(path, site, cell_m=4.0, vertical_unit="m")  # declared: fine
    assert t.vertical_unit == "m"
    with pytest.raises(TerrainError, match="vertical unit 'yards' is unknown"):
        load_terrain(path, site, vertical_unit="yards")


def test_route_cli_takes_the_vertical_unit(tmp_path: Path, site: Site) -> None:
    path, _, _ = _write(tmp_path / "dem.tif", site, unit_m=VERTICAL_UNITS["ft"])
    lon, lat = site.frame.to_lonlat(-167.0, -125.0)
    glon, glat = site.frame.to_lonlat(-60.0, 60.0)
    base = [
        "route", str(SITE), "--from", f"{float(lon):.7f},{float(lat):.7f},90",
        "--to", f"{float(glon):.7f},{float(glat):.7f},90", "--iterations", "100",
    ]  # fmt: skip
    runner = CliRunner()
    res = runner.invoke(
        app, [*base, "--terrain", str(path), "--terrain-vertical-unit", "ft", "--json", "-"]
    )
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, [*base, "--terrain-vertical-unit", "ft"])
    assert res.exit_code == 2 and "needs --terrain" in res.output
    res = runner.invoke(app, [*base, "--terrain", str(path), "--terrain-vertical-unit", "yd"])
    assert res.exit_code == 2 and "unknown" in res.output and "Traceback" not in res.output
