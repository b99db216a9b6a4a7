"""The rows of :class:`planner.trajectory.constraints.MotorLimitConstraint` and their
linearisation gap, as compiled (numba) kernels.

The equations are those of :mod:`planner.trajectory.constraints` (its module docstring and
``PathDynamics.coefficients`` / ``spread_A`` / ``MotorLimitConstraint._build_rows``), evaluated
point by point in the same order of operations, so the rows are those of the numpy expressions
to the last bit (``tests/test_reachability_kernel.py``). Why compiled: building them with numpy
costs ≈ 0.4 ms per reference (some 60 array operations on (P, n) arrays of 50–100 points), as
much as the whole TOPP-RA solve of :mod:`planner.trajectory.reachability_kernel`.

Packed per-joint parameters ``jp`` (:data:`JP_SIZE`, n), rows ``JP_*``: Ra, Km, the sliding
Coulomb friction of each sense (signed), the breakaway torque of each sense (signed: positive
for +, negative for −), the viscous coefficients, the Stribeck excess (A) and the ripple bound
(A), the current and voltage limits.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["JP_SIZE", "friction_levels", "linearisation_gap", "motor_rows"]

(JP_RA, JP_KM, JP_CP, JP_CN, JP_BRKP, JP_BRKN, JP_BP, JP_BN, JP_SX_A, JP_RIP_A, JP_I, JP_V) = range(
    12
)
JP_SIZE = 12


@njit(cache=True, error_model="numpy")
def friction_levels(jp: np.ndarray, j: int, d: float, stick: bool) -> tuple[float, float]:
    """(Coulomb, viscous) friction of joint ``j`` moving in sense ``d`` (0: none): break-away
    instead of Coulomb where the path is at rest (``stick``)."""
    if d > 0:
        return (jp[JP_BRKP, j] if stick else jp[JP_CP, j]), jp[JP_BP, j]
    if d < 0:
        return (jp[JP_BRKN, j] if stick else jp[JP_CN, j]), jp[JP_BN, j]
    return 0.0, 0.0


@njit(cache=True, error_model="numpy")
def _lines(xr: float, xmax: float) -> tuple[float, float, float, float, float, float]:
    """(p, r) of the tangent at x_r and of the chords on [0, x_r] and [x_r, max(X_max, x_r)]
    (:func:`planner.trajectory.constraints.sqrt_bound_line`)."""
    xm = max(xmax, xr)
    sr = math.sqrt(xr)
    r0 = 1.0 / (sr + sr)
    r1 = 1.0 / (math.sqrt(0.0 * xr) + sr)
    r2 = 1.0 / (sr + math.sqrt(xm))
    return sr - r0 * xr, r0, math.sqrt(0.0 * xr) - r1 * (0.0 * xr), r1, sr - r2 * xr, r2


@njit(cache=True, error_model="numpy")
def motor_rows(
    Ia: np.ndarray,
    Ib: np.ndarray,
    Ig: np.ndarray,
    load_A: np.ndarray,
    emf: np.ndarray,
    visc: np.ndarray,
    ripple_a: np.ndarray,
    ripple_b: np.ndarray,
    direction: np.ndarray,
    at_rest: np.ndarray,
    senses: np.ndarray,
    x_ref: np.ndarray,
    x_max: np.ndarray,
    scale_V: np.ndarray,
    scale_I: np.ndarray,
    jp: np.ndarray,
    voltage_rows: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rows a·u + b·x + c ≤ 0 at P points, each (P, M), and per row |δ| (P, M), its limit L
    (P, M) and which √x bound it takes (M,) (0 tangent, 1 and 2 the chords), for the friction
    senses ``senses`` (S, P, n) (M = S·(2 or 3)·3·n, in the column order of
    ``MotorLimitConstraint._build_rows``). Per-point inputs (P, n) but ``at_rest``, ``x_ref``,
    ``x_max`` (P,); ``x_ref`` already clipped."""
    P, n = Ia.shape
    S = senses.shape[0]
    R = 3 if voltage_rows else 2
    M = S * R * 3 * n
    a = np.empty((P, M))
    b = np.empty((P, M))
    c = np.empty((P, M))
    dabs = np.empty((P, M))
    lim = np.empty((P, M))
    kind = np.empty(M, dtype=np.int64)
    for sidx in range(S):
        for r in range(R):
            for blk in range(3):
                for j in range(n):
                    kind[((sidx * R + r) * 3 + blk) * n + j] = blk
    for i in range(P):
        p0, r0, p1, r1, p2, r2 = _lines(x_ref[i], x_max[i])
        stick = at_rest[i] != 0.0
        for sidx in range(S):
            for j in range(n):
                d = senses[sidx, i, j]
                Ra, Km = jp[JP_RA, j], jp[JP_KM, j]
                coul, vcoef = friction_levels(jp, j, d, stick)
                if d != direction[i, j]:
                    vcoef = 0.0
                gi = Ig[i, j] + load_A[i, j] + coul / Km
                di = vcoef * visc[i, j]
                al, be = Ia[i, j], Ib[i, j]
                up = jp[JP_RIP_A, j] + (jp[JP_SX_A, j] if (d > 0 and not stick) else 0.0)
                down = jp[JP_RIP_A, j] + (jp[JP_SX_A, j] if (d < 0 and not stick) else 0.0)
                ra, rb = ripple_a[i, j], ripple_b[i, j]
                L_I = jp[JP_I, j] * scale_I[i, j]
                for r in range(R):
                    if r == 0:
                        A, B, G, D, L, ke = al + ra, be + rb, gi, di, L_I, 1.0
                    elif r == 1:
                        A, B, G, D, L, ke = al - ra, be - rb, gi, di, L_I, 1.0
                    else:
                        A, B, G = Ra * al, Ra * be, Ra * gi
                        D = Ra * di + emf[i, j]
                        L, ke = jp[JP_V, j] * scale_V[i, j], Ra
                    sg = 1.0 if D >= 0.0 else -1.0
                    worst = ke * (up if sg > 0.0 else down)
                    worst_neg = ke * (down if sg > 0.0 else up)
                    col = ((sidx * R + r) * 3) * n + j
                    a[i, col] = sg * A
                    b[i, col] = sg * (B + D * r0)
                    c[i, col] = sg * (G + D * p0) + worst - L
                    col1 = col + n
                    a[i, col1] = -sg * A
                    b[i, col1] = -sg * (B + D * r1)
                    c[i, col1] = -sg * (G + D * p1) + worst_neg - L
                    col2 = col + 2 * n
                    a[i, col2] = -sg * A
                    b[i, col2] = -sg * (B + D * r2)
                    c[i, col2] = -sg * (G + D * p2) + worst_neg - L
                    for cc in (col, col1, col2):
                        dabs[i, cc] = abs(D)
                        lim[i, cc] = L
    return a, b, c, dabs, lim, kind


@njit(cache=True, error_model="numpy")
def linearisation_gap(
    a: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    dabs: np.ndarray,
    lim: np.ndarray,
    kind: np.ndarray,
    x_ref: np.ndarray,
    x_max: np.ndarray,
    u: np.ndarray,
    x: np.ndarray,
    active_tol: float,
) -> float:
    """``MotorLimitConstraint.linearisation_gap`` on the rows of :func:`motor_rows`: the largest
    |δ|·|bound − √x| / L over the rows within ``active_tol``·L of binding at the solution
    (u (P−1,), x (P,)), with the u of the segment before and after each point."""
    P, M = a.shape
    gap = 0.0
    for i in range(P):
        xx = min(max(x[i], 0.0), x_max[i])
        sq = math.sqrt(xx)
        p0, r0, p1, r1, p2, r2 = _lines(x_ref[i], x_max[i])
        e0 = p0 + r0 * xx - sq
        e1 = sq - p1 - r1 * xx
        e2 = sq - p2 - r2 * xx
        u_after = u[i] if i < P - 1 else u[P - 2]
        u_before = u[i - 1] if i > 0 else u[0]
        for k in range(M):
            err = e0 if kind[k] == 0 else (e1 if kind[k] == 1 else e2)
            cost = dabs[i, k] * err / lim[i, k]
            if cost <= gap:
                continue
            tol = active_tol * lim[i, k]
            for u_pt in (u_after, u_before):
                val = a[i, k] * u_pt + b[i, k] * xx + c[i, k]
                if -val <= tol:
                    gap = cost
                    break
    return gap
