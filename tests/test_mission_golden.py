"""Golden plans: the bundled missions' plan.json stays what it was, up to float noise.

A refactoring must not change a plan. When a change is intended (a physics model, a default),
regenerate with ``python tests/golden/regenerate.py`` and say why in the commit. Wall-clock
figures (``stage_time_s``) are not compared.
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import jsonschema
import pytest

from planner.mission import plan_json_schema

GOLDEN = Path(__file__).resolve().parent / "golden"
_spec = importlib.util.spec_from_file_location("golden_regenerate", GOLDEN / "regenerate.py")
assert _spec is not None and _spec.loader is not None
regenerate = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(regenerate)
# wall clock: differs every run
IGNORED = {"stage_time_s"}
# Floating-point noise only (another CPU's vector paths, another BLAS): any change of a model,
# a limit or a schedule moves figures by far more than a millionth.
REL_TOL = 1e-6
ABS_TOL = 1e-9


def differences(expected: object, actual: object, path: str = "") -> list[str]:
    """Where ``actual`` differs from ``expected`` (floats within the tolerances; key order of
    mappings must match too)."""
    if isinstance(expected, dict) and isinstance(actual, dict):
        out = []
        keys_e = [k for k in expected if k not in IGNORED or path]
        keys_a = [k for k in actual if k not in IGNORED or path]
        if keys_e != keys_a:
            out.append(f"{path or '/'}: keys {keys_e} != {keys_a}")
        for k in keys_e:
            if k in actual:
                out += differences(expected[k], actual[k], f"{path}/{k}")
        return out
    if isinstance(expected, list) and isinstance(actual, list):
        if len(expected) != len(actual):
            return [f"{path}: {len(expected)} items != {len(actual)}"]
        return [
            d
            for i, (e, a) in enumerate(zip(expected, actual, strict=True))
            for d in differences(e, a, f"{path}/{i}")
        ]
    if isinstance(expected, float | int) and isinstance(actual, float | int):
        if isinstance(expected, bool) or isinstance(actual, bool):
            return [] if expected is actual else [f"{path}: {expected!r} != {actual!r}"]
        if math.isclose(expected, actual, rel_tol=REL_TOL, abs_tol=ABS_TOL):
            return []
        return [f"{path}: {expected!r} != {actual!r}"]
    return [] if expected == actual else [f"{path}: {expected!r} != {actual!r}"]


@pytest.mark.parametrize("name", regenerate.MISSIONS)
def test_bundled_mission_plan_matches_golden(name: str, tmp_path: Path) -> None:
    expected = json.loads((GOLDEN / f"{name}.plan.json").read_text(encoding="utf-8"))
    actual = json.loads(regenerate.golden_plan(name, tmp_path / name).read_text(encoding="utf-8"))
    jsonschema.validate(actual, plan_json_schema())
    diff = differences(expected, actual)
    assert not diff, (
        f"{len(diff)} differences from tests/golden/{name}.plan.json (if intended, run "
        "python tests/golden/regenerate.py):\n" + "\n".join(diff[:30])
    )


def test_differences_sees_a_changed_value() -> None:
    base = {"a": [1.0, {"b": "x"}], "stage_time_s": {"total": 1.0}}
    assert differences(base, {"a": [1.0 + 1e-12, {"b": "x"}], "stage_time_s": {}}) == []
    assert differences(base, {"a": [1.001, {"b": "x"}], "stage_time_s": {}}) == [
        "/a/0: 1.0 != 1.001"
    ]
    assert differences(base, {"a": [1.0, {"b": "y"}]}) == ["/a/1/b: 'x' != 'y'"]
    assert differences({"a": 1, "b": 2}, {"b": 2, "a": 1})  # key order is part of the file
