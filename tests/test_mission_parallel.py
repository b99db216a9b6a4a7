"""The mission stage's worker pool routes legs beside the arm moves: the plan is the same for
any number of workers, and plan.json says how far the schedule's estimate was from the
routed legs."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from doubles import StraightRoute

from planner.machines import repo_root
from planner.mission import Route, load_mission, plan_mission
from planner.mission.prepare import Pose, Prepared


def _line_router(prep: Prepared, a: Pose, b: Pose) -> Route:
    """A straight route at 1.5 m/s plus 20 s of start and stop (a test double)."""
    n = 10
    length = float(math.hypot(b[0] - a[0], b[1] - a[1]))
    xs, ys = np.linspace(a[0], b[0], n), np.linspace(a[1], b[1], n)
    return StraightRoute(xs, ys, np.full(n, a[2]), 20.0 + length / 1.5, length)


@pytest.fixture(scope="module")
def plans() -> tuple[Any, Any]:
    m = load_mission(repo_root() / "missions" / "auger_3x3.yaml", {"planning.verify": False})
    return (
        plan_mission(m, router=_line_router, workers=1),
        plan_mission(m, router=_line_router, workers=2),
    )


def test_plan_is_the_same_for_one_or_two_workers(plans: tuple[Any, Any]) -> None:
    one, two = plans
    assert one.total_duration_s == two.total_duration_s
    assert [(leg.from_id, leg.to_id, leg.duration_s) for leg in one.legs] == [
        (leg.from_id, leg.to_id, leg.duration_s) for leg in two.legs
    ]
    assert list(one.moves) == list(two.moves)
    for k in one.moves:
        np.testing.assert_array_equal(
            one.moves[k].result.trajectory.q, two.moves[k].result.trajectory.q
        )


def test_plan_json_reports_the_schedule_estimate_gap(plans: tuple[Any, Any]) -> None:
    plan = plans[0]
    chk = plan.to_json()["schedule_check"]
    m = plan.mission
    service = m.service.unload_s + m.service.tool_liner_change_s
    trips = len(plan.schedule.trips)
    legs = sum(leg.duration_s for leg in plan.legs)
    assert chk["verified_cost_s"] == pytest.approx(legs + trips * service)
    assert chk["estimated_cost_s"] == pytest.approx(plan.schedule.cost_s)
    assert chk["gap_s"] == pytest.approx(chk["verified_cost_s"] - chk["estimated_cost_s"])
    errs = [abs(leg.duration_s / leg.estimate_s - 1.0) for leg in plan.legs]
    assert chk["leg_error"]["max"] == pytest.approx(max(errs))
    assert 0.0 <= chk["leg_error"]["median"] <= chk["leg_error"]["max"]


def test_schedule_is_reoptimised_on_routed_times(plans: tuple[Any, Any]) -> None:
    """The line router's legs are slower than the free-space estimates: the plan keeps the
    schedule of least routed cost, and its cost is that of its routed legs (no gap)."""
    from planner.mission.rounds import ROUTE_ROUNDS

    chk = plans[0].to_json()["schedule_check"]
    assert 1 <= chk["rounds"] <= ROUTE_ROUNDS
    assert chk["estimated_cost_s"] == pytest.approx(chk["verified_cost_s"], rel=1e-9)
    assert chk["gap_s"] == pytest.approx(0.0, abs=1e-6)
    assert chk["first_estimated_cost_s"] < chk["verified_cost_s"]  # the estimate was low
