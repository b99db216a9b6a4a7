"""Property-based fuzzing of mission files and site maps (hypothesis): whatever the file,
``planner check`` and ``planner plan`` answer with exit 0, 1 or 2, never a traceback or an
internal error, and write no output folder on exit 2.

The CLI runs in-process (typer's CliRunner) and the example counts are bounded so that the
whole module stays well under a minute on CI's two cores.
"""

from __future__ import annotations

import copy
import json
import math
import tempfile
from pathlib import Path
from typing import Any

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from planner.cli.main import app
from planner.data import missions_dir

RUNNER = CliRunner()
SITE = missions_dir() / "sites" / "hanford_200w.geojson"
SITE_DATA: dict[str, Any] = json.loads(SITE.read_text(encoding="utf-8"))


def _base() -> dict[str, Any]:
    return {
        "name": "fuzz",
        "mode": "onboard_auger",
        "site": {"map": str(SITE)},
        "base": {"lon_deg": -119.6271752, "lat_deg": 46.5538615, "heading_deg": 90.0},
        "points": [
            {"id": "A1", "lon_deg": -119.626621, "lat_deg": 46.5546352, "depth_m": 0.1},
            {"id": "A2", "lon_deg": -119.6265558, "lat_deg": 46.5545992, "depth_m": 0.1},
        ],
        "planning": {"route_max_iterations": 100, "verify": False},
    }


# paths a user edits, and the kind of value each normally holds
FIELDS = [
    "name",
    "mode",
    "base.lon_deg",
    "base.lat_deg",
    "base.heading_deg",
    "points.0.id",
    "points.0.lon_deg",
    "points.0.lat_deg",
    "points.0.depth_m",
    "points.0.soil",
    "points.1.stop_heading_deg",
    "service.unload_s",
    "service.settle_s",
    "safety.obstacle_margin_m",
    "safety.point_clearance_m",
    "auger.tool_slots_m",
    "auger.drill_position_m",
    "auger.sample_mass_kg",
    "comms.kind",
    "comms.range_m",
    "machines.arm",
    "machines.vehicle_payload_kg",
    "machines.vehicle_overrides",
    "machines.arm_overrides",
    "mount",
    "planning.seed",
    "planning.heading_candidates",
    "site.map",
]

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**20), max_value=10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-200.0, max_value=200.0),
    st.sampled_from(["", "x", "auger_arm", "trailer_arm", "guide_vehicle", "rocky", "radio"]),
    st.text(max_size=12),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(
            st.sampled_from(
                [
                    "value",
                    "unit",
                    "source",
                    "torque_Nm",
                    "origin_m",
                    "x",
                    "limits.max_speed_m_per_s",
                    "joints.spindle.motor.V_max_V",
                ]
            ),
            inner,
            max_size=3,
        ),
    ),
    max_leaves=6,
)


def _set(data: dict[str, Any], path: str, value: Any) -> None:
    node: Any = data
    parts = path.split(".")
    for p in parts[:-1]:
        if isinstance(node, list):
            node = node[int(p)]
        else:
            node = node.setdefault(p, {})
            if not isinstance(node, dict | list):
                return
    if isinstance(node, list):
        node[int(parts[-1])] = value
    elif isinstance(node, dict):
        node[parts[-1]] = value


edits = st.lists(st.tuples(st.sampled_from(FIELDS), values), min_size=1, max_size=3)


def _yaml(data: Any) -> str:
    # NaN / inf as YAML writes them (.nan, .inf), everything else as safe_dump does
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=True)


def _assert_answer(res: Any, out: Path | None = None) -> None:
    text = res.output
    assert res.exit_code in (0, 1, 2), f"exit {res.exit_code}: {text}"
    assert "Traceback" not in text and "internal error" not in text, text
    if res.exit_code == 2:
        assert len(res.stderr.strip().splitlines()) == 1, text
        if out is not None:
            assert not out.exists(), "an output folder on exit 2"


_SETTINGS = settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    derandomize=True,
)


@_SETTINGS
@given(edits)
def test_check_answers_any_edited_mission(changes: list[tuple[str, Any]]) -> None:
    data = _base()
    for path, value in changes:
        _set(data, path, copy.deepcopy(value))
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "m.yaml"
        p.write_text(_yaml(data), encoding="utf-8")
        _assert_answer(RUNNER.invoke(app, ["check", str(p)]))


@settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
)
@given(st.binary(max_size=200), st.integers(min_value=0, max_value=10_000))
def test_check_answers_corrupted_bytes(junk: bytes, at: int) -> None:
    good = _yaml(_base()).encode("utf-8")
    at = at % (len(good) + 1)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "m.yaml"
        p.write_bytes(good[:at] + junk + good[at:])
        _assert_answer(RUNNER.invoke(app, ["check", str(p)]))


coords = st.floats(min_value=-0.003, max_value=0.003)
polygon = st.lists(st.tuples(coords, coords), min_size=0, max_size=6).map(
    lambda pts: [[[-119.625 + x, 46.555 + y] for x, y in pts]]
)
feature = st.fixed_dictionaries(
    {
        "type": st.sampled_from(["Feature", "Feature", "Nonsense"]),
        "properties": st.one_of(
            st.none(),
            st.fixed_dictionaries(
                {"kind": st.sampled_from(["boundary", "obstacle", "hazard", "base", "lake"])}
            ),
        ),
        "geometry": st.one_of(
            st.none(),
            st.fixed_dictionaries(
                {
                    "type": st.sampled_from(["Polygon", "Point", "LineString"]),
                    "coordinates": polygon,
                }
            ),
        ),
    }
)


@settings(
    max_examples=30,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
)
@given(st.lists(feature, max_size=5), st.booleans())
def test_check_answers_any_site_map(features: list[dict[str, Any]], keep_real: bool) -> None:
    site = {"type": "FeatureCollection", "features": features}
    if keep_real:  # the real site with fuzzed features added
        site["features"] = SITE_DATA["features"] + features
    with tempfile.TemporaryDirectory() as d:
        m = _base()
        m["site"] = {"map": "site.geojson"}
        (Path(d) / "site.geojson").write_text(json.dumps(site), encoding="utf-8")
        p = Path(d) / "m.yaml"
        p.write_text(_yaml(m), encoding="utf-8")
        _assert_answer(RUNNER.invoke(app, ["check", str(p)]))


# plan: fewer examples (each plans), edits that keep the run short
PLAN_FIELDS = [f for f in FIELDS if not f.startswith("planning.")]
finite_or_not = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1.0, max_value=400.0),
    st.sampled_from([0.0, 0.14, 0.5, 1e-9, 1e9, math.pi]),
    st.text(max_size=5),
)


@settings(
    max_examples=12,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
)
@given(st.lists(st.tuples(st.sampled_from(PLAN_FIELDS), finite_or_not), min_size=1, max_size=2))
def test_plan_answers_and_writes_nothing_on_bad_input(changes: list[tuple[str, Any]]) -> None:
    data = _base()
    for path, value in changes:
        _set(data, path, value)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "m.yaml"
        p.write_text(_yaml(data), encoding="utf-8")
        out = Path(d) / "out"
        checked = RUNNER.invoke(app, ["check", str(p)])
        _assert_answer(checked)
        res = RUNNER.invoke(app, ["plan", str(p), "--out", str(out), "--workers", "1"])
        _assert_answer(res, out)
        if res.exit_code in (0, 1):
            assert (out / "plan.json").is_file()
        # check refuses exactly what plan refuses for input reasons
        assert (checked.exit_code == 2) == (res.exit_code == 2), (checked.output, res.output)
