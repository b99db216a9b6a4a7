"""The motor-derived limits of :class:`planner.trajectory.online.OnlineMotion` as a compiled
(numba) kernel.

The formulas are those of ``OnlineMotion.limits_reference`` (the module docstring of
:mod:`planner.trajectory.online`), with M(q), g(q) from the seed's closed forms
(:mod:`planner.dynamics.closed_form_kernel`) and the Coriolis coefficients C_i (h_i = q̇ᵀ·C_i·q̇,
h quadratic in q̇) from h at the unit vectors and their pairwise sums. Why: the straight-line
Python translation of the casadi graph costs ≈ 8–15 µs, and a 1 kHz step that re-derives the
limits (every 0.02 rad of travel, 1–2 % of the steps) must stay inside a p99 of 20 µs; here
it costs ≈ 1 µs plus the call. ``tests/test_online_soak.py`` compares it with the reference.

Packed per-joint parameters ``op`` (:data:`OP_SIZE`, n), rows ``OP_*``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from planner.dynamics.closed_form_kernel import bias_into, mass_into

__all__ = ["OP_SIZE", "online_limits"]

(OP_N, OP_NE, OP_K, OP_VB, OP_TB, OP_JM, OP_CP, OP_CN, OP_BP, OP_BN, OP_EMF, OP_VNL) = range(12)
OP_RA, OP_KM, OP_KB, OP_TAU_E = 12, 13, 14, 15
OP_SIZE = 16


@njit(cache=True, error_model="numpy")
def online_limits(
    q: np.ndarray,
    rb: np.ndarray,
    op: np.ndarray,
    speed_fraction: float,
    dt_s: float,
    resync_fraction: float,
) -> tuple[np.ndarray, float]:
    """(limits (7, n): v_max, v_min, a_max, a_min, j_max and the velocity and acceleration
    tracking tolerances ``resync_fraction``·max(v_max, −v_min) and the same of a; ok) at
    ``q`` (n,). ``ok`` is the smallest quantity the reference requires to be > 0 (voltage and
    torque left after the load in both passes, the accelerations); when it is not, the caller
    asks the reference, which names the joint."""
    n = q.size
    M = np.empty((n, n))
    g = np.empty(n)
    z = np.zeros(n)
    mass_into(rb, q, M)
    bias_into(rb, q, z, g)
    # h_i(q̇) = Σ_jk C_i[j, k]·q̇_j·q̇_k, C_i symmetric: C_i[j, j] = h_i(e_j),
    # C_i[j, k] = (h_i(e_j + e_k) − h_i(e_j) − h_i(e_k)) / 2.
    C = np.empty((n, n, n))
    hj = np.empty((n, n))
    e = np.zeros(n)
    out = np.empty(n)
    for j in range(n):
        e[:] = 0.0
        e[j] = 1.0
        bias_into(rb, q, e, out)
        for i in range(n):
            hj[j, i] = out[i] - g[i]
            C[i, j, j] = hj[j, i]
    for j in range(n):
        for k in range(j + 1, n):
            e[:] = 0.0
            e[j] = 1.0
            e[k] = 1.0
            bias_into(rb, q, e, out)
            for i in range(n):
                c = 0.5 * ((out[i] - g[i]) - hj[j, i] - hj[k, i])
                C[i, j, k] = c
                C[i, k, j] = c
    J = np.empty(n)
    gm = np.empty(n)
    for i in range(n):
        J[i] = op[OP_JM, i] + M[i, i] / (op[OP_N, i] * op[OP_NE, i])
        gm[i] = g[i] / op[OP_NE, i]
    E = np.zeros(n)
    vp = np.empty(n)
    vn = np.empty(n)
    ap = np.empty(n)
    an = np.empty(n)
    ok = np.inf
    for _pass in range(2):
        for i in range(n):
            k = op[OP_K, i]
            nn = op[OP_N, i]
            W_pos = op[OP_VB, i] - k * (gm[i] + op[OP_CP, i] + E[i])
            W_neg = op[OP_VB, i] + k * (gm[i] + op[OP_CN, i] - E[i])
            T_pos = op[OP_TB, i] - (gm[i] + op[OP_CP, i] + E[i])
            T_neg = op[OP_TB, i] + (gm[i] + op[OP_CN, i] - E[i])
            ok = min(ok, min(min(W_pos, W_neg), min(T_pos, T_neg)))
            kv_pos = op[OP_EMF, i] + k * op[OP_BP, i] * nn
            kv_neg = op[OP_EMF, i] + k * op[OP_BN, i] * nn
            v_pos = min(speed_fraction * W_pos / kv_pos, op[OP_VNL, i])
            v_neg = min(speed_fraction * W_neg / kv_neg, op[OP_VNL, i])
            vp[i] = v_pos
            vn[i] = v_neg
            ap[i] = min(
                (W_pos - kv_pos * v_pos) / (k * J[i] * nn),
                (T_pos - op[OP_BP, i] * nn * v_pos) / (J[i] * nn),
            )
            an[i] = min(
                (W_neg - kv_neg * v_neg) / (k * J[i] * nn),
                (T_neg - op[OP_BN, i] * nn * v_neg) / (J[i] * nn),
            )
        if _pass == 0:
            for i in range(n):
                acc = 0.0
                for j in range(n):
                    if j != i:
                        acc += abs(M[i, j]) * max(ap[j], an[j])
                    for kk in range(n):
                        acc += abs(C[i, j, kk]) * max(vp[j], vn[j]) * max(vp[kk], vn[kk])
                E[i] = acc / op[OP_NE, i]
    res = np.empty((7, n))
    for i in range(n):
        ok = min(ok, min(ap[i], an[i]))
        tau_mech = J[i] * op[OP_RA, i] / (op[OP_KM, i] * op[OP_KB, i])
        t_ramp = max(max(tau_mech, op[OP_TAU_E, i]), 4.0 * dt_s)
        res[0, i] = vp[i]
        res[1, i] = -vn[i]
        res[2, i] = ap[i]
        res[3, i] = -an[i]
        res[4, i] = max(ap[i], an[i]) / t_ramp
        res[5, i] = resync_fraction * max(vp[i], vn[i])
        res[6, i] = resync_fraction * max(ap[i], an[i])
    return res, ok
