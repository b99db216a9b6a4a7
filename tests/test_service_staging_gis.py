"""The service stages the GIS forms of a mission (``points: {file}``, ``site.terrain: {file,
vertical_unit}``) like its other files: copied into the job's own folder, paths rewritten, so
the staged mission loads to the same points and terrain as the submitted one."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import yaml

from planner.machines import repo_root
from planner.mission import load_mission
from planner.service.paths import PathRefused
from planner.service.staging import MISSION_FILE, stage_mission, write_staged

MISSIONS = repo_root() / "missions"


def _root(tmp_path: Path) -> Path:
    root = tmp_path / "root"
    shutil.copytree(MISSIONS / "sites", root / "sites")
    data = yaml.safe_load((MISSIONS / "auger_3x3.yaml").read_text())
    features = [
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [p["lon_deg"], p["lat_deg"]]},
            "properties": {"id": p["id"]},
        }
        for p in data["points"]
    ]
    (root / "pts").mkdir()
    (root / "pts" / "s.geojson").write_text(
        json.dumps({"type": "FeatureCollection", "features": features})
    )
    return root


def _doc() -> dict[str, object]:
    data = yaml.safe_load((MISSIONS / "auger_3x3.yaml").read_text())
    data["site"]["terrain"] = {"file": data["site"]["terrain"], "vertical_unit": "ft"}
    data["points"] = {"file": "pts/s.geojson", "depth_m": 0.11}
    return data


def test_points_file_and_terrain_spec_are_staged(tmp_path: Path) -> None:
    root = _root(tmp_path)
    doc = _doc()
    staged = stage_mission(yaml.safe_dump(doc).encode(), "application/yaml", root)
    assert "points/s.geojson" in staged.files
    assert "site/terrain/hanford_200w_dem.asc" in staged.files
    assert "site/terrain/hanford_200w_dem.prj" in staged.files
    folder = write_staged(staged.files, tmp_path / "job")
    m = load_mission(folder / MISSION_FILE)
    assert m.site.terrain_vertical_unit == "ft"
    assert m.site.terrain_file == str((folder / "site/terrain/hanford_200w_dem.asc").resolve())
    want = yaml.safe_load((MISSIONS / "auger_3x3.yaml").read_text())["points"]
    assert [(p.id, p.lon_deg, p.lat_deg, p.depth_m) for p in m.points] == [
        (p["id"], p["lon_deg"], p["lat_deg"], 0.11) for p in want
    ]


def test_a_points_file_outside_the_data_root_is_refused(tmp_path: Path) -> None:
    root = _root(tmp_path)
    doc = {**_doc(), "points": {"file": "../outside.csv"}}
    (tmp_path / "outside.csv").write_text("id,lon_deg,lat_deg\n")
    with pytest.raises(PathRefused):
        stage_mission(yaml.safe_dump(doc).encode(), "application/yaml", root)
