"""Assign sampling points to trips and order them to minimise the total mission time.

The problem is a capacitated vehicle routing problem with one depot (the base) and an
asymmetric travel-time matrix ``T`` (index 0 = base, i ≥ 1 = point i−1): each trip leaves the
base, visits at most ``capacity`` points (three tools in auger mode; unlimited in ablation mode,
i.e. one trip) and returns. The objective is the sum over trips of the travel time plus a fixed
per-trip service time (unloading, tool and liner change). The arm work at a point does not
depend on the order, so it is a constant and is left out.

- **Exact** (n ≤ ``exact_max_points``): the best order of every subset of ≤ capacity points is
  found by enumeration, then a dynamic programme over subsets (bit masks) combines them:
  f(S) = min over trips t ∋ min(S), t ⊆ S of c(t) + f(S∖t). This is optimal. With no capacity the
  single trip is a travelling salesman tour, solved by Held–Karp.
- **Heuristic** (larger n): Clarke–Wright savings build the trips, then a local search applies
  improving moves until none is left — relocate a point to another trip, swap two points of two
  trips (each trip re-ordered optimally by enumeration when small), and or-opt/2-opt inside a
  trip. Every move is accepted only if it lowers the objective, so the result is never worse
  than the savings solution; the tests compare it against the exact optimum on small cases.

Travel times come from :class:`TravelEstimator` (Reeds–Shepp or Dubins length at a cruise
speed plus the cost of cusps; cached), then the plan refines them with real routes.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.routing import kernels

__all__ = [
    "Schedule",
    "TravelEstimator",
    "brute_force_schedule",
    "choose_stops",
    "schedule_trips",
    "trip_cost",
]

FloatArray = NDArray[np.float64]
Pose = tuple[float, float, float]


@dataclass(frozen=True)
class Schedule:
    """Trips and their estimated cost.

    Attributes:
        trips: for each trip the point indices (0-based, into the mission's points) in visiting
            order.
        cost_s: objective: travel + per-trip service, s (estimated travel times).
        method: "exact", "heuristic" or "brute_force".
    """

    trips: tuple[tuple[int, ...], ...]
    cost_s: float
    method: str


Matrix = FloatArray | Sequence[Sequence[float]]
"""Travel times (n+1, n+1), s: an array, or its rows as lists (what the search loops index:
a list of floats is several times faster to index than an array)."""


def trip_cost(T: Matrix, order: Sequence[int], overhead_s: float) -> float:
    """Travel base → points (0-based indices, in order) → base, plus ``overhead_s``; s."""
    if not order:
        return 0.0
    if isinstance(T, np.ndarray):
        nodes = [0, *(i + 1 for i in order), 0]
        return float(sum(T[a, b] for a, b in itertools.pairwise(nodes))) + overhead_s
    rows = T
    t, prev = 0.0, 0
    for i in order:  # summed in the path's order (the same sum as over its pairs)
        t += rows[prev][i + 1]
        prev = i + 1
    return float(t + rows[prev][0]) + overhead_s


def _best_order(T: Matrix, pts: Sequence[int], overhead_s: float) -> tuple[float, tuple[int, ...]]:
    best = (math.inf, tuple(pts))
    for perm in itertools.permutations(pts):
        c = trip_cost(T, perm, overhead_s)
        if c < best[0] - 1e-12:
            best = (c, perm)
    return best


def _held_karp(T: FloatArray, overhead_s: float) -> tuple[float, tuple[int, ...]]:
    n = T.shape[0] - 1
    if n == 0:
        return 0.0, ()
    full = 1 << n
    INF = math.inf
    dp = np.full((full, n), INF)
    parent = np.full((full, n), -1, dtype=int)
    for j in range(n):
        dp[1 << j, j] = T[0, j + 1]
    for mask in range(1, full):
        for j in range(n):
            if not mask & (1 << j) or dp[mask, j] == INF:
                continue
            base = dp[mask, j]
            for k in range(n):
                if mask & (1 << k):
                    continue
                nm = mask | (1 << k)
                c = base + T[j + 1, k + 1]
                if c < dp[nm, k] - 1e-12:
                    dp[nm, k] = c
                    parent[nm, k] = j
    last = int(np.argmin(dp[full - 1] + T[1:, 0]))
    cost = float(dp[full - 1, last] + T[last + 1, 0])
    order = []
    mask, j = full - 1, last
    while j >= 0:
        order.append(j)
        pj = int(parent[mask, j])
        mask ^= 1 << j
        j = pj
    return cost + overhead_s, tuple(reversed(order))


def _exact(T: FloatArray, capacity: int, overhead_s: float) -> Schedule:
    n = T.shape[0] - 1
    R = T.tolist()
    trip: dict[int, tuple[float, tuple[int, ...]]] = {}
    for size in range(1, min(capacity, n) + 1):
        for combo in itertools.combinations(range(n), size):
            mask = sum(1 << i for i in combo)
            trip[mask] = _best_order(R, combo, overhead_s)
    full = (1 << n) - 1
    f = {0: 0.0}
    choice: dict[int, int] = {}
    # masks in increasing order: every subset is solved before its supersets
    by_low: dict[int, list[int]] = {}
    for m in trip:
        low = (m & -m).bit_length() - 1
        by_low.setdefault(low, []).append(m)
    for mask in range(1, full + 1):
        low = (mask & -mask).bit_length() - 1
        best, arg = math.inf, 0
        for t in by_low[low]:
            if t & mask == t:
                rest = f.get(mask ^ t)
                if rest is not None:
                    c = trip[t][0] + rest
                    if c < best - 1e-12:
                        best, arg = c, t
        f[mask] = best
        choice[mask] = arg
    trips = []
    mask = full
    while mask:
        t = choice[mask]
        trips.append(trip[t][1])
        mask ^= t
    return Schedule(tuple(trips), float(f[full]), "exact")


def _savings(T: FloatArray, capacity: int) -> list[list[int]]:
    n = T.shape[0] - 1
    routes: dict[int, list[int]] = {i: [i] for i in range(n)}
    where = {i: i for i in range(n)}
    pairs = []
    for i in range(n):
        for j in range(n):
            if i != j:
                pairs.append((T[i + 1, 0] + T[0, j + 1] - T[i + 1, j + 1], i, j))
    pairs.sort(key=lambda p: (-p[0], p[1], p[2]))
    for s, i, j in pairs:
        if s <= 0:
            break
        ri, rj = where[i], where[j]
        if ri == rj:
            continue
        a, b = routes[ri], routes[rj]
        if a[-1] != i or b[0] != j or len(a) + len(b) > capacity:
            continue
        a.extend(b)
        for k in b:
            where[k] = ri
        del routes[rj]
    return [routes[k] for k in sorted(routes)]


def _reorder(T: Matrix, pts: Sequence[int], overhead_s: float) -> tuple[float, list[int]]:
    if len(pts) <= 6:
        c, o = _best_order(T, pts, overhead_s)
        return c, list(o)
    return _two_opt(T, list(pts), overhead_s)


def _two_opt(T: Matrix, order: list[int], overhead_s: float) -> tuple[float, list[int]]:
    best = trip_cost(T, order, overhead_s)
    improved = True
    while improved:
        improved = False
        n = len(order)
        # or-opt: move a segment of 1..3 points elsewhere
        for seg in (1, 2, 3):
            for i in range(n - seg + 1):
                part = order[i : i + seg]
                rest = order[:i] + order[i + seg :]
                for k in range(len(rest) + 1):
                    cand = rest[:k] + part + rest[k:]
                    c = trip_cost(T, cand, overhead_s)
                    if c < best - 1e-9:
                        best, order, improved = c, cand, True
                        break
                if improved:
                    break
            if improved:
                break
        if improved:
            continue
        # 2-opt: reverse a segment (the matrix may be asymmetric, so recompute)
        for i in range(n - 1):
            for k in range(i + 2, n + 1):
                cand = order[:i] + order[i:k][::-1] + order[k:]
                c = trip_cost(T, cand, overhead_s)
                if c < best - 1e-9:
                    best, order, improved = c, cand, True
                    break
            if improved:
                break
    return best, order


def _local_search(
    T: FloatArray, trips: list[list[int]], capacity: int, overhead_s: float, neighbours: int = 8
) -> list[list[int]]:
    R = T.tolist()
    # Moves are tried only towards the trips of each point's nearest neighbours (by travel
    # time), so that one pass costs O(n) rather than O(n²).
    n = T.shape[0] - 1
    sym = T[1:, 1:] + T[1:, 1:].T
    near = [
        [int(j) for j in np.argsort(sym[i], kind="stable") if j != i][:neighbours] for i in range(n)
    ]
    costs: list[float] = []
    for k, t in enumerate(trips):
        c, trips[k] = _reorder(R, t, overhead_s)
        costs.append(c)
    where = {p: k for k, t in enumerate(trips) for p in t}
    improved, passes = True, 0
    while improved and passes < 50:
        improved = False
        passes += 1
        for pi in range(n):
            a = where[pi]
            for b in dict.fromkeys(where[j] for j in near[pi]):
                if b == a:
                    continue
                ta = [p for p in trips[a] if p != pi]
                ca, oa = _reorder(R, ta, overhead_s) if ta else (0.0, [])
                done = False
                if len(trips[b]) < capacity:  # relocate pi into trip b
                    cb, ob = _reorder(R, [*trips[b], pi], overhead_s)
                    if ca + cb < costs[a] + costs[b] - 1e-9:
                        trips[a], trips[b], costs[a], costs[b] = oa, ob, ca, cb
                        done = True
                if not done:
                    for pj in trips[b]:  # swap pi and pj
                        ca2, oa2 = _reorder(R, [*ta, pj], overhead_s)
                        cb2, ob2 = _reorder(R, [p if p != pj else pi for p in trips[b]], overhead_s)
                        if ca2 + cb2 < costs[a] + costs[b] - 1e-9:
                            trips[a], trips[b], costs[a], costs[b] = oa2, ob2, ca2, cb2
                            done = True
                            break
                if done:
                    where = {p: k for k, t in enumerate(trips) for p in t}
                    improved = True
                    break
    return [t for t in trips if t]


def _nearest_neighbour(T: FloatArray) -> list[int]:
    n = T.shape[0] - 1
    left = set(range(n))
    order: list[int] = []
    cur = 0
    while left:
        nxt = min(left, key=lambda j: (T[cur, j + 1], j))
        order.append(nxt)
        left.remove(nxt)
        cur = nxt + 1
    return order


def schedule_trips(
    T: FloatArray, capacity: int | None, overhead_s: float, exact_max_points: int = 10
) -> Schedule:
    """Trips minimising total travel + per-trip service time.

    Args:
        T: travel times, shape (n+1, n+1), s; index 0 is the base, i ≥ 1 is point i−1.
        capacity: points per trip at most; None for a single trip through all points.
        overhead_s: fixed service time per trip (unload, tool and liner change), s.
        exact_max_points: solve exactly up to this many points (≤ 12: the DP over subsets grows
            as 2^n).
    """
    T = np.asarray(T, float)
    n = T.shape[0] - 1
    if n == 0:
        return Schedule((), 0.0, "exact")
    cap = n if capacity is None else max(1, min(capacity, n))
    if n <= min(exact_max_points, 12):
        if cap >= n and capacity is None:
            c, order = _held_karp(T, overhead_s)
            return Schedule((order,), c, "exact")
        return _exact(T, cap, overhead_s)
    if cap >= n:
        c2, tour = _two_opt(T.tolist(), _nearest_neighbour(T), overhead_s)
        return Schedule((tuple(tour),), c2, "heuristic")
    trips = _local_search(T, _savings(T, cap), cap, overhead_s)
    cost = sum(trip_cost(T, t, overhead_s) for t in trips)
    # trips in order of their first point's distance from the base, for a readable plan
    trips.sort(key=lambda t: (T[0, t[0] + 1], t[0]))
    return Schedule(tuple(tuple(t) for t in trips), float(cost), "heuristic")


def _partitions(items: list[int], capacity: int) -> list[list[list[int]]]:
    if not items:
        return [[]]
    first, rest = items[0], items[1:]
    out = []
    for size in range(0, min(capacity - 1, len(rest)) + 1):
        for combo in itertools.combinations(rest, size):
            left = [x for x in rest if x not in combo]
            for tail in _partitions(left, capacity):
                out.append([[first, *combo], *tail])
    return out


def brute_force_schedule(T: FloatArray, capacity: int | None, overhead_s: float) -> Schedule:
    """Every partition into trips and every order: the reference for tests (n ≤ 8)."""
    T = np.asarray(T, float)
    n = T.shape[0] - 1
    cap = n if capacity is None else capacity
    best: tuple[float, tuple[tuple[int, ...], ...]] = (math.inf, ())
    for part in _partitions(list(range(n)), cap):
        total, orders = 0.0, []
        for block in part:
            c, o = _best_order(T, block, overhead_s)
            total += c
            orders.append(o)
        if total < best[0] - 1e-12:
            best = (total, tuple(orders))
    return Schedule(best[1], best[0], "brute_force")


class TravelEstimator:
    """Travel time between poses from the shortest Reeds–Shepp (or Dubins) path, cached.

    time = length / cruise speed + cusps × (2 shifts + a stop and a start) + a start and a stop.
    It ignores obstacles and slopes, so it is optimistic; the plan then routes every leg.

    Args:
        radius_m: minimum turning radius.
        cruise_m_per_s: speed on the way (below the top speed: the steering actuator and the
            ground slow the vehicle).
        shift_s: one transmission shift (F–N or N–R), s.
        start_stop_s: extra time of one start (throttle actuator) plus one stop, s.
        forward_only: Dubins (towing) instead of Reeds–Shepp.
    """

    def __init__(
        self,
        radius_m: float,
        cruise_m_per_s: float,
        shift_s: float,
        start_stop_s: float,
        forward_only: bool,
    ) -> None:
        self.radius_m = radius_m
        self.cruise_m_per_s = cruise_m_per_s
        self.shift_s = shift_s
        self.start_stop_s = start_stop_s
        self.forward_only = forward_only
        self._cache: dict[tuple[float, ...], float] = {}
        self.calls = 0

    def __call__(self, a: Pose, b: Pose) -> float:
        """Estimated travel time from pose ``a`` to pose ``b`` ((x_m, y_m, yaw_rad)), s."""
        key = (*a, *b)
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        self.calls += 1
        if (
            math.hypot(a[0] - b[0], a[1] - b[1]) < 1e-6
            and abs(math.remainder(a[2] - b[2], 2 * math.pi)) < 1e-6
        ):
            t = 0.0
        else:
            # the compiled shortest word (the same formulas as planner.routing.curves, which
            # the routing tests compare with it): ~100× faster, which the n² matrix needs
            kinds, out = np.empty(5, np.int64), np.empty(5)
            n = kernels.shortest_word(*a, *b, self.radius_m, self.forward_only, kinds, out)
            lens = out[:n].tolist()
            cusps = sum(1 for u, v in itertools.pairwise(lens) if (u < 0.0) != (v < 0.0))
            t = (
                sum(abs(v) for v in lens) / self.cruise_m_per_s
                + cusps * (2.0 * self.shift_s + self.start_stop_s)
                + self.start_stop_s
            )
        self._cache[key] = t
        return t

    def matrix(self, poses: Sequence[Pose]) -> FloatArray:
        """Pairwise times, shape (N, N), s."""
        n = len(poses)
        T = np.zeros((n, n))
        for i in range(n):
            for j in range(n):
                if i != j:
                    T[i, j] = self(poses[i], poses[j])
        return T


def choose_stops(
    base: Pose,
    candidates: Sequence[Sequence[Pose]],
    travel: Callable[[Pose, Pose], float],
) -> tuple[list[int], float]:
    """Pick one stop per visited point (in trip order) minimising the trip's travel (Viterbi).

    Args:
        base: start and end pose.
        candidates: for each point of the trip, in order, its candidate stop poses.
        travel: estimated time between two poses, s.

    Returns:
        (index of the chosen candidate for each point, the trip's travel time s).
    """
    if not candidates:
        return [], 0.0
    cost = [travel(base, p) for p in candidates[0]]
    back: list[list[int]] = []
    for k in range(1, len(candidates)):
        new, arg = [], []
        for q in candidates[k]:
            vals = [cost[i] + travel(p, q) for i, p in enumerate(candidates[k - 1])]
            j = int(np.argmin(vals))
            new.append(vals[j])
            arg.append(j)
        cost, back = new, [*back, arg]
    final = [c + travel(p, base) for c, p in zip(cost, candidates[-1], strict=True)]
    j = int(np.argmin(final))
    total = final[j]
    picks = [j]
    for arg in reversed(back):
        j = arg[j]
        picks.append(j)
    return list(reversed(picks)), float(total)
