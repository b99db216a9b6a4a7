"""Strict input: UTF-8 (BOM or not) YAML without duplicate keys and with YAML 1.2 numbers,
finite and plausible numbers, messages that name the file and the field once, and a partial
``mount:`` filled from the arm's own mounting."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from planner.cli.main import app
from planner.data import missions_dir, models_dir
from planner.errors import DatasetError, InputError, ModelFileError
from planner.ident.logs import read_dataset
from planner.machines import load_arm, load_vehicle
from planner.mission import load_mission, prepare_mission
from planner.mission.poses import load_mount
from planner.mission.schema import MountSpec
from planner.yamlio import YamlFileError, load_yaml, loads_yaml

RUNNER = CliRunner()
ROOT = Path(__file__).resolve().parents[1]  # the repository (every YAML file in it)
SITE = missions_dir() / "sites" / "hanford_200w.geojson"


def _mission(mode: str = "onboard_auger", **extra: Any) -> dict[str, Any]:
    data: dict[str, Any] = {
        "name": "strict",
        "mode": mode,
        "site": {"map": str(SITE)},
        "base": {"lon_deg": -119.6271752, "lat_deg": 46.5538615, "heading_deg": 90.0},
        "points": [{"id": "A1", "lon_deg": -119.626621, "lat_deg": 46.5546352, "depth_m": 0.1}],
        "planning": {"route_max_iterations": 200, "verify": False},
    }
    data.update(extra)
    return data


def _write(tmp_path: Path, text: str | bytes, name: str = "m.yaml") -> Path:
    p = tmp_path / name
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text, encoding="utf-8")
    return p


# --------------------------------------------------------------------------- yamlio


def test_yaml_12_numbers_and_booleans() -> None:
    d = loads_yaml(
        "a: 4e-1\nb: 2e-06\nc: 10\nd: 1.5\ne: 1e5\nf: -.5e3\ng: 1_000\nh: yes\ni: off\n"
        "j: true\nk: False\nl: .inf\nm: x1e5\nn: 0.1\n",
        "t",
    )
    assert d["a"] == 0.4 and d["b"] == 2e-6 and d["e"] == 1e5 and d["f"] == -500.0
    assert isinstance(d["c"], int) and d["c"] == 10 and d["g"] == 1000 and d["d"] == 1.5
    assert d["h"] == "yes" and d["i"] == "off"  # YAML 1.1 booleans are strings in 1.2
    assert d["j"] is True and d["k"] is False
    assert math.isinf(d["l"]) and d["m"] == "x1e5" and d["n"] == 0.1


def test_duplicate_keys_refused_with_their_path_and_lines() -> None:
    with pytest.raises(YamlFileError) as e:
        loads_yaml("name: x\npoints: []\nsite: {}\npoints: [1]\n", "m.yaml")
    assert e.value.field == "points" and "lines 2 and 4" in str(e.value)
    assert str(e.value).count("points") == 1
    with pytest.raises(YamlFileError) as e:
        loads_yaml("a:\n  b: 1\n  c: 2\n  b: 3\n", "m.yaml")
    assert e.value.field == "a.b"
    with pytest.raises(YamlFileError, match="given twice"):
        loads_yaml("{x: 1, x: 2}", "m.yaml")
    # merge keys are not duplicates: a key after <<: *base overrides the merged one
    assert loads_yaml("b: &b {x: 1, y: 2}\nc:\n  <<: *b\n  x: 3\n", "m")["c"] == {"x": 3, "y": 2}


def test_encodings(tmp_path: Path) -> None:
    assert load_yaml(_write(tmp_path, b"\xef\xbb\xbfa: caf\xc3\xa9\n")) == {"a": "café"}
    with pytest.raises(YamlFileError, match=r"not UTF-8 text.*line 2") as e:
        load_yaml(_write(tmp_path, "a: 1\nb: café\n".encode("latin-1")))
    assert e.value.path.endswith("m.yaml")
    with pytest.raises(YamlFileError, match="UTF-16"):
        load_yaml(_write(tmp_path, "a: 1\n".encode("utf-16")))
    with pytest.raises(YamlFileError, match="binary"):
        load_yaml(_write(tmp_path, bytes(range(256)) * 4))
    with pytest.raises(YamlFileError, match="control character U\\+0007 at line 1"):
        load_yaml(_write(tmp_path, "a: \x07\n"))
    with pytest.raises(YamlFileError, match="no such file"):
        load_yaml(tmp_path / "absent.yaml")
    with pytest.raises(YamlFileError, match="folder"):
        load_yaml(tmp_path)


def test_alias_bomb_refused() -> None:
    text = "a: &a [x, x, x, x, x, x, x, x, x]\n"
    prev = "a"
    for k in "bcdefgh":
        text += f"{k}: &{k} [{', '.join([f'*{prev}'] * 9)}]\n"
        prev = k
    with pytest.raises(YamlFileError, match="aliases"):
        loads_yaml(text, "bomb.yaml")
    assert loads_yaml("a: &x [1, 2]\nb: *x\n", "ok") == {"a": [1, 2], "b": [1, 2]}


def test_every_bundled_yaml_file_reads_as_before() -> None:
    files = [
        p for p in ROOT.rglob("*.yaml") if "adversarial" not in p.parts and ".venv" not in p.parts
    ]
    assert files
    for p in files:
        strict = load_yaml(p)
        if p.name == "auger_arm.yaml":
            continue  # "-1.0e4" was a string to PyYAML (YAML 1.1); the same number now
        assert strict == yaml.safe_load(p.read_text(encoding="utf-8")), p


# --------------------------------------------------------------------------- other readers


def test_machine_file_duplicate_key_names_the_machine_file(tmp_path: Path) -> None:
    text = (models_dir() / "trailer_arm.yaml").read_text(encoding="utf-8")
    p = _write(tmp_path, text + "\nname: twice\n", "arm.yaml")
    with pytest.raises(ModelFileError) as e:
        load_arm(p)
    assert e.value.path == str(p) and e.value.field == "name"


@pytest.mark.xfail(
    reason="needs reliab's planner/ident/logs.py hunk (_read_manifest through load_yaml), which "
    "the lead ports after the ident rewrite; remove this mark then",
    strict=False,
)
def test_joint_log_description_is_strict(tmp_path: Path) -> None:
    src = missions_dir() / "joint_logs" / "trailer_forearm"
    ds = tmp_path / "ds"
    shutil.copytree(src, ds)
    read_dataset(ds)  # as shipped: fine
    manifest = ds / "dataset.yaml"
    manifest.write_bytes(manifest.read_bytes() + b"\njoint: forearm\n")
    with pytest.raises(DatasetError, match="joint: given twice"):
        read_dataset(ds)
    manifest.write_bytes(manifest.read_bytes().replace(b"\njoint: forearm\n", b"\n# \xe9\n"))
    with pytest.raises(DatasetError, match="not UTF-8"):
        read_dataset(ds)


def test_study_file_duplicate_key_is_exit_2(tmp_path: Path) -> None:
    text = (missions_dir() / "studies" / "auger_drill_screen.yaml").read_text("utf-8")
    p = _write(tmp_path, text + "\nname: again\n", "study.yaml")
    shutil.copytree(missions_dir() / "studies" / "base", tmp_path / "base")
    res = RUNNER.invoke(app, ["batch", str(p), "--dry-run"])
    assert res.exit_code == 2 and "given twice" in res.stderr and "study.yaml" in res.stderr


# --------------------------------------------------------------------------- missions


def test_yaml_12_number_in_a_mission(tmp_path: Path) -> None:
    text = yaml.safe_dump(_mission(), sort_keys=False).replace("depth_m: 0.1", "depth_m: 1e-1")
    assert load_mission(_write(tmp_path, text)).points[0].depth_m == pytest.approx(0.1)


def test_nan_is_not_reported_as_a_bound(tmp_path: Path) -> None:
    text = yaml.safe_dump(_mission(), sort_keys=False).replace(
        "heading_deg: 90.0", "heading_deg: .nan"
    )
    res = RUNNER.invoke(app, ["check", str(_write(tmp_path, text))])
    assert res.exit_code == 2
    assert "finite" in res.stderr and "180" not in res.stderr and "360" not in res.stderr
    assert res.stderr.count("base.heading_deg") == 1


def test_override_error_names_the_mission_not_the_bundled_model(tmp_path: Path) -> None:
    m = _mission(machines={"arm_overrides": {"joints.spindle.motor.Ra_ohm": -1.0}})
    p = _write(tmp_path, yaml.safe_dump(m, sort_keys=False))
    res = RUNNER.invoke(app, ["check", str(p)])
    assert res.exit_code == 2
    err = res.stderr
    assert str(p) in err and "machines.arm_overrides.joints.spindle.motor.Ra_ohm" in err
    assert "models/auger_arm.yaml" not in err and "override of auger_arm" in err


def test_implausible_machine_values_refused_in_files_and_overrides(tmp_path: Path) -> None:
    with pytest.raises(ModelFileError, match="max_speed_m_per_s: 100 m/s is not plausible"):
        load_vehicle("guide_vehicle", {"limits.max_speed_m_per_s": 100.0})
    with pytest.raises(ModelFileError, match="not plausible"):
        load_arm("auger_arm", {"joints.spindle.motor.I_peak_A": 1e6})
    load_vehicle("guide_vehicle", {"limits.max_speed_m_per_s": 8.0})  # a faster gearbox: fine
    # a user's own machine file, not only overrides
    text = (models_dir() / "guide_vehicle.yaml").read_text("utf-8")
    text = text.replace("max_decel_m_per_s2: {value: 2.0,", "max_decel_m_per_s2: {value: 50.0,")
    p = _write(tmp_path, text, "fast.yaml")
    with pytest.raises(ModelFileError, match=r"limits\.max_decel_m_per_s2: 50 m/s2 is not plaus"):
        load_vehicle(p)


def test_check_refuses_what_plan_refuses(tmp_path: Path) -> None:
    for extra, field in [
        ({"machines": {"vehicle_payload_kg": 1000.0}}, "machines.vehicle_payload_kg"),
        ({"machines": {"arm": "trailer_arm"}}, "machines.arm"),
        ({"auger": {"sample_mass_kg": 20.0}}, "auger.sample_mass_kg"),
        ({"machines": {"vehicle_overrides": {"limits.max_speed_m_per_s": 100}}}, "max_speed"),
    ]:
        p = _write(tmp_path, yaml.safe_dump(_mission(**extra), sort_keys=False))
        for cmd in (["check", str(p)], ["plan", str(p), "--out", str(tmp_path / "o")]):
            res = RUNNER.invoke(app, cmd)
            assert res.exit_code == 2, (cmd, res.output)
            assert field in res.stderr and len(res.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "o").exists()


def test_partial_mount_in_trailer_mode_keeps_the_trailer_arms_values(tmp_path: Path) -> None:
    arm = load_arm("trailer_arm")
    default = load_mount(arm, None, 0.36)
    # restating the documented reach only: everything else from config/arm_mounts.yaml
    partial = load_mount(arm, MountSpec.model_validate({"work_reach_m": 0.9}), 0.36)
    np.testing.assert_allclose(partial.origin_m, default.origin_m)
    np.testing.assert_allclose(partial.R_carrier_from_arm, default.R_carrier_from_arm)
    assert partial.work_reach_m == pytest.approx(0.9)
    # one coordinate given: that one is the mission's
    yawed = load_mount(arm, MountSpec.model_validate({"axis_yaw_deg": 90.0}), 0.36)
    np.testing.assert_allclose(yawed.origin_m, default.origin_m)
    assert not np.allclose(yawed.R_carrier_from_arm, default.R_carrier_from_arm)
    # and the mission's stops are the same as with no mount at all
    a = _mission("trailer_ablation")
    b = _mission("trailer_ablation", mount={"work_reach_m": 0.9})
    pa = prepare_mission(load_mission(_write(tmp_path, yaml.safe_dump(a), "a.yaml")))
    pb = prepare_mission(load_mission(_write(tmp_path, yaml.safe_dump(b), "b.yaml")))
    assert [len(s.candidates) for s in pa.stops] == [len(s.candidates) for s in pb.stops]
    assert all(len(s.candidates) > 0 for s in pb.stops)


def test_errors_without_a_file_name_get_the_mission_file(tmp_path: Path) -> None:
    m = _mission(base={"lon_deg": -119.0, "lat_deg": 46.5538615})
    p = _write(tmp_path, yaml.safe_dump(m, sort_keys=False))
    res = RUNNER.invoke(app, ["check", str(p)])
    assert res.exit_code == 2 and res.stderr.startswith(f"error: {p}: ")
    with pytest.raises(InputError):
        prepare_mission(load_mission(p))


def test_radio_on_a_site_without_an_operator_station_is_refused_by_check(tmp_path: Path) -> None:
    site = json.loads(SITE.read_text(encoding="utf-8"))
    site["features"] = [f for f in site["features"] if f["properties"].get("kind") != "base"]
    (tmp_path / "nobase.geojson").write_text(json.dumps(site), encoding="utf-8")
    m = _mission(site={"map": "nobase.geojson"})
    p = _write(tmp_path, yaml.safe_dump(m, sort_keys=False))
    for cmd in (["check", str(p)], ["plan", str(p), "--out", str(tmp_path / "o")]):
        res = RUNNER.invoke(app, cmd)
        assert res.exit_code == 2 and "comms.kind" in res.stderr and "base" in res.stderr
    assert not (tmp_path / "o").exists()


def test_site_map_bom_accepted_duplicates_and_latin1_refused(tmp_path: Path) -> None:
    from planner.routing.site import SiteError, load_site

    raw = SITE.read_bytes()
    bom = _write(tmp_path, b"\xef\xbb\xbf" + raw, "bom.geojson")
    assert load_site(bom).boundary.area == pytest.approx(load_site(SITE).boundary.area)
    text = raw.decode("utf-8")
    dup = text.replace('"type": "FeatureCollection"', '"type": "FeatureCollection", "type": "x"', 1)
    assert dup != text
    with pytest.raises(SiteError, match="given twice"):
        load_site(_write(tmp_path, dup, "dup.geojson"))
    latin = text.replace("{", '{"name": "caf\u00e9", ', 1).encode("latin-1")
    with pytest.raises(SiteError, match="not UTF-8"):
        load_site(_write(tmp_path, latin, "latin.geojson"))
