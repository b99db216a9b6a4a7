"""Reading mission files: the one override setter, paths relative to the file, the error lines
shared with machine files, and the shipped example data."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from planner.cli.main import app
from planner.data import example_mission, example_missions, missions_dir
from planner.errors import InputError
from planner.jsonio import json_clean, write_json
from planner.machines.paths import expand_wildcards
from planner.mission import (
    MissionError,
    apply_mission_overrides,
    load_mission,
    mission_json_schema,
)
from planner.mission.overrides import set_mission_value

SITE_MAP = missions_dir() / "sites" / "hanford_200w.geojson"
RUNNER = CliRunner()


def _auger(tmp_path: Path, **changes: object) -> Path:
    data = yaml.safe_load(example_mission("auger_3x3").read_text(encoding="utf-8"))
    data["site"] = {"map": str(missions_dir() / "sites" / "hanford_200w.geojson")}
    data.update(changes)
    p = tmp_path / "m.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return p


def test_override_with_a_unit_is_converted_to_the_fields_unit(tmp_path: Path) -> None:
    m = load_mission(
        _auger(tmp_path),
        {
            "points.A1.depth_m": {"value": 12.0, "unit": "cm"},
            "service.unload_s": {"value": 2.0, "unit": "min"},
            "planning.seed": 7,  # not in the file: created, then validated
        },
    )
    a1 = next(p for p in m.points if p.id == "A1")
    assert a1.depth_m == pytest.approx(0.12)
    assert m.service.unload_s == pytest.approx(120.0)
    assert m.planning.seed == 7


def test_override_into_a_soil_preset_makes_it_explicit(tmp_path: Path) -> None:
    m = load_mission(_auger(tmp_path), {"points.A3.soil.torque_Nm": 3.0})
    a3 = next(p for p in m.points if p.id == "A3")
    assert a3.soil_loads() == (3.0, 44.5)  # rocky's thrust kept (seed 8.1)


def test_wrong_overrides_name_the_path(tmp_path: Path) -> None:
    with pytest.raises(MissionError) as exc:
        load_mission(_auger(tmp_path), {"points.Z9.depth_m": 0.1})
    assert exc.value.field == "points.Z9.depth_m" and "A1" in str(exc.value)
    with pytest.raises(MissionError) as exc:
        load_mission(_auger(tmp_path), {"points.A1.depth_m": {"value": 3, "unit": "s"}})
    assert "points.A1.depth_m" in str(exc.value) and "time" in str(exc.value)
    with pytest.raises(MissionError) as exc:  # created, then refused by the schema
        load_mission(_auger(tmp_path), {"planning.sed": 1})
    assert exc.value.field == "planning.sed" and "allowed here" in str(exc.value)


def test_strict_setter_refuses_unknown_keys_and_copies() -> None:
    data: dict[str, object] = {"planning": {"seed": 0}, "points": [{"id": "A1", "depth_m": 0.1}]}
    out = apply_mission_overrides(data, {"points.A1.depth_m": 0.2}, "m.yaml")
    assert out["points"] == [{"id": "A1", "depth_m": 0.2}]
    assert data["points"] == [{"id": "A1", "depth_m": 0.1}]  # the input is not changed
    with pytest.raises(MissionError, match="keys there are"):
        set_mission_value(data, "planning.sed", 1, "m.yaml")


def test_wildcards_expand_over_names_and_indices() -> None:
    tree = {"points": [{"name": "A1"}, {"name": "A2"}], "pair": [1, 2]}
    assert expand_wildcards(tree, {"points.*.depth_m": 0.1, "x": 1}, "o") == {
        "points.A1.depth_m": 0.1,
        "points.A2.depth_m": 0.1,
        "x": 1,
    }
    assert expand_wildcards(tree, {"pair.*": 0}, "o") == {"pair.0": 0, "pair.1": 0}
    with pytest.raises(InputError, match="not a list or map"):
        expand_wildcards(tree, {"points.A1.name.*": 0}, "o")


def test_union_branch_names_stay_out_of_error_paths(tmp_path: Path) -> None:
    data = yaml.safe_load(example_mission("auger_3x3").read_text(encoding="utf-8"))
    data["points"][0]["soil"] = {"torque_Nm": -1.0, "thrust_N": 10.0}
    p = tmp_path / "m.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    with pytest.raises(MissionError) as exc:
        load_mission(p)
    assert exc.value.field.startswith("points.0.soil")
    assert "ExplicitSoil" not in str(exc.value) and "literal" not in str(exc.value)


def test_examples_ship_with_the_package() -> None:
    assert {"auger_3x3", "trailer_ablation"} <= set(example_missions())
    assert example_mission("auger_3x3.yaml") == example_mission("auger_3x3")
    with pytest.raises(InputError, match="examples are"):
        example_mission("nope")
    m = load_mission(example_mission("trailer_ablation"))  # its site paths resolve
    assert Path(m.site.map).is_file()


def test_json_has_no_nan_and_is_written_whole(tmp_path: Path) -> None:

    doc = {"a": math.nan, "b": [np.float64(1.5), np.int64(2)], "c": np.array([math.inf, 1.0])}
    assert json_clean(doc) == {"a": None, "b": [1.5, 2], "c": [None, 1.0]}
    with pytest.raises(TypeError):
        json_clean({"x": object()})
    out = tmp_path / "d" / "x.json"
    write_json(doc, out)
    assert out.read_text(encoding="utf-8").startswith("{") and not list(out.parent.glob("*.tmp"))


def test_a_wildcard_override_sets_every_point(tmp_path: Path) -> None:
    m = load_mission(_auger(tmp_path), {"points.*.depth_m": {"value": 50.0, "unit": "mm"}})
    assert [p.depth_m for p in m.points] == pytest.approx([0.05] * len(m.points))
    with pytest.raises(MissionError, match="matches nothing"):
        load_mission(_auger(tmp_path, points=[]), {"points.*.depth_m": 0.05})


def test_published_schema_is_up_to_date() -> None:
    published = json.loads((missions_dir() / "mission.schema.json").read_text())
    assert published == mission_json_schema(), (
        "run write_mission_schema(Path('missions/mission.schema.json'))"
    )


def test_every_schema_field_is_documented() -> None:
    schema = mission_json_schema()
    missing = []
    for name, d in schema["$defs"].items():
        for field, spec in d.get("properties", {}).items():
            if "description" not in spec and "$ref" not in spec and "allOf" not in spec:
                missing.append(f"{name}.{field}")
    for field, spec in schema["properties"].items():
        if "description" not in spec and "$ref" not in spec:
            missing.append(field)
    assert not missing, missing


def test_bundled_missions_load() -> None:
    m = load_mission(missions_dir() / "auger_3x3.yaml")
    assert m.mode == "onboard_auger" and len(m.points) == 9
    assert m.points[2].soil_loads() == (5.1, 44.5)  # rocky, seed 8.1
    a = load_mission(missions_dir() / "trailer_ablation.yaml")
    assert a.mode == "trailer_ablation" and a.samples_per_trip is None


def test_yaml_syntax_error_names_line_and_column(
    tmp_path: Path, write_yaml: Callable[..., Path]
) -> None:
    p = write_yaml("name: x\nmode: onboard_auger\npoints: [\n  {id: a,\n")
    res = RUNNER.invoke(app, ["check", str(p)])
    assert res.exit_code == 2
    assert "line" in res.output and "column" in res.output
    assert "Traceback" not in res.output


def test_unknown_field_lists_allowed_keys(
    tmp_path: Path, mission_dict: Callable[..., dict[str, Any]], write_yaml: Callable[..., Path]
) -> None:
    data = mission_dict()
    data["safety"] = {"obstacle_margn_m": 0.5}
    with pytest.raises(MissionError) as exc:
        load_mission(write_yaml(data))
    assert exc.value.field == "safety.obstacle_margn_m"
    assert "obstacle_margin_m" in str(exc.value)  # the allowed keys are listed


def test_missing_field_and_bad_mode(
    tmp_path: Path, mission_dict: Callable[..., dict[str, Any]], write_yaml: Callable[..., Path]
) -> None:
    data = mission_dict()
    del data["base"]
    data["mode"] = "drone"
    with pytest.raises(MissionError) as exc:
        load_mission(write_yaml(data))
    text = str(exc.value)
    assert "base: required field missing" in text
    assert "onboard_auger" in text and "trailer_ablation" in text  # allowed values


def test_bad_soil_and_duplicate_ids(
    tmp_path: Path, mission_dict: Callable[..., dict[str, Any]], write_yaml: Callable[..., Path]
) -> None:
    data = mission_dict()
    data["points"][0]["soil"] = "muddy"
    with pytest.raises(MissionError, match=r"points\.0\.soil"):
        load_mission(write_yaml(data))
    data = mission_dict()
    data["points"][1]["id"] = data["points"][0]["id"]
    with pytest.raises(MissionError, match="unique"):
        load_mission(write_yaml(data))


def test_overrides_by_point_id(
    tmp_path: Path, mission_dict: Callable[..., dict[str, Any]], write_yaml: Callable[..., Path]
) -> None:
    m = load_mission(write_yaml(mission_dict()), {"points.A2.depth_m": 0.05})
    assert m.points[1].depth_m == 0.05
    with pytest.raises(MissionError, match="no item"):
        load_mission(write_yaml(mission_dict()), {"points.ZZ.depth_m": 0.05})


@pytest.mark.parametrize(
    ("lonlat", "words"),
    [
        ((-119.60, 46.5546), "outside the site boundary"),
        # inside obstacle "tank vault 241-A", centre (-80, -20) m local
        (None, "inside obstacle"),
    ],
)
def test_point_off_site_or_on_obstacle_is_bad_input(
    tmp_path: Path,
    lonlat: tuple[float, float] | None,
    words: str,
    mission_dict: Callable[..., dict[str, Any]],
    write_yaml: Callable[..., Path],
) -> None:
    from planner.routing.site import load_site

    data = mission_dict()
    if lonlat is None:
        lon, lat = load_site(SITE_MAP).frame.to_lonlat(-80.0, -20.0)
        lonlat = (float(lon), float(lat))
    data["points"][0]["lon_deg"], data["points"][0]["lat_deg"] = lonlat
    res = RUNNER.invoke(app, ["check", str(write_yaml(data))])
    assert res.exit_code == 2, res.output
    assert words in res.output and "points[0]" in res.output


def test_depth_beyond_the_arm_is_bad_input(
    tmp_path: Path, mission_dict: Callable[..., dict[str, Any]], write_yaml: Callable[..., Path]
) -> None:
    data = mission_dict()
    data["points"][0]["depth_m"] = 0.20
    res = RUNNER.invoke(app, ["check", str(write_yaml(data))])
    assert res.exit_code == 2
    assert "0.140 m" in res.output and "depth_m" in res.output


def test_check_accepts_the_bundled_mission() -> None:
    res = RUNNER.invoke(app, ["check", str(missions_dir() / "auger_3x3.yaml")])
    assert res.exit_code == 0, res.output
    assert "9 points" in res.output
