"""The distance field's disk cache (ClearanceMap.cached): the same site loads the same arrays,
another site or setting is another entry, a broken file is rebuilt, the cache is bounded and
can be turned off."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from planner.machines.loader import repo_root
from planner.routing import load_site, site_from_geojson
from planner.routing.ompl_planner import (
    CLEARANCE_CACHE_KEEP,
    ClearanceMap,
    clearance_cache_dir,
)

SITE = repo_root() / "missions" / "sites" / "hanford_200w.geojson"


def _square(d: float, obstacle: bool) -> object:
    lon0, lat0 = -119.6, 46.5

    def box(h: float, dx: float = 0.0) -> list[list[list[float]]]:
        x, y = lon0 + dx, lat0
        return [[[x - h, y - h], [x + h, y - h], [x + h, y + h], [x - h, y + h], [x - h, y - h]]]

    feats = [
        {
            "type": "Feature",
            "properties": {"kind": "boundary"},
            "geometry": {"type": "Polygon", "coordinates": box(d)},
        }
    ]
    if obstacle:
        feats.append(
            {
                "type": "Feature",
                "properties": {"kind": "obstacle", "name": "pile"},
                "geometry": {"type": "Polygon", "coordinates": box(0.0001, 0.0003)},
            }
        )
    return site_from_geojson({"type": "FeatureCollection", "features": feats})


def test_same_site_loads_the_same_field(tmp_path: Path) -> None:
    site = load_site(SITE)
    built = ClearanceMap.build(site)
    first = ClearanceMap.cached(site, cache_dir=tmp_path)
    files = list((tmp_path / "clearance").glob("*.npz"))
    assert len(files) == 1
    again = ClearanceMap.cached(site, cache_dir=tmp_path)
    for cm in (first, again):
        assert (cm.x0_m, cm.y0_m, cm.cell_m) == (built.x0_m, built.y0_m, built.cell_m)
        assert np.array_equal(cm.clear_m, built.clear_m)
        assert np.array_equal(cm.hazard_s_per_m, built.hazard_s_per_m)


def test_other_geometry_or_cell_budget_is_another_entry(tmp_path: Path) -> None:
    a, b = _square(0.0008, False), _square(0.0008, True)
    ca = ClearanceMap.cached(a, cache_dir=tmp_path)  # type: ignore[arg-type]
    cb = ClearanceMap.cached(b, cache_dir=tmp_path)  # type: ignore[arg-type]
    ClearanceMap.cached(a, max_cells=100_000, cache_dir=tmp_path)  # type: ignore[arg-type]
    assert len(list((tmp_path / "clearance").glob("*.npz"))) == 3
    assert not np.array_equal(ca.clear_m, cb.clear_m)
    assert np.array_equal(cb.clear_m, ClearanceMap.build(b).clear_m)  # type: ignore[arg-type]


def test_a_broken_file_is_rebuilt(tmp_path: Path) -> None:
    site = _square(0.0008, True)
    ClearanceMap.cached(site, cache_dir=tmp_path)  # type: ignore[arg-type]
    (f,) = (tmp_path / "clearance").glob("*.npz")
    f.write_bytes(b"not a zip")
    cm = ClearanceMap.cached(site, cache_dir=tmp_path)  # type: ignore[arg-type]
    assert np.array_equal(cm.clear_m, ClearanceMap.build(site).clear_m)  # type: ignore[arg-type]
    with np.load(f) as data:  # written again, whole
        assert data["clear_m"].shape == cm.clear_m.shape


def test_the_cache_is_bounded_and_leaves_other_files(tmp_path: Path) -> None:
    folder = tmp_path / "clearance"
    folder.mkdir()
    mine = folder / "notes.npz"
    mine.write_bytes(b"a file the cache did not write")
    for k in range(CLEARANCE_CACHE_KEEP + 2):
        ClearanceMap.cached(_square(0.0004 + 0.00001 * k, False), cache_dir=tmp_path)  # type: ignore[arg-type]
    kept = [p for p in folder.glob("*.npz") if p != mine]
    assert len(kept) == CLEARANCE_CACHE_KEEP and mine.exists()


def test_cache_folder_setting(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("PLANNER_CACHE_DIR", str(tmp_path / "c"))
    assert clearance_cache_dir() == tmp_path / "c"
    monkeypatch.setenv("PLANNER_CACHE_DIR", "off")
    assert clearance_cache_dir() is None
    ClearanceMap.cached(_square(0.0008, False))  # type: ignore[arg-type]
    assert not (tmp_path / "c").exists()
    monkeypatch.delenv("PLANNER_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert clearance_cache_dir() == tmp_path / "xdg" / "planner"
