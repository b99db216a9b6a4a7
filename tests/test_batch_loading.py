"""Reading study files: case functions by name, what is bad input and what is a bug, and the
layering (the study's data needs nothing of the mission planner)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from planner.batch.runner import outcome_of
from planner.batch.study import resolve_case_function
from planner.errors import InputError

ROOT = Path(__file__).resolve().parents[1]


def test_a_case_function_that_does_not_exist_is_bad_input() -> None:
    with pytest.raises(InputError, match="cannot import"):
        resolve_case_function("planner.batch.casez:mission_case")  # a typo in our package
    with pytest.raises(InputError, match="cannot import"):
        resolve_case_function("no_such_module_anywhere:f")
    with pytest.raises(InputError, match="has no function"):
        resolve_case_function("planner.batch.cases:no_such_case")
    assert callable(resolve_case_function("planner.batch.cases:mission_case"))


def test_our_own_module_failing_to_import_is_a_bug_not_bad_input(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # a module of the package whose own import fails (here: a dependency it lacks): the
    # ImportError is not turned into a "check your study file" message
    import importlib.abc
    import importlib.util
    import types

    class Broken(importlib.abc.MetaPathFinder, importlib.abc.Loader):
        def find_spec(
            self, name: str, path: object = None, target: object = None
        ) -> importlib.machinery.ModuleSpec | None:
            return importlib.util.spec_from_loader(name, self) if name == "planner.broken" else None

        def create_module(self, spec: importlib.machinery.ModuleSpec) -> None:
            return None

        def exec_module(self, module: types.ModuleType) -> None:
            raise ModuleNotFoundError(
                "No module named 'a_lacking_dependency'", name="a_lacking_dependency"
            )

    monkeypatch.setattr(sys, "meta_path", [Broken(), *sys.meta_path])
    monkeypatch.delitem(sys.modules, "planner.broken", raising=False)
    with pytest.raises(ModuleNotFoundError, match="a_lacking_dependency"):
        resolve_case_function("planner.broken:f")


def test_the_study_data_does_not_load_the_mission_planner() -> None:
    code = "import sys, planner.batch.study; print('planner.mission' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.stdout.strip() == "False", out.stderr


def test_outcomes_of_records_and_mappings() -> None:
    from planner.batch.cases import CaseOutcome

    rec = outcome_of(CaseOutcome(True, 12.5, "voltage:spindle"))
    rate = rec.pop("samples_per_hour")
    assert isinstance(rate, float) and math.isnan(rate)  # a case function that gives no rate
    assert rec == {
        "feasible": True,
        "total_duration_s": 12.5,
        "binding_constraint": "voltage:spindle",
        "error": None,
    }
    assert outcome_of({"feasible": False})["total_duration_s"] != 0.0  # NaN: not computed
    with pytest.raises(TypeError, match="without 'feasible'"):
        outcome_of(3.0)
    with pytest.raises(TypeError, match="not a number"):
        outcome_of({"feasible": True, "total_duration_s": "fast"})
