"""Helpers the batch test files share: study files of the test case functions
(tests/batch_case_fns.py), and table comparison."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

from planner.data import missions_dir

TESTS = Path(__file__).resolve().parent
sys.path.insert(0, str(TESTS))  # the workers import the test case functions from here
FNS = importlib.import_module("batch_case_fns").__name__
STUDIES = missions_dir() / "studies"
OUTCOME = ["feasible", "total_duration_s", "binding_constraint", "error"]


def write_study(tmp: Path, name: str, data: dict[str, Any]) -> Path:
    p = tmp / name
    p.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return p


def drill_study(n_torque: int = 4, **extra: Any) -> dict[str, Any]:
    """A small grid of the closed-form drilling case (test case function)."""
    axes: list[dict[str, Any]] = [
        {
            "path": "models.auger_arm.joints.spindle.transmission.ratio",
            "name": "gear_ratio",
            "values": [10, 50],
        },
        {
            "path": "case.soil_torque_Nm",
            "name": "soil_torque_Nm",
            "range": {"low": 1.0, "high": 20.0, "unit": "N*m", "steps": n_torque},
        },
    ]
    axes += extra.pop("axes", [])
    return {
        "name": "drill_test",
        "case_function": f"{FNS}:drill_or_fail",
        "axes": axes,
        **extra,
    }


def same_table(a: pd.DataFrame, b: pd.DataFrame) -> None:
    cols = [c for c in a.columns if c != "compute_time_s"]
    assert list(a.columns) == list(b.columns)
    pd.testing.assert_frame_equal(a[cols].reset_index(drop=True), b[cols].reset_index(drop=True))
