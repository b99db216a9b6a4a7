"""Fixtures the test files share: the bundled data, small quick missions, a YAML writer and a
straight-line router (a test double for the routing stage, which has its own tests)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from planner.data import example_mission, missions_dir
from planner.mission import Router

TESTS = Path(__file__).resolve().parent
# batch workers import the test case functions (tests/batch_case_fns.py) by module name
sys.path.insert(0, str(TESTS))

from doubles import route_straight  # noqa: E402  (tests/ is on the path from here on)

_OWN_CACHE: list[Path] = []


def pytest_configure(config: pytest.Config) -> None:
    """The tests keep the planner's disk cache (the sites' distance fields) in a folder of
    their own, removed at the end, not in the user's cache folder; a ``PLANNER_CACHE_DIR``
    set by the caller is used as it is."""
    import os
    import tempfile

    if "PLANNER_CACHE_DIR" not in os.environ:
        folder = Path(tempfile.mkdtemp(prefix="planner-test-cache-"))
        _OWN_CACHE.append(folder)
        os.environ["PLANNER_CACHE_DIR"] = str(folder)


def pytest_unconfigure(config: pytest.Config) -> None:
    import shutil

    for folder in _OWN_CACHE:
        shutil.rmtree(folder, ignore_errors=True)


SITE_MAP = missions_dir() / "sites" / "hanford_200w.geojson"
"""The bundled example site (level ground when used without its DEM)."""


def quick_mission(n_points: int = 2, **extra: Any) -> dict[str, Any]:
    """The bundled auger mission cut to its first ``n_points`` points, on level ground, with a
    small route search and no verification (fast); ``extra`` replaces top-level fields."""
    data: dict[str, Any] = yaml.safe_load(example_mission("auger_3x3").read_text())
    data["site"] = {"map": str(SITE_MAP)}  # level ground: faster, and the DEM is not under test
    data["points"] = data["points"][:n_points]
    data["planning"] = {"route_time_budget_s": 0.3, "route_max_iterations": 300, "verify": False}
    data.update(extra)
    return data


@pytest.fixture
def mission_dict() -> Callable[..., dict[str, Any]]:
    """``mission_dict(n_points=2, **fields)``: see :func:`quick_mission`."""
    return quick_mission


@pytest.fixture
def write_yaml(tmp_path: Path) -> Callable[..., Path]:
    """``write_yaml(data_or_text, name="m.yaml")``: the file in ``tmp_path``."""

    def write(data: object, name: str = "m.yaml") -> Path:
        p = tmp_path / name
        text = data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False)
        p.write_text(text, encoding="utf-8")
        return p

    return write


@pytest.fixture
def straight_router() -> Router:
    """See :func:`route_straight`."""
    return route_straight
