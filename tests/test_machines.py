"""Machine descriptions: loading, overrides, units, bad files, CLI, consistency with the seed."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import pytest
import yaml
from pydantic import BaseModel
from typer.testing import CliRunner

from planner.cli.main import app
from planner.errors import ModelFileError
from planner.machines import (
    ArmModel,
    Quantity,
    VehicleModel,
    bundled_models,
    load_arm,
    load_model,
    load_vehicle,
    models_dir,
    read_yaml,
    to_si,
)

BUNDLED = ["auger_arm", "guide_vehicle", "trailer_arm"]
OZ_IN = 7.0615518e-3  # N·m per oz-in (SEED_NOTES.md)
runner = CliRunner()


def _raw(name: str) -> dict[str, Any]:
    """The bundled file's data with YAML aliases unshared (so that edits stay local)."""
    data = read_yaml(models_dir() / f"{name}.yaml")
    out: dict[str, Any] = json.loads(json.dumps(data))
    return out


def _write(tmp_path: Path, data: Any, name: str = "m.yaml") -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data), encoding="utf-8")
    return path


# --------------------------------------------------------------------------- loader


def test_bundled_names_load() -> None:
    assert set(BUNDLED) <= set(bundled_models())
    assert isinstance(load_model("trailer_arm"), ArmModel)
    assert isinstance(load_arm("auger_arm"), ArmModel)
    assert isinstance(load_vehicle("guide_vehicle"), VehicleModel)


def test_path_loads_same_as_name(tmp_path: Path) -> None:
    copy = tmp_path / "copy.yaml"
    copy.write_text((models_dir() / "trailer_arm.yaml").read_text())
    assert load_arm(copy) == load_arm("trailer_arm")
    assert load_arm(str(models_dir() / "auger_arm.yaml")) == load_arm("auger_arm")


def test_kind_mismatch() -> None:
    with pytest.raises(ModelFileError, match="an arm was expected"):
        load_arm("guide_vehicle")
    with pytest.raises(ModelFileError, match="a vehicle was expected"):
        load_vehicle("trailer_arm")


def test_extends_with_overrides_file(tmp_path: Path) -> None:
    _write(
        tmp_path,
        "extends: trailer_arm\n"
        "name: my_trailer\n"
        "overrides:\n"
        '  joints.shoulder.link.mass_kg: {value: 70, source: "weighed 2026-03-02"}\n'
        "  joints.upper_arm.motor.Ra_ohm: 1.6\n"
        '  joints.forearm.lower: {value: -120, unit: deg, source: "hard stop measured"}\n'
        "  tool.tip_m: [0.5, 0.0, 0.3]\n",
        "base.yaml",
    )
    # a second user file extending the first by a relative path
    _write(
        tmp_path,
        "extends: base.yaml\nname: my_trailer_2\noverrides:\n  joints.1.link.mass_kg: 31\n",
        "child.yaml",
    )
    arm = load_arm(tmp_path / "child.yaml")
    assert arm.name == "my_trailer_2"
    sh, ua, fa = arm.joints
    assert sh.link.mass_kg.v == 70.0 and sh.link.mass_kg.source == "weighed 2026-03-02"
    assert ua.motor.Ra_ohm.v == 1.6
    # a plain number keeps the original value's provenance in its source
    assert ua.motor.Ra_ohm.source == "user override (was 1.5: table D.3 (at 25 C))"
    assert ua.link.mass_kg.v == 31.0 and "was 30.0" in ua.link.mass_kg.source
    assert fa.lower.v == pytest.approx(math.radians(-120.0), rel=1e-15)
    assert fa.lower.given == "-120.0 deg"
    assert arm.tool.tip_m.vec == [0.5, 0.0, 0.3]
    # the motor is a YAML alias shared by two joints: the override must change only one
    assert sh.motor.Ra_ohm.v == 1.5 and sh.motor.Ra_ohm.source == "table D.3 (at 25 C)"
    # and the bundled file is untouched
    assert load_arm("trailer_arm").joints[1].motor.Ra_ohm.v == 1.5


def test_override_mapping_plain_and_quantity() -> None:
    arm = load_arm(
        "trailer_arm",
        {
            "joints.shoulder.motor.Km_Nm_per_A": {"value": 45.0, "unit": "oz-in/A", "source": "x"},
            "joints.forearm.friction.stiction_Nm": 0.5,
            "payload.default_kg": {"value": 10.0, "unit": "lb"},
        },
    )
    assert arm.joints[0].motor.Km_Nm_per_A.v == pytest.approx(45.0 * OZ_IN, rel=1e-12)
    assert arm.joints[0].motor.Km_Nm_per_A.source == "x"
    assert arm.joints[0].motor.Km_Nm_per_A.given == "45.0 oz-in/A"
    st = arm.joints[2].friction.stiction_Nm
    assert st.v == 0.5 and st.source.startswith("user override (was 73.4455")
    assert arm.payload.default_kg.v == pytest.approx(4.5359237, rel=1e-12)
    assert arm.payload.default_kg.source == (
        "user override (was 0.0: assumed: nothing beyond the sampler)"
    )


# --------------------------------------------------------------------------- units


def test_unit_conversion_seed_values() -> None:
    assert to_si(43.84, "oz-in/A", "torque_constant") == pytest.approx(0.30957843, rel=1e-7)
    assert to_si(32.4, "V/krpm", "emf_constant") == pytest.approx(0.3093972, rel=1e-6)
    m = load_arm("trailer_arm").joints[0].motor
    assert m.Km_Nm_per_A.v == pytest.approx(0.30957843, rel=1e-7)
    assert m.Kb_V_s_per_rad.v == pytest.approx(0.3093972, rel=1e-6)
    assert m.Km_Nm_per_A.given == "43.84 oz-in/A"
    # SEED_NOTES: E-0642 Km 0.083609 N·m/A, J rotor 1.003e-4 kg·m², peak 480 oz-in = 3.390 N·m
    f = load_arm("trailer_arm").joints[2].motor
    assert f.Km_Nm_per_A.v == pytest.approx(0.083609, rel=1e-4)
    assert f.J_rotor_kg_m2.v == pytest.approx(1.003e-4, rel=1e-3)
    assert f.tau_peak_Nm.v == pytest.approx(3.390, rel=1e-3)
    assert load_arm("trailer_arm").joints[0].upper.v == pytest.approx(0.762, rel=1e-15)


# --------------------------------------------------------------------------- bad files


def _bad_files(tmp_path: Path) -> dict[str, tuple[Path, list[str]]]:
    out: dict[str, tuple[Path, list[str]]] = {}
    out["syntax"] = (
        _write(
            tmp_path,
            "extends: trailer_arm\noverrides:\n  joints.shoulder.link.mass_kg: 60\n bad: [1, 2\n",
            "syntax.yaml",
        ),
        ["YAML syntax error", "line 4, column 2"],
    )
    d = _raw("trailer_arm")
    d["joints"][0]["motor"]["colour"] = "red"
    out["unknown_field"] = (
        _write(tmp_path, d, "unknown.yaml"),
        ["joints.shoulder.motor.colour", "Extra inputs are not permitted"],
    )
    d = _raw("trailer_arm")
    d["joints"][1]["motor"]["Ra_ohm"] = {"value": 1.5, "unit": "in", "source": "t"}
    out["wrong_unit"] = (
        _write(tmp_path, d, "unit.yaml"),
        ["joints.upper_arm.motor.Ra_ohm", "unit 'in' measures length", "use one of: ohm"],
    )
    d = _raw("auger_arm")
    del d["joints"][2]["transmission"]["ratio"]
    out["missing_field"] = (_write(tmp_path, d, "missing.yaml"), ["ratio"])
    d = _raw("trailer_arm")
    del d["joints"][0]["motor"]["Kb_V_s_per_rad"]
    out["missing_field_2"] = (
        _write(tmp_path, d, "missing2.yaml"),
        ["joints.shoulder.motor.Kb_V_s_per_rad", "Field required"],
    )
    out["unknown_override"] = (
        _write(
            tmp_path,
            "extends: trailer_arm\noverrides:\n  joints.shoulder.motor.Rx_ohm: 1.0\n",
            "override.yaml",
        ),
        ["joints.shoulder.motor.Rx_ohm", "unknown key 'Rx_ohm'", "'Ra_ohm'", "'Km_Nm_per_A'"],
    )
    out["unknown_joint"] = (
        _write(tmp_path, "extends: trailer_arm\noverrides:\n  joints.elbow.type: x\n", "j.yaml"),
        ["no item 'elbow'", "shoulder", "upper_arm", "forearm"],
    )
    out["no_file"] = (tmp_path / "nope.yaml", ["no such model file", "trailer_arm"])
    return out


CASES = [
    "syntax",
    "unknown_field",
    "wrong_unit",
    "missing_field",
    "missing_field_2",
    "unknown_override",
    "unknown_joint",
    "no_file",
]


@pytest.mark.parametrize("case", CASES)
def test_bad_file_library_and_cli(tmp_path: Path, case: str) -> None:
    path, needles = _bad_files(tmp_path)[case]
    with pytest.raises(ModelFileError) as info:
        load_model(path)
    for n in needles:
        assert n in str(info.value), (n, str(info.value))
    res = runner.invoke(app, ["model", str(path)])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    assert res.output.startswith("error: ")
    for n in needles:
        assert n in res.output


def test_override_mapping_unknown_path_lists_keys() -> None:
    with pytest.raises(ModelFileError) as info:
        load_arm("auger_arm", {"tool.weight_kg": 1.0})
    assert info.value.field == "tool.weight_kg"
    assert "'mass_kg'" in str(info.value) and "'tip_m'" in str(info.value)


# --------------------------------------------------------------------------- CLI


@pytest.mark.parametrize("name", ["trailer_arm", "auger_arm"])
def test_model_json_arm_keys(name: str) -> None:
    res = runner.invoke(app, ["model", name, "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    arm = load_arm(name)
    assert data["name"] == name
    assert len(data["joints"]) == arm.dof
    for j, js in zip(arm.joints, data["joints"], strict=True):
        assert {"name", "type", "lower", "upper", "motor_rad_per_joint_unit", "motor"} <= set(js)
        assert {"Km", "Kb", "Ra", "V_max"} <= set(js["motor"])
        assert js["name"] == j.name and js["type"] == j.type
        assert js["lower"] == j.lower.v and js["upper"] == j.upper.v
        assert js["motor"]["Km"] == j.motor.Km_Nm_per_A.v
        assert js["motor"]["V_max"] == 60.0


def test_model_json_trailer_numbers() -> None:
    data = json.loads(runner.invoke(app, ["model", "trailer_arm", "--json"]).stdout)
    sh, ua, fa = data["joints"]
    assert sh["motor_rad_per_joint_unit"] == pytest.approx(2 * math.pi / 6.35e-3, rel=1e-12)
    assert ua["motor_rad_per_joint_unit"] == pytest.approx(100.0)
    assert sh["upper"] == pytest.approx(0.762)
    assert ua["upper"] - ua["lower"] == pytest.approx(math.pi / 2)  # 90° (5.2)
    assert fa["upper"] - fa["lower"] == pytest.approx(math.radians(260))  # 260° (5.2)
    assert sh["motor"]["Ra"] == 1.5 and fa["motor"]["Ra"] == 0.34


def test_model_json_vehicle() -> None:
    res = runner.invoke(app, ["model", "guide_vehicle", "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert data["name"] == "guide_vehicle" and data["kind"] == "vehicle"
    assert "joints" not in data
    assert data["geometry"]["wheelbase_m"]["value"] == pytest.approx(78 * 0.0254)


def test_model_table_prints_sources() -> None:
    res = runner.invoke(app, ["model", "trailer_arm"])
    assert res.exit_code == 0
    assert "table D.3" in res.output and "assumed" in res.output


# --------------------------------------------------------------------------- consistency


def test_joint1_moving_mass_matches_gravity_torque() -> None:
    """Table 7.1: TR1·m·g = 171.1379 oz-in, TR1 = lead/2π, m = links + sampler (B.2)."""
    arm = load_arm("trailer_arm")
    m = sum(j.link.mass_kg.v for j in arm.joints) + arm.tool.mass_kg.v
    m += arm.payload.default_kg.v
    tr1 = 1.0 / arm.joints[0].motor_rad_per_joint_unit
    g = -arm.gravity_m_per_s2.vec[2]
    assert tr1 * m * g == pytest.approx(171.1379 * OZ_IN, rel=1e-3)


def _quantities(obj: Any, path: str, out: list[tuple[str, Quantity]]) -> None:
    if isinstance(obj, Quantity):
        out.append((path, obj))
    elif isinstance(obj, BaseModel):
        for key in type(obj).model_fields:
            _quantities(getattr(obj, key), f"{path}.{key}", out)
    elif isinstance(obj, list):
        for k, item in enumerate(obj):
            _quantities(item, f"{path}.{getattr(item, 'name', k)}", out)
    elif isinstance(obj, dict):
        for key, item in obj.items():
            _quantities(item, f"{path}.{key}", out)


# A seed citation: "table D.3", "B.14", "5.2", "(6.22)", "6.3.1", "ch. 1", "app. E".
_CITES = re.compile(
    r"\btable\s+[A-Z]?\.?\d|\b[A-E]\.\d|\b\d+\.\d|\bch\.\s*\d|\bapp(endix|\.)\s*[A-E]\b", re.I
)


@pytest.mark.parametrize("name", BUNDLED)
def test_every_value_has_a_source(name: str) -> None:
    found: list[tuple[str, Quantity]] = []
    _quantities(load_model(name), name, found)
    assert len(found) > 40
    for path, q in found:
        src = q.source.strip()
        assert src, path
        low = src.lower()
        assert _CITES.search(src) or "assumed" in low or "derived" in low, (path, src)
