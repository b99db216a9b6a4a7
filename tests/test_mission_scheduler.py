"""The scheduler: trips and visiting order against brute force, the Viterbi choice of stops."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planner.mission.scheduler import (
    TravelEstimator,
    brute_force_schedule,
    choose_stops,
    schedule_trips,
    trip_cost,
)


def _random_matrix(rng: np.random.Generator, n: int) -> np.ndarray:
    P = rng.uniform(0.0, 200.0, (n + 1, 2))
    T = np.linalg.norm(P[:, None] - P[None], axis=2) + rng.uniform(0.0, 20.0, (n + 1, n + 1))
    np.fill_diagonal(T, 0.0)
    return T


@pytest.mark.parametrize("n", [1, 2, 4, 5, 7])
def test_scheduler_exact_matches_brute_force(n: int) -> None:
    rng = np.random.default_rng(100 + n)
    for _ in range(3):
        T = _random_matrix(rng, n)
        for cap in (3, None):
            got = schedule_trips(T, cap, 300.0)
            ref = brute_force_schedule(T, cap, 300.0)
            assert got.method == "exact"
            assert got.cost_s == pytest.approx(ref.cost_s, rel=1e-12)
            # the reported cost is the cost of the reported trips
            assert got.cost_s == pytest.approx(sum(trip_cost(T, t, 300.0) for t in got.trips))


def test_scheduler_heuristic_is_sane() -> None:
    rng = np.random.default_rng(7)
    ratios = []
    for _ in range(4):
        T = _random_matrix(rng, 10)
        exact = schedule_trips(T, 3, 300.0, exact_max_points=10)
        heur = schedule_trips(T, 3, 300.0, exact_max_points=1)
        assert heur.method == "heuristic"
        ratios.append(heur.cost_s / exact.cost_s)
    assert min(ratios) >= 1.0 - 1e-12  # never better than the optimum
    assert max(ratios) <= 1.10  # savings + local search lands within 10 % here
    big = _random_matrix(rng, 60)
    sched = schedule_trips(big, 3, 300.0)
    flat = sorted(i for t in sched.trips for i in t)
    assert flat == list(range(60))  # every point exactly once
    assert max(len(t) for t in sched.trips) <= 3
    assert len(sched.trips) == 20  # a per-trip service time of 300 s fills every trip


def test_viterbi_stop_choice_is_optimal() -> None:
    est = TravelEstimator(9.75, 2.5, 8.6, 10.0, forward_only=False)
    base = (0.0, 0.0, 0.0)
    rng = np.random.default_rng(3)
    cands = [[(30.0 + 5 * k, 10.0 * k, float(h)) for h in rng.uniform(-3, 3, 3)] for k in range(3)]
    picks, cost = choose_stops(base, cands, est)
    best = min(
        est(base, a) + est(a, b) + est(b, c) + est(c, base) for a, b, c in itertools.product(*cands)
    )
    assert cost == pytest.approx(best)
    chosen = [cands[k][p] for k, p in enumerate(picks)]
    assert est(base, chosen[0]) + est(chosen[0], chosen[1]) + est(chosen[1], chosen[2]) + est(
        chosen[2], base
    ) == pytest.approx(best)
