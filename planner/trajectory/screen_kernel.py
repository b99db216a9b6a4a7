"""The path-shape search's screening solve on a :class:`planner.trajectory.path.ShapedPath`, as
one compiled (numba) kernel.

:func:`planner.trajectory.toppra_backend.screening_duration` (the first convexification solve
of ``solve_toppra``) builds the path dynamics with some sixty numpy operations on arrays of 51
points, ≈ 0.5 ms, ten times the compiled solve itself; the search makes 15–20 of them per
move. :func:`shaped_screening` computes the same numbers point by point: the shaped path
q(s), q'(s), q''(s); M(q)·q', M(q)·q'' + C(q, q')·q' and g(q) from the seed's closed forms
(:mod:`planner.dynamics.closed_form_kernel`); the coefficients of
:class:`planner.trajectory.constraints.PathDynamics`; the cruise-speed reference of
``solve_toppra``; the rows (:func:`planner.trajectory.rows_kernel.motor_rows`) and the TOPP-RA
solve (:func:`planner.trajectory.reachability_kernel.reachability`). It covers what the search
screens without loads (no ``external_load`` or ``tool_force``) on an arm the closed forms
cover; the caller uses the numpy form otherwise. ``tests/test_reachability_kernel.py``
compares the two.

Packed per-joint parameters ``kp`` (:data:`KP_SIZE`, n), rows ``KP_*``: motor rad per joint
unit, efficiency, motor inertia (kg·m²), Km, Kb, Ra, the joint speed limit, the joint-angle
load's amplitude (N·m at the motor) and phase.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.dynamics.closed_form_kernel import bias_into, mass_into
from planner.trajectory.reachability_kernel import reachability
from planner.trajectory.rows_kernel import JP_V, friction_levels, motor_rows

__all__ = ["KP_SIZE", "shaped_screening"]

KP_N, KP_ETA, KP_JM, KP_KM, KP_KB, KP_RA, KP_SPEED, KP_GA, KP_GP = range(9)
KP_SIZE = 9


@njit(cache=True, error_model="numpy")
def shaped_screening(
    q_from: np.ndarray,
    delta: np.ndarray,
    length_s: float,
    cd: np.ndarray,
    s: np.ndarray,
    rb: np.ndarray,
    kp: np.ndarray,
    jp: np.ndarray,
    control_period_s: float,
) -> float:
    """Duration (s) of the screening solve on the shaped path q_from + Δ·φ(s/S) with
    coefficients ``cd`` (2, n) at grid points ``s`` (P,); inf when no profile exists.
    ``rb`` the closed-form parameters, ``kp`` and ``jp`` the packed joint parameters
    (module docstring, :mod:`planner.trajectory.rows_kernel`)."""
    P = s.size
    n = q_from.size
    q = np.empty((P, n))
    dq = np.empty((P, n))
    ddq = np.empty((P, n))
    two_pi = 2.0 * np.pi
    for i in range(P):
        u = min(max(s[i], 0.0), length_s) / length_s
        w = two_pi * u
        sw, cw = math.sin(w), math.cos(w)
        for j in range(n):
            c, d = cd[0, j], cd[1, j]
            phi = u + c * u * (1.0 - u) + d * sw / two_pi
            q[i, j] = q_from[j] + delta[j] * phi
            dq[i, j] = delta[j] * (1.0 + c * (1.0 - 2.0 * u) + d * cw) / length_s
            ddq[i, j] = delta[j] * (-2.0 * c - two_pi * d * sw) / length_s**2
    Ia = np.empty((P, n))
    Ib = np.empty((P, n))
    Ig = np.empty((P, n))
    emf = np.empty((P, n))
    visc = np.empty((P, n))
    rip_a = np.empty((P, n))
    rip_b = np.empty((P, n))
    direction = np.empty((P, n))
    x_max = np.empty(P)
    at_rest = np.zeros(P)
    M = np.empty((n, n))
    g = np.empty(n)
    hb = np.empty(n)
    zero = np.zeros(n)
    for i in range(P):
        mass_into(rb, q[i], M)
        bias_into(rb, q[i], zero, g)
        bias_into(rb, q[i], dq[i], hb)
        at_rest[i] = 1.0 if abs(s[i]) <= 1e-8 else 0.0
        xm = np.inf
        for j in range(n):
            mdq = 0.0
            mdd = 0.0
            for k in range(n):
                mdq += M[j, k] * dq[i, k]
                mdd += M[j, k] * ddq[i, k]
            h = hb[j] - g[j] + mdd
            nn, eta, Jm = kp[KP_N, j], kp[KP_ETA, j], kp[KP_JM, j]
            Km, Kb, Ra = kp[KP_KM, j], kp[KP_KB, j], kp[KP_RA, j]
            ne = nn * eta
            Ia[i, j] = (mdq / ne + Jm * nn * dq[i, j]) / Km
            Ib[i, j] = (h / ne + Jm * nn * ddq[i, j]) / Km
            grav = kp[KP_GA, j] * math.sin(q[i, j] + kp[KP_GP, j])
            Ig[i, j] = (g[j] / ne + grav / eta) / Km
            emf[i, j] = Kb * nn * dq[i, j]
            visc[i, j] = nn * dq[i, j] / Km
            rip = Kb * nn * 0.5 * control_period_s / Ra
            rip_a[i, j] = rip * dq[i, j]
            rip_b[i, j] = rip * ddq[i, j]
            dqj = dq[i, j]
            direction[i, j] = 1.0 if dqj > 0.0 else (-1.0 if dqj < 0.0 else 0.0)
            if dqj != 0.0:
                xm = min(xm, kp[KP_SPEED, j] / abs(dqj))
        x_max[i] = min(xm * xm, 1e8)
    # Friction senses: here and at the neighbours (MotorLimitConstraint).
    d_lo = np.empty((P, n))
    d_hi = np.empty((P, n))
    two = False
    for i in range(P):
        ip, inx = max(i - 1, 0), min(i + 1, P - 1)
        for j in range(n):
            a, b, c = direction[ip, j], direction[i, j], direction[inx, j]
            d_lo[i, j] = min(a, min(b, c))
            d_hi[i, j] = max(a, max(b, c))
            two = two or d_lo[i, j] != d_hi[i, j]
    senses = np.empty((2 if two else 1, P, n))
    senses[0] = d_lo
    if two:
        senses[1] = d_hi
    # The cruise-speed reference (solve_toppra's first), then set_reference's clip.
    zero_load = np.zeros((P, n))
    ones = np.ones((P, n))
    x_ref = np.empty(P)
    for i in range(P):
        stick = at_rest[i] != 0.0
        best = np.inf
        for j in range(n):
            d = direction[i, j]
            coul, vcoef = friction_levels(jp, j, d, stick)
            Ra, Km = kp[KP_RA, j], kp[KP_KM, j]
            gv = Ra * (Ig[i, j] + coul / Km)
            dv = Ra * (vcoef * visc[i, j]) + emf[i, j]
            cr = max(jp[JP_V, j] - abs(gv), 0.0) / abs(dv) if abs(dv) > 0.0 else np.inf
            best = min(best, cr)
        xr = min(best * best, x_max[i])
        if not (math.isfinite(xr) and xr > 0.0):
            xr = 0.25 * x_max[i]
        floor = max(1e-6 * min(x_max[i], 1e4), 1e-12)
        x_ref[i] = min(max(xr, floor), x_max[i])
    a, b, c, _dabs, _lim, _kind = motor_rows(
        Ia,
        Ib,
        Ig,
        zero_load,
        emf,
        visc,
        rip_a,
        rip_b,
        direction,
        at_rest,
        senses,
        x_ref,
        x_max,
        ones,
        ones,
        jp,
        True,
    )
    _K, xs, ok = reachability(a, b, c, x_max, s)
    if not ok:
        return np.inf
    total = 0.0
    sd_prev = math.sqrt(max(math.sqrt(xs[0]) ** 2, 0.0))
    for i in range(P - 1):
        sd = math.sqrt(max(math.sqrt(xs[i + 1]) ** 2, 0.0))
        total += 2.0 * (s[i + 1] - s[i]) / (sd_prev + sd)
        sd_prev = sd
    return total
