"""Compiled (numba) run of the coupled arm simulator: the same equations, in one kernel.

:class:`planner.sim.arm.ArmSimulator` runs this kernel instead of its Python engine when the arm is
one of the seed's two closed-form structures and every load has a tabulated form (see
``planner.sim.arm``). It is a line-by-line port of ``PythonEngine`` (planner.sim.engine) and of the
controller loop of ``ArmSimulator.track`` — same substeps, same stick–slip iteration with the locked
joints' huge reflected inertia, same event splitting, same ledger — with pinocchio's ABA and RNEA
replaced by the closed forms of ``planner.dynamics.closed_form``:

- ``PRR`` (B.22–B.24): M(q) depends on q3 only; h from H23 = m3·l2·(xc3·S3 + yc3·C3);
  G = (−m123·gᵀz1, 0, 0).
- ``PPR`` (8.11–8.13, generalised to an off-axis link 3): M constant but for M13(θ3),
  h1 = m3·eᵀR(θ3)[−xc3, −yc3]·θ̇3², G with link 3's off-axis term.

Everything here works on plain arrays (SI, joint order); the packing of the parameters, the
state and the loads is in ``planner.sim.arm``. Row indices of the packed arrays are the
module constants below. Only the arithmetic's order differs from the Python engine (ABA vs a
3×3 Cholesky solve), so the two agree to rounding.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner.dynamics.closed_form_kernel import bias_into as _bias
from planner.dynamics.closed_form_kernel import mass_into as _mass

__all__ = [
    "N_PARAMS",
    "N_STATE",
    "run",
    "tool_positions",
]

# --- rows of the per-joint parameter array P (N_PARAMS, n)
P_N, P_ETA, P_NETA, P_JM, P_ARM0, P_KM, P_KB, P_RA, P_LA = 0, 1, 2, 3, 4, 5, 6, 7, 8
P_CP, P_CN, P_BP, P_BN, P_BRKP, P_BRKN, P_SX, P_SV = 9, 10, 11, 12, 13, 14, 15, 16
P_RA_A, P_RK, P_RP, P_GA, P_GP, P_TB, P_FS, P_KC, P_CC = 17, 18, 19, 20, 21, 22, 23, 24, 25
P_HG, P_LOW, P_UPP, P_BND = 26, 27, 28, 29
N_PARAMS = 30

# --- rows of the per-joint state array S (N_STATE, n)
S_Q, S_QD, S_S, S_LIM, S_THM, S_WM, S_TC, S_I, S_RIP, S_GEF, S_STR = range(11)
S_EIN, S_ECU, S_EMAG, S_ECONV, S_EFR, S_ETR, S_EEXT = range(11, 18)
S_ACCI, S_ACCI2, S_ACCIMAX = 18, 19, 20
N_STATE = 21

# --- scalars: C (constants) and Z (state)
C_LOCK, C_DT, C_HAS_L, C_HAS_RIP, C_HAS_GEF, C_HAS_STR, C_ANY_TB = 0, 1, 2, 3, 4, 5, 6
Z_T, Z_EIMP, Z_ACCT = 0, 1, 2

# --- rigid-body closed-form parameters rb: planner.dynamics.closed_form_kernel (RB_* rows)

EV_STICK, EV_BREAKAWAY, EV_LIMIT = 0, 1, 2
_N_WORK = 15  # rows of the per-run scratch space of _advance / _substep_links / _solve
_EPS_T = 1e-12


@njit(cache=True, error_model="numpy")
def _solve_spd(A: np.ndarray, b: np.ndarray, x: np.ndarray) -> None:
    """x = A⁻¹ b for a symmetric positive definite A (n, n) (Cholesky; A is overwritten)."""
    n = b.size
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        d = math.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= A[i, k] * x[k]
        x[i] = s / A[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= A[k, i] * x[k]
        x[i] = s / A[i, i]


# ----------------------------------------------------------------------------- loads
@njit(cache=True, error_model="numpy")
def _pwl(x: float, xs: np.ndarray, ys: np.ndarray, lo: int, cnt: int) -> float:
    """Piecewise-linear through (xs, ys)[lo:lo+cnt], held constant beyond the ends."""
    if x <= xs[lo]:
        return ys[lo]
    last = lo + cnt - 1
    if x >= xs[last]:
        return ys[last]
    i = lo
    while xs[i + 1] <= x:
        i += 1
    return ys[i] + (x - xs[i]) * (ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i])


@njit(cache=True, error_model="numpy")
def _loads(
    t: float,
    q: np.ndarray,
    qd: np.ndarray,
    li: np.ndarray,
    lf: np.ndarray,
    xs: np.ndarray,
    ys: np.ndarray,
    out: np.ndarray,
) -> None:
    """The tabulated load (``TabulatedLoad.packed``) into ``out`` (n,)."""
    out[:] = 0.0
    for k in range(li.shape[0]):
        if li[k, 7] == 1:  # ContactTerm: unilateral spring-damper on one joint
            j = li[k, 0]
            sense = lf[k, 2]
            x = sense * (lf[k, 5] - q[j])
            if x > 0.0:
                f = lf[k, 3] * x - lf[k, 4] * sense * qd[j]
                if f > 0.0:
                    out[j] += sense * f
            continue
        f = lf[k, 0]
        if li[k, 4] > 0:
            f *= _pwl(q[li[k, 1]], xs, ys, li[k, 3], li[k, 4])
        if lf[k, 1] > 0.0:
            v = qd[li[k, 2]]
            sense = lf[k, 2]
            if sense != 0.0 and sense * v <= 0.0:
                f = 0.0
            else:
                f *= math.tanh(v / lf[k, 1])
        if li[k, 6] > 0:
            f *= _pwl(t, xs, ys, li[k, 5], li[k, 6])
        out[li[k, 0]] += f


# ----------------------------------------------------------------------------- engine
@njit("void(f8[:, :], i8[:], f8, i8, i8)", cache=True, error_model="numpy")
def _event(ev: np.ndarray, evn: np.ndarray, t: float, j: int, kind: int) -> None:
    """Book an event (time, joint, kind) in ``ev`` (cap, 3); ``evn[0]`` counts them all,
    also those beyond the capacity (the caller then runs again with room for them)."""
    k = evn[0]
    if k < ev.shape[0]:
        ev[k, 0] = t
        ev[k, 1] = j
        ev[k, 2] = kind
    evn[0] = k + 1


@njit(cache=True, error_model="numpy")
def _kinetic(
    rb: np.ndarray, P: np.ndarray, S: np.ndarray, q: np.ndarray, qd: np.ndarray, M: np.ndarray
) -> float:
    """Kinetic energy, J: links + rotors (rotor speed n·q̇, a two-body joint's own)."""
    _mass(rb, q, M)
    n = q.size
    e = 0.0
    for i in range(n):
        for k in range(n):
            e += qd[i] * M[i, k] * qd[k]
    r = 0.0
    for j in range(n):
        w = S[S_WM, j] if P[P_TB, j] != 0.0 else P[P_N, j] * qd[j]
        r += P[P_JM, j] * w * w
    return 0.5 * e + 0.5 * r


@njit(cache=True, error_model="numpy")
def _solve(
    h: float,
    V: np.ndarray,
    qm: np.ndarray,
    tau_ext: np.ndarray,
    blocked: np.ndarray,
    P: np.ndarray,
    S: np.ndarray,
    C: np.ndarray,
    Z: np.ndarray,
    rb: np.ndarray,
    ev: np.ndarray,
    evn: np.ndarray,
    w: np.ndarray,
    u: np.ndarray,
    i_mid: np.ndarray,
    f: np.ndarray,
    wk: np.ndarray,
    M: np.ndarray,
) -> None:
    """``PythonEngine._solve``: mid-step solution with the stuck set, releasing joints whose
    holding torque exceeds breakaway; w, u, i_mid, f out. ``wk`` (≥ 8, n) and ``M`` (n, n):
    scratch space (allocated once per run: a tick is ≈ 1 µs of arithmetic, and each small
    array allocated per substep cost about a twentieth of that)."""
    nj = V.size
    half = 0.5 * h
    Ra_e = wk[0]
    V_e = wk[1]
    for j in range(nj):
        if C[C_HAS_L] != 0.0:
            Ra_e[j] = P[P_RA, j] + 2.0 * P[P_LA, j] / h
            V_e[j] = V[j] + 2.0 * P[P_LA, j] / h * S[S_I, j]
        else:
            Ra_e[j] = P[P_RA, j]
            V_e[j] = V[j]
    qd = S[S_QD]
    s = S[S_S]
    tau = wk[2]
    arm = wk[3]
    c_s = wk[4]
    b_s = wk[5]
    bias = wk[6]
    rhs = wk[7]
    _bias(rb, qm, qd, bias)
    while True:
        any_stuck = False
        for j in range(nj):
            sj = s[j]
            c_s[j] = 0.0
            b_s[j] = 0.0
            if P[P_TB, j] != 0.0:
                tau[j] = P[P_NETA, j] * S[S_TC, j] + tau_ext[j] - S[S_GEF, j]
                arm[j] = C[C_LOCK] if sj == 0.0 else 0.0
                any_stuck = any_stuck or sj == 0.0
                continue
            if sj > 0.0:
                c, b = P[P_CP, j] + S[S_STR, j], P[P_BP, j]
            elif sj < 0.0:
                c, b = P[P_CN, j] - S[S_STR, j], P[P_BN, j]
            else:
                c, b = 0.0, P[P_BP, j]
                any_stuck = True
            c_s[j], b_s[j] = c, b
            g = P[P_KM, j] / Ra_e[j]
            D = P[P_NETA, j] * P[P_N, j] * (g * P[P_KB, j] + b)
            tau[j] = (
                P[P_NETA, j] * (g * V_e[j] - c - S[S_RIP, j]) + tau_ext[j] - S[S_GEF, j] - D * qd[j]
            )
            arm[j] = C[C_LOCK] if sj == 0.0 else P[P_ARM0, j] + half * D
        _mass(rb, qm, M)
        for j in range(nj):
            M[j, j] += arm[j]
            rhs[j] = tau[j] - bias[j]
        _solve_spd(M, rhs, w)
        if not any_stuck:
            break
        for j in range(nj):
            if s[j] == 0.0:
                w[j] = 0.0
        _mass(rb, qm, M)
        best, jb, hold_b = 1.0, -1, 0.0
        for j in range(nj):
            if s[j] != 0.0 or blocked[j]:
                continue
            rn = bias[j]
            for k in range(nj):
                rn += M[j, k] * w[k]
            hold = (tau[j] - rn) / P[P_NETA, j]
            if hold > 0.0:
                r = 0.0 if S[S_LIM, j] > 0.0 else hold / P[P_BRKP, j]
            else:
                r = 0.0 if S[S_LIM, j] < 0.0 else -hold / P[P_BRKN, j]
            if r > best:
                best, jb, hold_b = r, j, hold
        if jb < 0:
            break
        s[jb] = 1.0 if hold_b > 0.0 else -1.0
        S[S_LIM, jb] = 0.0
        _event(ev, evn, Z[Z_T], jb, EV_BREAKAWAY)
    for j in range(nj):
        u[j] = qd[j] + half * w[j]
        i_mid[j] = (V_e[j] - P[P_KB, j] * P[P_N, j] * u[j]) / Ra_e[j]
        f[j] = c_s[j] + b_s[j] * P[P_N, j] * u[j] if s[j] != 0.0 else 0.0


@njit(cache=True, error_model="numpy")
def _commit(
    h: float,
    V: np.ndarray,
    w: np.ndarray,
    u: np.ndarray,
    i_mid: np.ndarray,
    f: np.ndarray,
    tau_ext: np.ndarray,
    P: np.ndarray,
    S: np.ndarray,
    Z: np.ndarray,
) -> None:
    """``PythonEngine._commit``: advance the link states by h and book the energies."""
    for j in range(V.size):
        nj = P[P_N, j]
        qd_j = S[S_QD, j]
        qd_new = qd_j + h * w[j]
        if P[P_TB, j] != 0.0:
            S[S_EEXT, j] += h * (tau_ext[j] - S[S_GEF, j]) * u[j]
            S[S_ETR, j] -= h * P[P_NETA, j] * S[S_TC, j] * u[j]
            S[S_Q, j] = S[S_Q, j] + h * u[j]
            S[S_QD, j] = qd_new
            continue
        Kb, Km, Ra, La = P[P_KB, j], P[P_KM, j], P[P_RA, j], P[P_LA, j]
        wm = nj * u[j]
        im = i_mid[j]
        if La > 0.0:
            i_start = S[S_I, j]
            i_new = 2.0 * im - i_start
            S[S_EMAG, j] += 0.5 * La * (i_new * i_new - i_start * i_start)
        else:
            i_start = (V[j] - Kb * nj * qd_j) / Ra
            i_new = (V[j] - Kb * nj * qd_new) / Ra
        S[S_EIN, j] += h * V[j] * im
        S[S_ECU, j] += h * Ra * im * im
        S[S_ECONV, j] += h * (Kb - Km) * im * wm
        S[S_EFR, j] += h * f[j] * wm
        eta = P[P_ETA, j]
        if eta != 1.0:
            net = Km * im - P[P_JM, j] * nj * w[j] - f[j] - S[S_RIP, j]
            S[S_ETR, j] += h * (1.0 - eta) * net * wm
        S[S_EEXT, j] += h * ((tau_ext[j] - S[S_GEF, j]) * u[j] - S[S_RIP, j] * wm)
        S[S_ACCI, j] += h * im
        S[S_ACCI2, j] += h * im * im
        big = max(abs(i_start), abs(i_new))
        if big > S[S_ACCIMAX, j]:
            S[S_ACCIMAX, j] = big
        S[S_Q, j] = S[S_Q, j] + h * u[j]
        S[S_QD, j] = qd_new
        S[S_I, j] = i_new
    Z[Z_ACCT] += h
    Z[Z_T] += h


@njit(cache=True, error_model="numpy")
def _effect_loads(h: float, qm: np.ndarray, P: np.ndarray, S: np.ndarray, C: np.ndarray) -> None:
    """``PythonEngine._effect_loads``: ripple, joint-angle load, Stribeck excess, coupling."""
    nj = qm.size
    if C[C_HAS_RIP] != 0.0:
        for j in range(nj):
            A = P[P_RA_A, j]
            if A == 0.0:
                continue
            tb = P[P_TB, j] != 0.0
            th0 = S[S_THM, j] if tb else P[P_N, j] * S[S_Q, j]
            w0 = S[S_WM, j] if tb else P[P_N, j] * S[S_QD, j]
            a0 = P[P_RK, j] * th0 + P[P_RP, j]
            da = P[P_RK, j] * w0 * h
            if abs(da) > 1e-6:
                S[S_RIP, j] = A * (math.cos(a0) - math.cos(a0 + da)) / da
            else:
                S[S_RIP, j] = A * math.sin(a0 + 0.5 * da)
    if C[C_HAS_GEF] != 0.0:
        for j in range(nj):
            if P[P_GA, j] != 0.0:
                S[S_GEF, j] = P[P_N, j] * P[P_GA, j] * math.sin(qm[j] + P[P_GP, j])
    if C[C_HAS_STR] != 0.0:
        for j in range(nj):
            if P[P_SX, j] != 0.0:
                w = S[S_WM, j] if P[P_TB, j] != 0.0 else P[P_N, j] * S[S_QD, j]
                S[S_STR, j] = P[P_SX, j] * math.exp(-((w / P[P_SV, j]) ** 2))
    for j in range(nj):
        if P[P_TB, j] == 0.0:
            continue
        d = S[S_THM, j] - P[P_N, j] * S[S_Q, j]
        hg = P[P_HG, j]
        if hg > 0.0 and -hg <= d <= hg:
            S[S_TC, j] = 0.0
            continue
        e = d - hg if d > hg else (d + hg if hg > 0.0 else d)
        S[S_TC, j] = P[P_KC, j] * e + P[P_CC, j] * (S[S_WM, j] - P[P_N, j] * S[S_QD, j])


@njit(cache=True, error_model="numpy")
def _advance_rotors(
    h: float,
    V: np.ndarray,
    P: np.ndarray,
    S: np.ndarray,
    Z: np.ndarray,
    ev: np.ndarray,
    evn: np.ndarray,
) -> None:
    """``PythonEngine._advance_rotors``: the two-body joints' rotors over h (as the single-joint
    kernel)."""
    for j in range(V.size):
        if P[P_TB, j] == 0.0:
            continue
        Km, Kb, Ra, La, Jm = P[P_KM, j], P[P_KB, j], P[P_RA, j], P[P_LA, j], P[P_JM, j]
        w, th, vj = S[S_WM, j], S[S_THM, j], V[j]
        i0 = S[S_I, j] if La > 0.0 else (vj - Kb * w) / Ra
        if La > 0.0:
            i_inf = (vj - Kb * w) / Ra
            cur = i_inf + (S[S_I, j] - i_inf) * math.exp(-h * Ra / La)
            tau_m, b_el = Km * cur, 0.0
        else:
            cur = 0.0
            tau_m, b_el = Km * vj / Ra, Km * Kb / Ra
        drive = tau_m - S[S_RIP, j] - S[S_TC, j]
        fs = P[P_FS, j]
        if w == 0.0:
            sgn = 1.0 if drive > fs else (-1.0 if drive < -fs else 0.0)
        else:
            sgn = 1.0 if w > 0.0 else -1.0
        fr, bv, w_new = 0.0, 0.0, 0.0
        if sgn != 0.0:
            if sgn > 0.0:
                fr, bv = P[P_CP, j], P[P_BP, j]
            else:
                fr, bv = P[P_CN, j], P[P_BN, j]
            fr += sgn * S[S_STR, j]
            w_new = (Jm * w + h * (drive - fr)) / (Jm + h * (bv + b_el))
            if w_new * sgn <= 0.0:
                frac = w / (w - w_new) if w != 0.0 else 0.0
                th_new = th + 0.5 * w * frac * h
                w_new = 0.0
            else:
                th_new = th + h * w_new
        else:
            th_new = th
        if w == 0.0 and w_new != 0.0:
            _event(ev, evn, Z[Z_T] - h, j, EV_BREAKAWAY)
        elif w != 0.0 and w_new == 0.0:
            _event(ev, evn, Z[Z_T], j, EV_STICK)
        dth = th_new - th
        if La > 0.0:
            i_new = cur
            im = 0.5 * (i0 + i_new)
            S[S_EMAG, j] += 0.5 * La * (i_new * i_new - i0 * i0)
        else:
            i_new = (vj - Kb * w_new) / Ra
            im = i_new
        S[S_EIN, j] += h * vj * im
        S[S_ECU, j] += h * Ra * im * im
        S[S_ECONV, j] += (Kb - Km) * im * dth
        S[S_EFR, j] += (fr + bv * w_new) * dth
        S[S_EEXT, j] -= S[S_RIP, j] * dth
        S[S_ETR, j] += S[S_TC, j] * dth
        S[S_ACCI, j] += h * im
        S[S_ACCI2, j] += h * im * im
        big = max(abs(i0), abs(i_new))
        if big > S[S_ACCIMAX, j]:
            S[S_ACCIMAX, j] = big
        S[S_I, j] = i_new
        S[S_THM, j] = th_new
        S[S_WM, j] = w_new


@njit(cache=True, error_model="numpy")
def _substep_links(
    h: float,
    V: np.ndarray,
    qm: np.ndarray,
    P: np.ndarray,
    S: np.ndarray,
    C: np.ndarray,
    Z: np.ndarray,
    rb: np.ndarray,
    li: np.ndarray,
    lf: np.ndarray,
    xs: np.ndarray,
    ys: np.ndarray,
    ev: np.ndarray,
    evn: np.ndarray,
    wk: np.ndarray,
    mk: np.ndarray,
    blocked: np.ndarray,
) -> None:
    """``PythonEngine._substep_links``: the links over h, split at zero-velocity and end-stop
    events. ``wk`` (N_WORK, n), ``mk`` (2, n, n), ``blocked`` (n,): scratch space."""
    tau_ext = wk[8]
    _loads(Z[Z_T] + 0.5 * h, qm, S[S_QD], li, lf, xs, ys, tau_ext)
    remaining = h
    blocked[:] = False
    w = wk[9]
    u = wk[10]
    i_mid = wk[11]
    f = wk[12]
    s_before = wk[13]
    M = mk[1]
    nj = V.size
    s, q, qd = S[S_S], S[S_Q], S[S_QD]
    tries = 4 * nj + 8
    for it in range(tries + 1):  # (one call site per function: the kernel compiles faster)
        s_before[:] = s
        _solve(
            remaining, V, qm, tau_ext, blocked, P, S, C, Z, rb, ev, evn, w, u, i_mid, f, wk, mk[0]
        )
        alpha, jev, kind = 1.0, -1, 0
        for j in range(nj):
            sj = s[j]
            if sj == 0.0 or it == tries:  # the last try commits whatever it found
                continue
            qd_new = qd[j] + remaining * w[j]
            if sj * qd_new <= 0.0 and P[P_TB, j] == 0.0:
                den = qd[j] - qd_new
                a_v = qd[j] / den if (sj * qd[j] > 0.0 and den != 0.0) else 0.0
                a_v = min(max(a_v, 0.0), 1.0)
                if a_v < alpha or jev < 0:
                    alpha, jev, kind = a_v, j, 1
            if P[P_BND, j] != 0.0:
                q_new = q[j] + remaining * u[j]
                dq = q_new - q[j]
                lo, hi = P[P_LOW, j], P[P_UPP, j]
                if q_new < lo and u[j] < 0.0:
                    a_l = min(max((lo - q[j]) / dq, 0.0), 1.0)
                    if a_l < alpha or jev < 0:
                        alpha, jev, kind = a_l, j, 2
                elif q_new > hi and u[j] > 0.0:
                    a_l = min(max((hi - q[j]) / dq, 0.0), 1.0)
                    if a_l < alpha or jev < 0:
                        alpha, jev, kind = a_l, j, 3
        if jev < 0:
            _commit(remaining, V, w, u, i_mid, f, tau_ext, P, S, Z)
            return
        h1 = alpha * remaining
        if h1 > _EPS_T * h:
            _solve(h1, V, qm, tau_ext, blocked, P, S, C, Z, rb, ev, evn, w, u, i_mid, f, wk, mk[0])
            _commit(h1, V, w, u, i_mid, f, tau_ext, P, S, Z)
            remaining -= h1
        j = jev
        ke0 = _kinetic(rb, P, S, q, qd, M) if kind >= 2 else 0.0
        if kind == 2:
            q[j] = P[P_LOW, j]
            S[S_LIM, j] = -1.0
        elif kind == 3:
            q[j] = P[P_UPP, j]
            S[S_LIM, j] = 1.0
        qd[j] = 0.0
        s[j] = 0.0
        if s_before[j] == 0.0:
            blocked[j] = True
        _event(ev, evn, Z[Z_T], j, EV_STICK if kind == 1 else EV_LIMIT)
        for k in range(nj):
            if P[P_TB, k] != 0.0:
                continue
            if s[k] != 0.0 and s[k] * qd[k] < 0.0:
                qd[k] = 0.0
                s[k] = 0.0
        if kind >= 2:
            Z[Z_EIMP] += ke0 - _kinetic(rb, P, S, q, qd, M)
        if remaining <= _EPS_T * h:
            return


@njit(cache=True, error_model="numpy")
def _advance(
    duration: float,
    V: np.ndarray,
    P: np.ndarray,
    S: np.ndarray,
    C: np.ndarray,
    Z: np.ndarray,
    rb: np.ndarray,
    li: np.ndarray,
    lf: np.ndarray,
    xs: np.ndarray,
    ys: np.ndarray,
    ev: np.ndarray,
    evn: np.ndarray,
    wk: np.ndarray,
    mk: np.ndarray,
    blocked: np.ndarray,
) -> None:
    """``PythonEngine.advance``: equal substeps ≤ dt_s with V held (``wk``, ``mk``,
    ``blocked``: scratch space, as :func:`_substep_links`)."""
    k = max(1, math.ceil(duration / C[C_DT] - 1e-9))
    h = duration / k
    nj = V.size
    qm = wk[14]
    for _ in range(k):
        for j in range(nj):
            qm[j] = S[S_Q, j] + 0.5 * h * S[S_QD, j]
        _effect_loads(h, qm, P, S, C)
        _substep_links(h, V, qm, P, S, C, Z, rb, li, lf, xs, ys, ev, evn, wk, mk, blocked)
        if C[C_ANY_TB] != 0.0:
            _advance_rotors(h, V, P, S, Z, ev, evn)


@njit(cache=True, error_model="numpy")
def _record_state(
    k: int,
    P: np.ndarray,
    S: np.ndarray,
    out_q: np.ndarray,
    out_qd: np.ndarray,
    out_stuck: np.ndarray,
    out_th: np.ndarray,
    out_wm: np.ndarray,
) -> None:
    """The sample k of the state (the fields of ``Recorder.state``)."""
    for j in range(S.shape[1]):
        tb = P[P_TB, j] != 0.0
        out_q[k, j] = S[S_Q, j]
        out_qd[k, j] = S[S_QD, j]
        out_stuck[k, j] = S[S_WM, j] == 0.0 if tb else S[S_S, j] == 0.0
        out_th[k, j] = S[S_THM, j] if tb else P[P_N, j] * S[S_Q, j]
        out_wm[k, j] = S[S_WM, j] if tb else P[P_N, j] * S[S_QD, j]


@njit(cache=True, error_model="numpy")
def run(
    closed_loop: bool,
    t: np.ndarray,
    V_in: np.ndarray,
    th_ref: np.ndarray,
    w_ref: np.ndarray,
    ctl: np.ndarray,
    gains: np.ndarray,
    P: np.ndarray,
    S: np.ndarray,
    C: np.ndarray,
    Z: np.ndarray,
    rb: np.ndarray,
    li: np.ndarray,
    lf: np.ndarray,
    xs: np.ndarray,
    ys: np.ndarray,
    out_f: np.ndarray,
    out_b: np.ndarray,
    ev: np.ndarray,
    evn: np.ndarray,
) -> None:
    """A whole run: open loop (``V_in`` (K, n) held over [t_k, t_k+1)) or, with
    ``closed_loop``, the controller of ``ArmSimulator.track`` at every tick (``V_in`` the
    feedforward voltage, ``th_ref``/``w_ref`` (K, n) the reference at the motor, ``ctl`` =
    [T_s, beta, quantised, filter_reference], ``gains`` rows kp_m, kd_m, V_max, encoder
    resolution, initial filtered speed (5, n)).

    Fills ``out_f`` (8, K, n): q, qd, motor angle, motor speed, voltage, mean current, mean
    i², max |i|; ``out_b`` (2, K, n): stuck, saturated; ``ev`` (cap, 3) the events (time s,
    joint, kind EV_*) and ``evn[0]`` their number (more than cap: run again with more room).
    """
    K = t.size
    nj = S.shape[1]
    o_q, o_qd, o_th, o_wm = out_f[0], out_f[1], out_f[2], out_f[3]
    o_v, o_i, o_i2, o_imax = out_f[4], out_f[5], out_f[6], out_f[7]
    o_stuck, o_sat = out_b[0], out_b[1]
    T = ctl[0]
    beta = ctl[1]
    quant = ctl[2] != 0.0
    match = ctl[3] != 0.0
    kp_m, kd_m, vmax, res = gains[0], gains[1], gains[2], gains[3]
    vc = np.zeros(nj)
    th = np.empty(nj)
    th_prev = np.empty(nj)
    w_f = gains[4].copy()
    w_fr = gains[4].copy()
    wr = np.empty(nj)
    wk = np.empty((_N_WORK, nj))
    mk = np.empty((2, nj, nj))
    blocked = np.zeros(nj, dtype=np.bool_)
    for j in range(nj):
        x = S[S_THM, j] if P[P_TB, j] != 0.0 else P[P_N, j] * S[S_Q, j]
        th_prev[j] = math.floor(x / res[j] + 1e-9) * res[j] if quant else x
    for k in range(K):
        if closed_loop:
            for j in range(nj):
                x = S[S_THM, j] if P[P_TB, j] != 0.0 else P[P_N, j] * S[S_Q, j]
                th[j] = math.floor(x / res[j] + 1e-9) * res[j] if quant else x
            kp = k - 1 if k > 0 else 0
            for j in range(nj):
                if match:
                    w_fr[j] += beta * ((th_ref[k, j] - th_ref[kp, j]) / T - w_fr[j])
                    wr[j] = w_fr[j]
                else:
                    wr[j] = w_ref[k, j]
                w_f[j] += beta * ((th[j] - th_prev[j]) / T - w_f[j])
                v = V_in[k, j] + kp_m[j] * (th_ref[k, j] - th[j]) + kd_m[j] * (wr[j] - w_f[j])
                vm = vmax[j]
                o_sat[k, j] = not (-vm <= v <= vm)
                vc[j] = vm if v > vm else (-vm if v < -vm else v)
                th_prev[j] = th[j]
        else:
            for j in range(nj):
                vc[j] = V_in[k, j]
                o_sat[k, j] = False
        _record_state(k, P, S, o_q, o_qd, o_stuck, o_th, o_wm)
        for j in range(nj):
            o_v[k, j] = vc[j]
        if k + 1 < K:
            for j in range(nj):
                S[S_ACCI, j] = 0.0
                S[S_ACCI2, j] = 0.0
                S[S_ACCIMAX, j] = 0.0
            Z[Z_ACCT] = 0.0
            Z[Z_T] = t[k]
            dur = T if closed_loop else t[k + 1] - t[k]
            _advance(dur, vc, P, S, C, Z, rb, li, lf, xs, ys, ev, evn, wk, mk, blocked)
            inv = 1.0 / Z[Z_ACCT]
            for j in range(nj):
                o_i[k, j] = S[S_ACCI, j] * inv
                o_i2[k, j] = S[S_ACCI2, j] * inv
                o_imax[k, j] = S[S_ACCIMAX, j]
    last = K - 1
    for j in range(nj):
        if P[P_LA, j] > 0.0:
            i = S[S_I, j]
        else:
            wm = S[S_WM, j] if P[P_TB, j] != 0.0 else P[P_N, j] * S[S_QD, j]
            i = (o_v[last, j] - P[P_KB, j] * wm) / P[P_RA, j]
        o_i[last, j] = i
        o_i2[last, j] = i * i
        o_imax[last, j] = abs(i)


@njit(cache=True, error_model="numpy")
def tool_positions(
    rows: np.ndarray, prismatic: np.ndarray, tip: np.ndarray, q: np.ndarray
) -> np.ndarray:
    """Tool tips (T, 3), m, base axes, of states q (T, n) along the modified D-H chain
    ``rows`` (n, 4) = [a, α, d, θ] (frame {i} = {i−1}·RotX(α)·TransX(a)·RotZ(θ)·TransZ(d),
    the joint variable added to d or θ), ``tip`` (3,) in the last frame."""
    T, nj = q.shape
    out = np.empty((T, 3))
    R = np.empty((3, 3))
    Rn = np.empty((3, 3))
    Rj = np.empty((3, 3))
    p = np.empty(3)
    for k in range(T):
        R[:] = 0.0
        R[0, 0] = R[1, 1] = R[2, 2] = 1.0
        p[:] = 0.0
        for j in range(nj):
            a, al, d, th = rows[j, 0], rows[j, 1], rows[j, 2], rows[j, 3]
            if prismatic[j]:
                d = d + q[k, j]
            else:
                th = th + q[k, j]
            ca, sa = math.cos(al), math.sin(al)
            ct, st = math.cos(th), math.sin(th)
            ox, oy, oz = a, -sa * d, ca * d
            for i in range(3):
                p[i] += R[i, 0] * ox + R[i, 1] * oy + R[i, 2] * oz
            Rj[0, 0], Rj[0, 1], Rj[0, 2] = ct, -st, 0.0
            Rj[1, 0], Rj[1, 1], Rj[1, 2] = st * ca, ct * ca, -sa
            Rj[2, 0], Rj[2, 1], Rj[2, 2] = st * sa, ct * sa, ca
            for i in range(3):
                for m in range(3):
                    Rn[i, m] = R[i, 0] * Rj[0, m] + R[i, 1] * Rj[1, m] + R[i, 2] * Rj[2, m]
            R[:] = Rn
        for i in range(3):
            out[k, i] = p[i] + R[i, 0] * tip[0] + R[i, 1] * tip[1] + R[i, 2] * tip[2]
    return out
