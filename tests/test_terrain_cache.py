"""The terrain read from a DEM is kept by content address (planner.routing.terrain): the next
read of the same files for the same site loads it, and any change of the files, the site's
grid or the unit reads the DEM again."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
import rasterio

from planner.machines import repo_root
from planner.routing.site import Site, load_site
from planner.routing.terrain import Terrain, load_terrain

SITES = repo_root() / "missions" / "sites"
DEM = SITES / "hanford_200w_dem.asc"


@pytest.fixture
def site() -> Site:
    return load_site(SITES / "hanford_200w.geojson")


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("PLANNER_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _same(a: Terrain, b: Terrain) -> None:
    assert (a.x0_m, a.y0_m, a.cell_m, a.source, a.vertical_unit) == (
        b.x0_m, b.y0_m, b.cell_m, b.source, b.vertical_unit,
    )  # fmt: skip
    for name in ("z_m", "dzdx", "dzdy"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def _refuse_reading(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*_a: object, **_k: object) -> None:
        raise AssertionError("the DEM was read again")

    monkeypatch.setattr(rasterio, "open", refuse)


def test_a_second_read_loads_the_kept_terrain(
    site: Site, cache: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    first = load_terrain(DEM, site)
    assert len(list((cache / "terrain").glob("*.npz"))) == 1
    _refuse_reading(monkeypatch)
    _same(load_terrain(DEM, site), first)


def test_other_files_grid_or_unit_read_the_dem_again(
    site: Site, cache: Path, tmp_path: Path
) -> None:
    dem = tmp_path / "dem.asc"
    dem.write_bytes(DEM.read_bytes())
    (tmp_path / "dem.prj").write_bytes(DEM.with_suffix(".prj").read_bytes())
    base = load_terrain(dem, site)
    load_terrain(dem, site, cell_m=2.0)
    load_terrain(dem, site, vertical_unit="ft")
    # the same heights one metre up: another file, another terrain
    lines = dem.read_text(encoding="utf-8").splitlines()
    head = [ln for ln in lines if ln[:1].isalpha()]
    rows = [" ".join(f"{float(v) + 1.0:g}" for v in ln.split()) for ln in lines[len(head) :]]
    dem.write_text("\n".join(head + rows) + "\n", encoding="utf-8")
    raised = load_terrain(dem, site)
    assert len(list((cache / "terrain").glob("*.npz"))) == 4
    np.testing.assert_allclose(raised.z_m, base.z_m + 1.0, atol=1e-9)


def test_no_cache_folder_keeps_nothing(site: Site, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PLANNER_CACHE_DIR", "off")
    a = load_terrain(DEM, site)
    b = load_terrain(DEM, site)
    _same(a, b)


def test_a_broken_kept_file_is_read_again(
    site: Site, cache: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    first = load_terrain(DEM, site)
    (kept,) = (cache / "terrain").glob("*.npz")
    kept.write_bytes(b"not an npz")
    _same(load_terrain(DEM, site), first)


def test_the_unit_warning_is_given_again_from_the_kept_terrain(
    site: Site, cache: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    import rasterio.transform

    path = tmp_path / "ft.tif"
    minx, miny, maxx, maxy = site.boundary.bounds
    lon0, lat0 = site.frame.to_lonlat(np.array([minx - 50.0]), np.array([maxy + 50.0]))
    lon1, lat1 = site.frame.to_lonlat(np.array([maxx + 50.0]), np.array([miny - 50.0]))
    w, h = 80, 80
    dx, dy = (float(lon1[0]) - float(lon0[0])) / w, (float(lat0[0]) - float(lat1[0])) / h
    profile = {
        "driver": "GTiff", "height": h, "width": w, "count": 1, "dtype": "float32",
        "crs": "EPSG:4326",
        "transform": rasterio.transform.from_origin(float(lon0[0]), float(lat0[0]), dx, dy),
    }  # fmt: skip
    with rasterio.open(path, "w", **profile) as ds:
        ds.write(np.full((h, w), 100.0, np.float32), 1)
        ds.units = ("ft",)
    for _ in range(2):
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="planner"):
            t = load_terrain(path, site, vertical_unit="m")
        assert "using the declared m" in caplog.text
        assert np.allclose(t.z_m, 100.0)
