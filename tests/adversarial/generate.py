"""Write the adversarial set of bad mission files (run from the repo root:
``python tests/adversarial/generate.py``); ``cases.json`` lists what each must be refused for.

Each case is a mission file that ``planner check`` and ``planner plan`` must both refuse with
exit 2 and one line naming the file at fault and the field, no traceback and no output folder
(tests/test_adversarial.py). They are written by hand from what a hostile tester or a tired
engineer does, not drawn from the schema: other encodings, binary junk, non-finite numbers in
every kind of numeric field, duplicate keys, machines that do not fit the mission, absurd
overrides, wrong types, huge numbers, missing files.
"""

from __future__ import annotations

import json
import random
from pathlib import Path
from typing import Any

import yaml

HERE = Path(__file__).resolve().parent
SITE = "sites/hanford_200w.geojson"
"""The bundled site, relative to the mission: the test runs each file from a folder where
``sites/`` links to the bundled sites (wherever the package keeps them)."""


def base(mode: str = "onboard_auger") -> dict[str, Any]:
    """A small valid mission (one point, no verification) to break one field at a time."""
    return {
        "name": "adversarial",
        "mode": mode,
        "site": {"map": SITE},
        "base": {"lon_deg": -119.6271752, "lat_deg": 46.5538615, "heading_deg": 90.0},
        "points": [
            {"id": "A1", "lon_deg": -119.626621, "lat_deg": 46.5546352, "depth_m": 0.1},
        ],
        "planning": {"route_max_iterations": 200, "verify": False},
    }


def dump(data: Any) -> str:
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True)


class Raw(str):
    """A YAML scalar written as is (``.inf``, ``1e400``), not quoted as a string."""


def with_(path: str, value: Any, mode: str = "onboard_auger") -> str:
    """The base mission with ``path`` (dotted; list items by index) set to ``value``,
    written as YAML text; a :class:`Raw` value is written unquoted."""
    data = base(mode)
    parts = path.split(".")
    node: Any = data
    for p in parts[:-1]:
        node = node[int(p)] if isinstance(node, list) else node.setdefault(p, {})
    marker = "__RAW__"
    last = parts[-1]
    put = marker if isinstance(value, Raw) else value
    if isinstance(node, list):
        node[int(last)] = put
    else:
        node[last] = put
    text = dump(data)
    return text.replace(f"'{marker}'", str(value)).replace(marker, str(value))


def cases() -> list[tuple[str, bytes | str, str, str]]:
    """(file name, content, field the message must name ("" for the whole file), file that
    must be named ("" for the case's own file))."""
    out: list[tuple[str, bytes | str, str, str]] = []
    add = out.append
    rng = random.Random(13)
    good = dump(base())
    # --- encodings and non-text
    add(("latin1.yaml", good.replace("adversarial", "échantillon").encode("latin-1"), "", ""))
    add(("latin1_comment.yaml", ("# créé sous Windows\n" + good).encode("cp1252"), "", ""))
    add(("utf16.yaml", good.encode("utf-16"), "", ""))
    add(("binary_junk.yaml", bytes(rng.randrange(256) for _ in range(65536)), "", ""))
    add(("binary_nul.yaml", good.encode() + b"\x00\x01\x02", "", ""))
    add(("empty.yaml", "", "", ""))
    add(("only_comment.yaml", "# nothing here\n", "", ""))
    add(("top_level_list.yaml", "- name: x\n- mode: onboard_auger\n", "", ""))
    add(("top_level_scalar.yaml", "just a sentence\n", "", ""))
    add(("syntax_unclosed.yaml", good.replace("points:", "points: [", 1), "", ""))
    add(("syntax_tab_indent.yaml", good.replace("\n  ", "\n\t", 3), "", ""))
    # --- duplicate keys
    add(
        (
            "dup_points.yaml",
            good + "points:\n- {id: Z9, lon_deg: -119.6266, lat_deg: 46.5546}\n",
            "points",
            "",
        )
    )
    add(("dup_name.yaml", good + "name: other\n", "name", ""))
    dup_lon = good.replace("  lon_deg: -119.626621\n", "  lon_deg: -119.626621\n  lon_deg: 0.0\n")
    add(("dup_point_lon.yaml", dup_lon, "lon_deg", ""))
    # --- non-finite numbers, every kind of numeric field
    nonfinite = [
        ("base.lon_deg", ".nan"),
        ("base.lat_deg", ".inf"),
        ("base.heading_deg", ".nan"),
        ("points.0.lon_deg", "-.inf"),
        ("points.0.lat_deg", ".nan"),
        ("points.0.depth_m", ".nan"),
        ("points.0.stop_heading_deg", ".nan"),
        ("service.unload_s", ".inf"),
        ("service.tool_liner_change_s", ".nan"),
        ("service.settle_s", ".inf"),
        ("service.ablation_dwell_s", ".nan"),
        ("safety.obstacle_margin_m", ".inf"),
        ("safety.point_clearance_m", ".nan"),
        ("safety.ground_clearance_m", ".inf"),
        ("safety.max_contact_force_N", ".inf"),
        ("auger.pitch_m_per_rev", ".nan"),
        ("auger.drill_position_m", ".inf"),
        ("auger.sample_mass_kg", ".nan"),
        ("auger.thread_turns", ".inf"),
        ("comms.range_m", ".inf"),
        ("machines.vehicle_payload_kg", ".nan"),
        ("planning.route_time_budget_s", ".inf"),
        ("planning.headroom", ".nan"),
        ("mount.axis_yaw_deg", ".nan"),
        ("mount.work_reach_m", ".inf"),
    ]
    for path, raw in nonfinite:
        add((f"nonfinite_{path.replace('.', '_')}.yaml", with_(path, Raw(raw)), path, ""))
    soil = good.replace("depth_m: 0.1", "depth_m: 0.1\n  soil: {torque_Nm: .inf, thrust_N: 40}")
    add(("nonfinite_soil_torque.yaml", soil, "points.0.soil.torque_Nm", ""))
    soil = good.replace("depth_m: 0.1", "depth_m: 0.1\n  soil: {torque_Nm: 2.0, thrust_N: .nan}")
    add(("nonfinite_soil_thrust.yaml", soil, "points.0.soil.thrust_N", ""))
    add(
        (
            "nonfinite_tool_slot.yaml",
            good + "auger: {tool_slots_m: [0.0, .nan, 0.14]}\n",
            "auger.tool_slots_m.1",
            "",
        )
    )
    add(
        (
            "nonfinite_mount_origin.yaml",
            good + "mount: {origin_m: [.inf, -0.15, 0.41]}\n",
            "mount.origin_m.0",
            "",
        )
    )
    ov = "machines.vehicle_overrides.limits.max_speed_m_per_s"
    add(
        (
            "nonfinite_vehicle_override.yaml",
            good + "machines:\n  vehicle_overrides: {limits.max_speed_m_per_s: .inf}\n",
            ov,
            "",
        )
    )
    add(
        (
            "nonfinite_vehicle_override_unit.yaml",
            good + "machines:\n  vehicle_overrides:\n    limits.max_speed_m_per_s: "
            "{value: .nan, unit: mph}\n",
            ov,
            "",
        )
    )
    ov_arm = "machines.arm_overrides.joints.spindle.motor.V_max_V"
    add(
        (
            "nonfinite_arm_override.yaml",
            good + "machines:\n  arm_overrides: {joints.spindle.motor.V_max_V: .nan}\n",
            ov_arm,
            "",
        )
    )
    add(("huge_lon_overflow.yaml", with_("points.0.lon_deg", Raw("1e400")), "points.0.lon_deg", ""))
    # --- machines that do not fit the mission
    add(
        (
            "payload_over_capacity.yaml",
            with_("machines.vehicle_payload_kg", 5000),
            "machines.vehicle_payload_kg",
            "",
        )
    )
    add(
        (
            "sample_over_arm_capacity.yaml",
            with_("auger.sample_mass_kg", 50.0),
            "auger.sample_mass_kg",
            "",
        )
    )
    add(
        ("trailer_arm_in_auger_mode.yaml", with_("machines.arm", "trailer_arm"), "machines.arm", "")
    )
    add(
        (
            "auger_arm_in_trailer_mode.yaml",
            with_("machines.arm", "auger_arm", mode="trailer_ablation"),
            "machines.arm",
            "",
        )
    )
    add(("vehicle_as_arm.yaml", with_("machines.arm", "guide_vehicle"), "machines.arm", ""))
    add(("arm_as_vehicle.yaml", with_("machines.vehicle", "auger_arm"), "machines.vehicle", ""))
    # --- absurd overrides
    add(
        (
            "override_top_speed_100.yaml",
            good + "machines:\n  vehicle_overrides: {limits.max_speed_m_per_s: 100}\n",
            ov,
            "",
        )
    )
    add(
        (
            "override_top_speed_kmh.yaml",
            good + "machines:\n  vehicle_overrides:\n    limits.max_speed_m_per_s: "
            "{value: 250, unit: km/h}\n",
            ov,
            "",
        )
    )
    add(
        (
            "override_engine_gigawatt.yaml",
            good + "machines:\n  vehicle_overrides: {engine.power_W: 1.0e9}\n",
            "machines.vehicle_overrides.engine.power_W",
            "",
        )
    )
    add(
        (
            "override_efficiency_above_one.yaml",
            good + "machines:\n  vehicle_overrides: {engine.drivetrain_efficiency: 1.5}\n",
            "machines.vehicle_overrides.engine.drivetrain_efficiency",
            "",
        )
    )
    add(
        (
            "override_negative_mass.yaml",
            good + "machines:\n  vehicle_overrides: {mass.curb_kg: -300}\n",
            "machines.vehicle_overrides.mass.curb_kg",
            "",
        )
    )
    add(
        (
            "override_motor_kilovolts.yaml",
            good + "machines:\n  arm_overrides: {joints.spindle.motor.V_max_V: 1e5}\n",
            ov_arm,
            "",
        )
    )
    add(
        (
            "override_unknown_path.yaml",
            good + "machines:\n  vehicle_overrides: {limits.top_speed: 3}\n",
            "machines.vehicle_overrides.limits.top_speed",
            "",
        )
    )
    add(("override_radio_range_absurd.yaml", with_("comms.range_m", 1.0e7), "comms.range_m", ""))
    add(
        (
            "override_wrong_dimension.yaml",
            good + "machines:\n  vehicle_overrides:\n    limits.max_speed_m_per_s: "
            "{value: 3, unit: kg}\n",
            ov,
            "",
        )
    )
    add(
        (
            "override_arm_payload_over_capacity.yaml",
            good + "machines:\n  arm_overrides: {payload.default_kg: 50}\n",
            "machines.arm_overrides.payload.default_kg",
            "",
        )
    )
    add(
        (
            "override_joint_limits_inverted.yaml",
            good + "machines:\n  arm_overrides: {joints.1.lower: 0.5}\n",
            "machines.arm_overrides.joints.1.lower",
            "",
        )
    )
    # --- wrong types, bad values
    add(("wrong_type_depth.yaml", with_("points.0.depth_m", "deep"), "points.0.depth_m", ""))
    add(("wrong_type_points.yaml", with_("points", "A1"), "points", ""))
    add(("wrong_type_base.yaml", with_("base", [1, 2]), "base", ""))
    add(("wrong_type_verify.yaml", with_("planning.verify", "maybe"), "planning.verify", ""))
    add(("empty_points.yaml", with_("points", []), "points", ""))
    add(("missing_mode.yaml", dump({k: v for k, v in base().items() if k != "mode"}), "mode", ""))
    add(("unknown_mode.yaml", with_("mode", "hovercraft"), "mode", ""))
    add(("unknown_top_field.yaml", good + "pointz: []\n", "pointz", ""))
    add(("unknown_soil.yaml", with_("points.0.soil", "clay"), "points.0.soil", ""))
    add(("negative_depth.yaml", with_("points.0.depth_m", -0.1), "points.0.depth_m", ""))
    add(("depth_beyond_arm.yaml", with_("points.0.depth_m", 0.5), "points", ""))
    add(("huge_depth.yaml", with_("points.0.depth_m", 1e308), "points.0.depth_m", ""))
    add(
        (
            "huge_int_headings.yaml",
            with_("planning.heading_candidates", 10**30),
            "planning.heading_candidates",
            "",
        )
    )
    add(("bad_point_id.yaml", with_("points.0.id", "A 1/../x"), "points.0.id", ""))
    two = base()
    two["points"] = [two["points"][0], dict(two["points"][0])]
    add(("duplicate_point_ids.yaml", dump(two), "points", ""))
    add(
        (
            "mount_origin_two_values.yaml",
            good + "mount: {origin_m: [0.0, 0.1]}\n",
            "mount.origin_m",
            "",
        )
    )
    add(
        (
            "contact_above_max.yaml",
            with_(
                "safety",
                {"contact_force_N": 90.0, "max_contact_force_N": 60.0},
                mode="trailer_ablation",
            ),
            "safety",
            "",
        )
    )
    add(("point_off_site.yaml", with_("points.0.lon_deg", -119.0), "points", ""))
    add(("base_off_site.yaml", with_("base.lon_deg", -119.0), "base", ""))
    # --- missing or unreadable files it refers to
    add(("missing_site_map.yaml", with_("site.map", "nowhere.geojson"), "site.map", ""))
    add(("missing_terrain.yaml", with_("site.terrain", "nowhere_dem.asc"), "site.terrain", ""))
    add(("missing_arm_file.yaml", with_("machines.arm", "./no_such_arm.yaml"), "machines.arm", ""))
    add(
        (
            "site_map_is_mission.yaml",
            with_("site.map", "site_map_is_mission.yaml"),
            "",
            "site_map_is_mission.yaml",
        )
    )
    laughs = "a: &a [x, x, x, x, x, x, x, x, x]\n"
    prev = "a"
    for k in "bcdefgh":
        laughs += f"{k}: &{k} [{', '.join([f'*{prev}'] * 9)}]\n"
        prev = k
    add(("billion_laughs.yaml", laughs + good, "", ""))
    return out


def main() -> None:
    manifest = {}
    for name, content, field, named in cases():
        p = HERE / name
        if isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content, encoding="utf-8")
        manifest[name] = {"field": field, "names_file": named or name}
    (HERE / "cases.json").write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    print(f"{len(manifest)} cases in {HERE}")


if __name__ == "__main__":
    main()
