"""toppra's TOPP-RA passes (reachability analysis, seidel LP) as one compiled (numba) kernel.

Why: a toppra solve of 100 stages is about 300 two-variable LPs of ≈ 1 µs each in toppra's
Cython seidel solver, and 3–4 ms of Python around them (the constraint's parameters turned into
the interpolation scheme, a solver wrapper per reference, a Python call per stage). The
convexification of :mod:`planner.trajectory.toppra_backend` solves 2–5 of them per plan and the
path-shape search of :func:`planner.trajectory.plan_move` 15–20 more, so that Python was most of
a plan's time. :func:`reachability` runs the same algorithm on the same rows in one call:

- the rows a·u + b·x + c ≤ 0 at every grid point in toppra's *interpolation* scheme (stage i
  holds the rows of point i with (u, x) and those of point i+1 with (u, x + 2Δ_i·u); the last
  stage its own rows twice), the speed bound 0 ≤ x ≤ x_max, u within ±1e8 (toppra's
  ``VAR_MIN``/``VAR_MAX``);
- the backward pass of controllable sets K (toppra's ``compute_controllable_sets`` with the
  objective (±1e-9, ∓1) of :func:`planner.trajectory.toppra_backend.reused_toppra`), from
  K[N] = [0, 0] (rest at the end);
- toppra's forward pass (``compute_parameterization``: greedy largest x_{i+1} in K[i+1] from
  rest, x_{i+1} = max(x − 1e-8, 0.9999·x) clamped into K[i+1], up to 10 retries with x_i
  lowered by 0.1 % when a stage's LP fails by rounding);
- each LP by Seidel's incremental algorithm as toppra's ``cy_solve_lp2d`` (its tolerances 1e-10
  and 1e-8, the last stage's two active rows tried first, one warm start for the LPs that
  maximise x and one for those that minimise it).

The plans equal toppra's to rounding: ``tests/test_reachability_kernel.py`` solves the same
constraint with both and compares K, x and the duration.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["reachability"]

FloatArray = NDArray[np.float64]

_LP_TINY = 1e-10  # cy_seidel_solverwrapper: TINY
_LP_SMALL = 1e-8  # cy_seidel_solverwrapper: SMALL
_VAR_MIN = -1e8
_VAR_MAX = 1e8
_INF_1D = 1e10
_FWD_TINY = 1e-8  # toppra.constants.TINY (the forward pass)
_FWD_SMALL = 1e-5  # toppra.constants.SMALL
_MAX_TRIES = 10  # toppra.constants.MAX_TRIES


@njit(cache=True, error_model="numpy")
def _lp1d(
    v0: float, nrows: int, a: np.ndarray, b: np.ndarray, low: float, high: float
) -> tuple[bool, float, int]:
    """max v0·t s.t. a·t + b ≤ 0, low ≤ t ≤ high: (feasible, t, active row or −1/−2)."""
    cur_min, act_min = low, -1
    cur_max, act_max = high, -2
    for i in range(nrows):
        if a[i] > _LP_TINY:
            t = -b[i] / a[i]
            if t < cur_max:
                cur_max, act_max = t, i
        elif a[i] < -_LP_TINY:
            t = -b[i] / a[i]
            if t > cur_min:
                cur_min, act_min = t, i
    if cur_min > cur_max:
        return False, 0.0, 0
    if abs(v0) < _LP_TINY or v0 < 0:
        return True, cur_min, act_min
    return True, cur_max, act_max


@njit(cache=True, error_model="numpy")
def _lp2d(
    v: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    active: np.ndarray,
    index_map: np.ndarray,
    a_1d: np.ndarray,
    b_1d: np.ndarray,
    out: np.ndarray,
) -> bool:
    """max v·(u, x) s.t. a·u + b·x + c ≤ 0 (rows), low ≤ (u, x) ≤ high, by Seidel's algorithm
    as toppra's ``cy_solve_lp2d``; ``active`` (2,) the warm start in and the active rows out,
    the optimum into ``out`` (2,). False when infeasible."""
    nrows = a.shape[0]
    opt0 = 0.0
    opt1 = 0.0
    act0 = 0
    act1 = 0
    for i in range(2):
        if low[i] > high[i]:
            return False
    if v[0] > _LP_TINY:
        opt0, act0 = high[0], -2
    else:
        opt0, act0 = low[0], -1
    if v[1] > _LP_TINY:
        opt1, act1 = high[1], -4
    else:
        opt1, act1 = low[1], -3
    cur = 2
    if (
        active[0] >= 0
        and active[0] < nrows
        and active[1] >= 0
        and active[1] < nrows
        and active[0] != active[1]
    ):
        index_map[0] = active[1]
        index_map[1] = active[0]
        for i in range(nrows):
            if i != active[0] and i != active[1]:
                index_map[cur] = i
                cur += 1
    else:
        for i in range(nrows):
            index_map[i] = i
    for k in range(nrows):
        i = index_map[k]
        if a[i] * opt0 + b[i] * opt1 + c[i] < _LP_TINY:
            continue
        act0 = i
        nrm = a[i] * a[i] + b[i] * b[i]
        z0 = -a[i] * c[i] / nrm
        z1 = -b[i] * c[i] / nrm
        d0 = -b[i]
        d1 = a[i]
        v1d = d0 * v[0] + d1 * v[1]
        n1d = 4 + k
        for j in range(n1d):
            if j == k:
                aj, bj, cj = -1.0, 0.0, low[0]
            elif j == k + 1:
                aj, bj, cj = 1.0, 0.0, -high[0]
            elif j == k + 2:
                aj, bj, cj = 0.0, -1.0, low[1]
            elif j == k + 3:
                aj, bj, cj = 0.0, 1.0, -high[1]
            else:
                r = index_map[j]
                aj, bj, cj = a[r], b[r], c[r]
            den = d0 * aj + d1 * bj
            if den > _LP_TINY:
                a_1d[j] = 1.0
                b_1d[j] = (cj + z1 * bj + z0 * aj) / den
            elif den < -_LP_TINY:
                a_1d[j] = -1.0
                b_1d[j] = -(cj + z1 * bj + z0 * aj) / den
            else:
                if cj + z1 * bj + z0 * aj > _LP_SMALL:
                    return False
                a_1d[j] = 0.0
                b_1d[j] = -1.0
        ok, t, ac = _lp1d(v1d, n1d, a_1d, b_1d, -_INF_1D, _INF_1D)
        if not ok:
            return False
        opt0 = z0 + t * d0
        opt1 = z1 + t * d1
        if ac < k:
            act1 = index_map[ac]
        elif ac == k:
            act1 = -1
        elif ac == k + 1:
            act1 = -2
        elif ac == k + 2:
            act1 = -3
        elif ac == k + 3:
            act1 = -4
        else:
            return False
    out[0] = opt0
    out[1] = opt1
    active[0] = act0
    active[1] = act1
    return True


@njit(cache=True, error_model="numpy")
def reachability(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, x_max: np.ndarray, s: np.ndarray
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Rest-to-rest TOPP-RA on rows a·u + b·x + c ≤ 0 (each (P, m)) at grid points ``s`` (P,)
    with 0 ≤ x ≤ ``x_max`` (P,) (module docstring): (K (P, 2) the controllable sets of x = ṡ²,
    x (P,) the profile, ok). Not ok when a set is empty (K has NaN rows from there) or the
    forward pass fails (x has NaN from there)."""
    P, m = a.shape
    N = P - 1
    nC = 2 + 2 * m
    A = np.zeros((P, nC))
    B = np.zeros((P, nC))
    C = np.zeros((P, nC))
    for i in range(P):
        nxt = i + 1 if i < N else i
        dl = 2.0 * (s[i + 1] - s[i]) if i < N else 0.0
        for k in range(m):
            A[i, 2 + k] = a[i, k]
            B[i, 2 + k] = b[i, k]
            C[i, 2 + k] = c[i, k]
            A[i, 2 + m + k] = a[nxt, k] + dl * b[nxt, k] if i < N else a[i, k]
            B[i, 2 + m + k] = b[nxt, k]
            C[i, 2 + m + k] = c[nxt, k]
    index_map = np.zeros(nC, dtype=np.int64)
    a_1d = np.zeros(nC + 4)
    b_1d = np.zeros(nC + 4)
    act_up = np.zeros(2, dtype=np.int64)  # toppra's upper solver: objectives with g[1] > 0
    act_dn = np.zeros(2, dtype=np.int64)
    low = np.empty(2)
    high = np.empty(2)
    v = np.zeros(2)
    sol = np.zeros(2)
    K = np.zeros((P, 2))
    xs = np.full(P, np.nan)

    def stage(
        i: int, g0: float, g1: float, x_lo: float, x_hi: float, n_lo: float, n_hi: float
    ) -> bool:
        low[0], high[0] = _VAR_MIN, _VAR_MAX
        low[1], high[1] = 0.0, min(_VAR_MAX, x_max[i])
        if x_lo == x_lo:
            low[1] = max(low[1], x_lo)
        if x_hi == x_hi:
            high[1] = min(high[1], x_hi)
        if i < N:
            dd = 2.0 * (s[i + 1] - s[i])
            A[i, 0], B[i, 0], C[i, 0] = -dd, -1.0, n_lo
            A[i, 1], B[i, 1], C[i, 1] = dd, 1.0, -n_hi
        else:
            A[i, 0], B[i, 0], C[i, 0] = 0.0, 0.0, -1.0
            A[i, 1], B[i, 1], C[i, 1] = 0.0, 0.0, -1.0
        v[0], v[1] = -g0, -g1
        act = act_up if g1 > 0 else act_dn
        return _lp2d(v, A[i], B[i], C[i], low, high, act, index_map, a_1d, b_1d, sol)

    nan = np.nan
    lo, hi = 0.0, 0.0
    K[N, 0], K[N, 1] = lo, hi
    for i in range(N - 1, -1, -1):
        hi_new = sol[1] if stage(i, 1e-9, -1.0, nan, nan, lo, hi) else nan
        lo_new = sol[1] if stage(i, -1e-9, 1.0, nan, nan, K[i + 1, 0], K[i + 1, 1]) else nan
        if lo_new == lo_new:
            lo_new = max(lo_new, 0.0)
        lo, hi = lo_new, hi_new
        K[i, 0], K[i, 1] = lo, hi
        if lo != lo or hi != hi:
            K[:i] = nan
            return K, xs, False
    if K[0, 0] > _FWD_SMALL or K[0, 1] + _FWD_SMALL < 0.0:
        return K, xs, False
    xs[0] = 0.0
    tries = 0
    i = 0
    while i < N:
        ok = xs[i] == xs[i] and stage(
            i, -2.0 * (s[i + 1] - s[i]), -1.0, xs[i], xs[i], K[i + 1, 0], K[i + 1, 1]
        )
        if not ok:
            if tries < _MAX_TRIES:
                xs[i] = max(xs[i] - _FWD_TINY, 0.999 * xs[i])
                tries += 1
            else:
                xs[i + 1 :] = nan
                return K, xs, False
        else:
            tries = 0
            x_next = xs[i] + 2.0 * (s[i + 1] - s[i]) * sol[0]
            x_next = max(x_next - _FWD_TINY, 0.9999 * x_next)
            xs[i + 1] = min(K[i + 1, 1], max(K[i + 1, 0], x_next))
            i += 1
    return K, xs, True
