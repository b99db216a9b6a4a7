"""Study files (planner.batch.study, planner.batch.loading): case ids, sampling, the schema, the
bundled studies, bad files naming the axis, dry runs, what a case sees."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from batch_helpers import STUDIES, TESTS, drill_study, write_study
from typer.testing import CliRunner

from planner.batch import (
    auger_drill_case,
    case_id_for,
    drill_steady,
    expand_cases,
    load_study,
    study_json_schema,
)
from planner.batch.study import Case, StudyError
from planner.cli.main import app
from planner.machines import load_arm


def test_case_ids_are_stable_across_order_and_process(tmp_path: Path) -> None:
    params = {"models.auger_arm.joints.spindle.transmission.ratio": 50, "case.x": "rocky"}
    # canonical JSON: sorted keys, numbers as floats, no spaces
    canon = '{"case.x":"rocky","models.auger_arm.joints.spindle.transmission.ratio":50.0}'
    assert case_id_for(params) == hashlib.sha256(canon.encode()).hexdigest()[:16]
    assert case_id_for(dict(reversed(list(params.items())))) == case_id_for(params)
    # a value in a unit is its SI value: 5.1 N·m written in N·m or as SI
    assert case_id_for({"a": {"value": 2.0, "unit": "km"}}) == case_id_for({"a": 2000.0})
    # the same ids in another process (another hash seed) and with the axes swapped
    data = drill_study(3)
    p1 = write_study(tmp_path, "a.yaml", data)
    p2 = write_study(tmp_path, "b.yaml", {**data, "axes": list(reversed(data["axes"]))})
    ids1 = {c.case_id for c in expand_cases(*load_study(p1))}
    ids2 = {c.case_id for c in expand_cases(*load_study(p2))}
    assert ids1 == ids2 and len(ids1) == 6
    code = (
        f"import sys; sys.path.insert(0, {str(TESTS)!r});"
        "from planner.batch import load_study, expand_cases;"
        f"print(' '.join(sorted(c.case_id for c in expand_cases(*load_study({str(p1)!r})))))"
    )
    env = {**os.environ, "PYTHONHASHSEED": "123"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    assert out.stdout.split() == sorted(ids1)


def test_lhs_is_seeded_and_stratified(tmp_path: Path) -> None:
    data = drill_study(sampling={"method": "lhs", "n": 16, "seed": 7})
    data["axes"][1]["range"].pop("steps")
    data["axes"][0] = {
        "path": data["axes"][0]["path"],
        "name": "gear_ratio",
        "range": {"low": 10.0, "high": 100.0},
    }
    p = write_study(tmp_path, "lhs.yaml", data)
    a = expand_cases(*load_study(p))
    b = expand_cases(*load_study(p))
    assert [c.case_id for c in a] == [c.case_id for c in b] and len(a) == 16
    # Latin hypercube: each of the 16 equal bins of each axis holds exactly one sample
    for col, lo, hi in (("gear_ratio", 10.0, 100.0), ("soil_torque_Nm", 1.0, 20.0)):
        u = np.array([(c.params[col] - lo) / (hi - lo) for c in a])
        assert sorted(np.floor(u * 16).astype(int)) == list(range(16))
    other = write_study(
        tmp_path, "lhs2.yaml", {**data, "sampling": {"method": "lhs", "n": 16, "seed": 8}}
    )
    assert {c.case_id for c in expand_cases(*load_study(other))} != {c.case_id for c in a}


def test_schema_is_published_and_current() -> None:
    published = json.loads((STUDIES / "study.schema.json").read_text(encoding="utf-8"))
    assert published == study_json_schema(), (
        "run: python -c 'from planner.batch.study import write_study_schema; write_study_schema()'"
    )


def test_bundled_studies_load() -> None:
    files = sorted(STUDIES.glob("*.yaml"))
    assert files
    for f in files:
        study, path = load_study(f)
        assert len(expand_cases(study, path)) >= 10, f.name


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (
            {"path": "models.auger_arm.joints.spindel.transmission.ratio", "values": [50]},
            ["axes[2]", "spindel", "spindle"],
        ),
        (
            {"path": "case.soil_torque_Nm", "range": {"low": 5.0, "high": 5.0, "steps": 3}},
            ["axes[2]", "range is empty"],
        ),
        (
            {"path": "case.thrust_N", "values": [{"value": 40.0, "unit": "mm"}]},
            ["axes[2] (case.thrust_N)", "force", "'mm'"],
        ),
        (
            {
                "path": "models.auger_arm.joints.spindle.motor.Ra_ohm",
                "values": [{"value": 2.0, "unit": "V"}],
            },
            ["axes[2]", "Ra_ohm", "resistance"],
        ),
        ({"path": "case.no_such_param", "values": [1]}, ["axes[2]", "no_such_param"]),
        ({"path": "nowhere.x", "values": [1]}, ["axes[2]", "namespace"]),
    ],
)
def test_bad_study_files_name_the_axis(
    tmp_path: Path, change: dict[str, Any], words: list[str]
) -> None:
    data = drill_study(2, axes=[change])
    p = write_study(tmp_path, "bad.yaml", data)
    with pytest.raises(StudyError) as err:
        load_study(p)
    for w in words:
        assert w in str(err.value)
    res = CliRunner().invoke(app, ["batch", str(p), "--dry-run", "--json"])
    assert res.exit_code == 2
    assert "axes[2]" in res.output and "Traceback" not in res.output


def test_dry_run_json_counts_and_writes_nothing(tmp_path: Path) -> None:
    p = write_study(tmp_path, "s.yaml", drill_study(5))
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["batch", str(p), "--out", str(out), "--dry-run", "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.output) == {"cases": 10}
    assert not out.exists()


def test_case_sees_its_overrides() -> None:
    case = Case(
        case_id="x",
        index=0,
        params={},
        overrides={
            "models.auger_arm.joints.spindle.transmission.ratio": 20.0,
            "case.soil_torque_Nm": {"value": 45.0, "unit": "lb-in"},
        },
    )
    out = auger_drill_case(case)
    arm = load_arm("auger_arm", {"joints.spindle.transmission.ratio": 20.0})
    ref = drill_steady(arm, 45.0 * 4.4482216152605 * 0.0254, 44.5, 0.14, 0.005)
    assert out.feasible == ref.feasible and out.total_duration_s == pytest.approx(ref.duration_s)
