"""Re-scheduling on routed times (planner.mission.rounds): where the routes are slower than the
estimates in a way the estimator cannot see, the schedule kept is better on routed times than
the first one, and its cost is that of its routed legs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from doubles import StraightRoute

from planner.machines import repo_root
from planner.mission import MissionPlan, Route, load_mission, plan_mission
from planner.mission import rounds as rounds_mod
from planner.mission.prepare import Pose, Prepared

DEFAULT_ROUNDS = rounds_mod.ROUTE_ROUNDS


def _walled_router(prep: Prepared, a: Pose, b: Pose) -> Route:
    """Straight at 1.5 m/s plus 10 s, and 200 s more for a leg that crosses a north-south wall
    through the median east coordinate of the stops (a test double for terrain the free-space
    estimator does not know: the first schedule crosses it more often than it must)."""
    n = 10
    length = float(math.hypot(b[0] - a[0], b[1] - a[1]))
    wall_x = float(np.median([s.candidates[0].pose[0] for s in prep.stops if s.candidates]))
    crosses = (a[0] - wall_x) * (b[0] - wall_x) < 0.0
    xs, ys = np.linspace(a[0], b[0], n), np.linspace(a[1], b[1], n)
    duration = 10.0 + length / 1.5 + (200.0 if crosses else 0.0)
    return StraightRoute(xs, ys, np.full(n, a[2]), duration, length)


def _plan(monkeypatch: pytest.MonkeyPatch, rounds: int) -> MissionPlan:
    monkeypatch.setattr(rounds_mod, "ROUTE_ROUNDS", rounds)
    m = load_mission(repo_root() / "missions" / "auger_3x3.yaml", {"planning.verify": False})
    return plan_mission(m, router=_walled_router, workers=1)


def test_rescheduling_avoids_what_the_estimates_missed(monkeypatch: pytest.MonkeyPatch) -> None:
    first = _plan(monkeypatch, 1)
    final = _plan(monkeypatch, DEFAULT_ROUNDS)
    assert first.schedule is not None and final.schedule is not None
    assert first.schedule_check is not None and final.schedule_check is not None
    assert first.schedule_check.rounds == 1
    # both costs are routed costs: travel of the routed legs + the per-trip service
    for plan, chk in ((first, first.schedule_check), (final, final.schedule_check)):
        assert plan.schedule is not None
        assert chk.verified_cost_s == pytest.approx(plan.schedule.cost_s, rel=1e-12)
    assert final.schedule.cost_s < first.schedule.cost_s - 100.0  # fewer wall crossings
    # the same first schedule was the starting point of both
    assert final.schedule_check.first_estimated_cost_s == pytest.approx(
        first.schedule_check.first_estimated_cost_s
    )
    # every point is still served once, by the legs of the kept schedule
    served = sorted(i for trip in final.schedule.trips for i in trip)
    assert served == list(range(len(final.mission.points)))
    assert len(final.legs) == len(final.mission.points) + len(final.schedule.trips)
