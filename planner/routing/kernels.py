"""Compiled (numba) kernels of the routing search: the words of the shortest Reeds–Shepp and
Dubins paths, the planner's exact objective of a segment chain, and the validity check of the
footprint, slopes and comms along it.

RRT* prices and checks thousands of motions per query; in Python each costs ~0.1–1 ms, here a
few µs. The formulas are those of :mod:`planner.routing.curves` (the readable reference; the
tests compare the two, and both with OMPL's lengths) and of
:meth:`planner.routing.ompl_planner.OmplCarPlanner` (which packs the parameters).

Conventions: a word is ``kinds`` (int64: +1 L, −1 R, 0 S; L = steering left whatever the
direction) and ``lengths`` (float64, m, signed: < 0 driven in reverse), ``n`` entries used.
Poses (x_m, y_m, yaw_rad) are in the site's local frame.

Packed parameters (float64 arrays; indices are the ``C_*`` / ``V_*`` constants below):

- cost ``cp``: speeds, limits and actuator times of :class:`planner.routing.speed.SpeedLimits`,
  flags for hazard / terrain;
- validity ``vp``: distance-field grid, required clearances, terrain grid, slope limits, comms.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = [
    "C_SIZE",
    "V_SIZE",
    "chain_cost",
    "chain_valid",
    "edge_cost",
    "motion_cost",
    "motion_valid",
    "shortest_word",
    "state_valid",
    "waypoints_cost",
    "waypoints_word",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_PI = math.pi
_TWO_PI = 2.0 * math.pi
_ZERO = 10.0 * 2.220446049250313e-16
_END_TOL = 1e-7

# cost parameter indices
C_VMAX, C_VREV, C_ALAT, C_STAB, C_POWER, C_MG, C_CRR = 0, 1, 2, 3, 4, 5, 6
C_KRATE, C_SHIFT, C_BRAKE, C_ALLOW, C_ATHR, C_ADEC, C_RADIUS = 7, 8, 9, 10, 11, 12, 13
C_HAZARD, C_TERRAIN, C_PIECE = 14, 15, 16
C_HX0, C_HY0, C_HINV, C_TX0, C_TY0, C_TINV = 17, 18, 19, 20, 21, 22
C_SIZE = 23
# validity parameter indices
V_X0, V_Y0, V_INV, V_NEED_V, V_NEED_ALL, V_MID, V_NEED_T, V_HITCH = 0, 1, 2, 3, 4, 5, 6, 7
V_TX0, V_TY0, V_TINV, V_TAN_G, V_TAN_S, V_FLAT, V_HAS_ST, V_SX, V_SY, V_R2 = (
    8,
    9,
    10,
    11,
    12,
    13,
    14,
    15,
    16,
    17,
)
V_STEP, V_RADIUS, V_TOWING = 18, 19, 20
V_SIZE = 21

# Reeds–Shepp word families (letters in their "L+" form) and whether the backward variant exists
_RS_LETTERS = np.array(
    [
        [1, 0, 1, 0, 0],  # LSL
        [1, 0, -1, 0, 0],  # LSR
        [1, -1, 1, 0, 0],  # LRL
        [1, -1, 1, -1, 0],  # LRLR (a)
        [1, -1, 1, -1, 0],  # LRLR (b)
        [1, -1, 0, 1, 0],  # LRSL
        [1, -1, 0, -1, 0],  # LRSR
        [1, -1, 0, 1, -1],  # LRSLR
    ],
    dtype=np.int64,
)
_RS_BACKWARD = np.array([0, 0, 1, 0, 0, 1, 1, 0], dtype=np.int64)
_DUBINS_LETTERS = np.array(
    [[1, 0, 1], [-1, 0, -1], [1, 0, -1], [-1, 0, 1], [-1, 1, -1], [1, -1, 1]], dtype=np.int64
)


@njit(cache=True)
def _mod_pi(x: float) -> float:  # pragma: no cover - compiled
    v = np.fmod(x, _TWO_PI)
    if v < -_PI:
        v += _TWO_PI
    elif v > _PI:
        v -= _TWO_PI
    return v


@njit(cache=True)
def _mod_2pi(x: float) -> float:  # pragma: no cover - compiled
    return x - _TWO_PI * math.floor(x / _TWO_PI)


@njit(cache=True)
def _word(
    f: int, x: float, y: float, phi: float, sp: float, cq: float, sol: FloatArray
) -> int:  # pragma: no cover - compiled
    # the base words of Reeds & Shepp (1990, section 8), as in curves.py; returns the count;
    # sp, cq: sin φ, cos φ (computed once per query)
    if f == 0:  # LSL
        u, t = (
            math.hypot(x - sp, y - 1.0 + cq),
            math.atan2(y - 1.0 + cq, x - sp),
        )
        if t >= -_ZERO:
            v = _mod_pi(phi - t)
            if v >= -_ZERO:
                sol[0], sol[1], sol[2] = t, u, v
                return 3
        return 0
    if f == 1:  # LSR
        xx, yy = x + sp, y - 1.0 - cq
        u1 = xx * xx + yy * yy
        if u1 < 4.0:
            return 0
        t1 = math.atan2(yy, xx)
        u = math.sqrt(u1 - 4.0)
        t = _mod_pi(t1 + math.atan2(2.0, u))
        v = _mod_pi(t - phi)
        if t >= -_ZERO and v >= -_ZERO:
            sol[0], sol[1], sol[2] = t, u, v
            return 3
        return 0
    if f == 2:  # LRL
        xx, yy = x - sp, y - 1.0 + cq
        u1, theta = math.hypot(xx, yy), math.atan2(yy, xx)
        if u1 > 4.0:
            return 0
        u = -2.0 * math.asin(0.25 * u1)
        t = _mod_pi(theta + 0.5 * u + _PI)
        v = _mod_pi(phi - t + u)
        if t >= -_ZERO and u <= _ZERO:
            sol[0], sol[1], sol[2] = t, u, v
            return 3
        return 0
    xi, eta = x + sp, y - 1.0 - cq
    if f == 3 or f == 4:  # LRLR
        if f == 3:
            rho = 0.25 * (2.0 + math.hypot(xi, eta))
            if rho > 1.0:
                return 0
            u = math.acos(rho)
            uu, vv = u, -u
        else:
            rho = (20.0 - xi * xi - eta * eta) / 16.0
            if not (0.0 <= rho <= 1.0):
                return 0
            u = -math.acos(rho)
            if u < -0.5 * _PI:
                return 0
            uu, vv = u, u
        # tau / omega
        delta = _mod_pi(uu - vv)
        a = math.sin(uu) - math.sin(delta)
        b = math.cos(uu) - math.cos(delta) - 1.0
        t1 = math.atan2(eta * a - xi * b, xi * a + eta * b)
        t2 = 2.0 * (math.cos(delta) - math.cos(vv) - math.cos(uu)) + 3.0
        tau = _mod_pi(t1 + _PI) if t2 < 0 else _mod_pi(t1)
        omega = _mod_pi(tau - uu + vv - phi)
        if f == 3:
            if tau >= -_ZERO and omega <= _ZERO:
                sol[0], sol[1], sol[2], sol[3] = tau, u, -u, omega
                return 4
            return 0
        if tau >= -_ZERO and omega >= -_ZERO:
            sol[0], sol[1], sol[2], sol[3] = tau, u, u, omega
            return 4
        return 0
    if f == 5:  # LRSL
        xx, yy = x - sp, y - 1.0 + cq
        rho, theta = math.hypot(xx, yy), math.atan2(yy, xx)
        if rho < 2.0:
            return 0
        r = math.sqrt(rho * rho - 4.0)
        u = 2.0 - r
        t = _mod_pi(theta + math.atan2(r, -2.0))
        v = _mod_pi(phi - 0.5 * _PI - t)
        if t >= -_ZERO and u <= _ZERO and v <= _ZERO:
            sol[0], sol[1], sol[2], sol[3] = t, -0.5 * _PI, u, v
            return 4
        return 0
    if f == 6:  # LRSR
        rho, theta = math.hypot(-eta, xi), math.atan2(xi, -eta)
        if rho < 2.0:
            return 0
        t, u = theta, 2.0 - rho
        v = _mod_pi(t + 0.5 * _PI - phi)
        if t >= -_ZERO and u <= _ZERO and v <= _ZERO:
            sol[0], sol[1], sol[2], sol[3] = t, -0.5 * _PI, u, v
            return 4
        return 0
    # LRSLR
    rho = math.hypot(xi, eta)
    if rho < 2.0:
        return 0
    u = 4.0 - math.sqrt(rho * rho - 4.0)
    if u > _ZERO:
        return 0
    t = _mod_pi(math.atan2((4.0 - u) * xi - 2.0 * eta, -2.0 * xi + (u - 4.0) * eta))
    v = _mod_pi(t - phi)
    if t >= -_ZERO and v >= -_ZERO:
        sol[0], sol[1], sol[2], sol[3], sol[4] = t, -0.5 * _PI, u, -0.5 * _PI, v
        return 5
    return 0


@njit(cache=True)
def _lands(kinds: IntArray, lens: FloatArray, n: int, x: float, y: float, phi: float) -> bool:
    # integrate a normalised word from the origin; True if it ends on (x, y, phi)
    px, py, th = 0.0, 0.0, 0.0
    length = 0.0
    for k in range(n):
        v = lens[k]
        length += abs(v)
        if kinds[k] == 1:
            px, py, th = (
                px + math.sin(th + v) - math.sin(th),
                py - math.cos(th + v) + math.cos(th),
                th + v,
            )
        elif kinds[k] == -1:
            px, py, th = (
                px - math.sin(th - v) + math.sin(th),
                py + math.cos(th - v) - math.cos(th),
                th - v,
            )
        else:
            px, py = px + v * math.cos(th), py + v * math.sin(th)
    err = abs(px - x) + abs(py - y) + abs(_mod_pi(th - phi))
    return err <= _END_TOL * (1.0 + length)


@njit(cache=True)
def shortest_word(
    ax: float,
    ay: float,
    ath: float,
    bx: float,
    by: float,
    bth: float,
    radius: float,
    towing: bool,
    kinds_out: IntArray,
    lens_out: FloatArray,
) -> int:  # pragma: no cover - compiled
    """Shortest Reeds–Shepp (Dubins if ``towing``) word a → b into the outputs (size ≥ 5), m."""
    dx, dy = bx - ax, by - ay
    c, s = math.cos(ath), math.sin(ath)
    x, y = (c * dx + s * dy) / radius, (-s * dx + c * dy) / radius
    phi = bth - ath
    best_len = math.inf
    best_n = 0
    sol = np.empty(5)
    kinds = np.empty(5, np.int64)
    lens = np.empty(5)
    best_k = np.zeros(5, np.int64)
    best_l = np.zeros(5)
    if not towing:
        sphi, cphi = math.sin(phi), math.cos(phi)
        xb = x * cphi + y * sphi
        yb = x * sphi - y * cphi
        for f in range(8):
            for backward in range(2):
                if backward == 1 and _RS_BACKWARD[f] == 0:
                    continue
                gx, gy = (xb, yb) if backward == 1 else (x, y)
                for flip in range(2):
                    for reflect in range(2):
                        axx = -gx if flip == 1 else gx
                        ayy = -gy if reflect == 1 else gy
                        aphi = -phi if flip != reflect else phi
                        sp = -sphi if flip != reflect else sphi
                        m = _word(f, axx, ayy, aphi, sp, cphi, sol)
                        if m == 0:
                            continue
                        length = 0.0
                        for q in range(m):
                            length += abs(sol[q])
                        if length >= best_len:
                            continue
                        for q in range(m):
                            src = m - 1 - q if backward == 1 else q
                            lens[q] = -sol[src] if flip == 1 else sol[src]
                            kk = _RS_LETTERS[f, src]
                            kinds[q] = -kk if reflect == 1 else kk
                        if not _lands(kinds, lens, m, x, y, phi):
                            continue
                        best_len, best_n = length, m
                        best_k[:m] = kinds[:m]
                        best_l[:m] = lens[:m]
    else:
        d = math.hypot(x, y)
        th = math.atan2(y, x)
        a = _mod_2pi(-th)
        b = _mod_2pi(phi - th)
        sa, sb, ca, cb = math.sin(a), math.sin(b), math.cos(a), math.cos(b)
        cab = math.cos(a - b)
        for w in range(6):
            ok = False
            if w == 0:
                p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb)
                if p2 >= 0:
                    tmp = math.atan2(cb - ca, d + sa - sb)
                    sol[0], sol[1], sol[2] = _mod_2pi(tmp - a), math.sqrt(p2), _mod_2pi(b - tmp)
                    ok = True
            elif w == 1:
                p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa)
                if p2 >= 0:
                    tmp = math.atan2(ca - cb, d - sa + sb)
                    sol[0], sol[1], sol[2] = _mod_2pi(a - tmp), math.sqrt(p2), _mod_2pi(tmp - b)
                    ok = True
            elif w == 2:
                p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb)
                if p2 >= 0:
                    p = math.sqrt(p2)
                    tmp = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
                    sol[0], sol[1], sol[2] = _mod_2pi(tmp - a), p, _mod_2pi(tmp - b)
                    ok = True
            elif w == 3:
                p2 = d * d - 2.0 + 2.0 * cab - 2.0 * d * (sa + sb)
                if p2 >= 0:
                    p = math.sqrt(p2)
                    tmp = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
                    sol[0], sol[1], sol[2] = _mod_2pi(a - tmp), p, _mod_2pi(b - tmp)
                    ok = True
            elif w == 4:
                cc = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0
                if abs(cc) <= 1.0:
                    p = _mod_2pi(_TWO_PI - math.acos(cc))
                    t = _mod_2pi(a - math.atan2(ca - cb, d - sa + sb) + 0.5 * p)
                    sol[0], sol[1], sol[2] = t, p, _mod_2pi(a - b - t + p)
                    ok = True
            else:
                cc = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0
                if abs(cc) <= 1.0:
                    p = _mod_2pi(_TWO_PI - math.acos(cc))
                    t = _mod_2pi(-a - math.atan2(ca - cb, d + sa - sb) + 0.5 * p)
                    sol[0], sol[1], sol[2] = t, p, _mod_2pi(b - a - t + p)
                    ok = True
            if not ok:
                continue
            length = sol[0] + sol[1] + sol[2]
            if length >= best_len:
                continue
            for q in range(3):
                kinds[q] = _DUBINS_LETTERS[w, q]
                lens[q] = sol[q]
            if not _lands(kinds, lens, 3, x, y, phi):
                continue
            best_len, best_n = length, 3
            best_k[:3] = kinds[:3]
            best_l[:3] = lens[:3]
    n = 0
    for q in range(best_n):
        if abs(best_l[q]) * radius > 1e-12:
            kinds_out[n] = best_k[q]
            lens_out[n] = best_l[q] * radius
            n += 1
    return n


@njit(cache=True)
def _grid(g: FloatArray, x0: float, y0: float, inv: float, x: float, y: float) -> float:
    # nearest cell, clamped to the grid
    ny, nx = g.shape
    j = min(max(int((x - x0) * inv + 0.5), 0), nx - 1)
    i = min(max(int((y - y0) * inv + 0.5), 0), ny - 1)
    return g[i, j]


@njit(cache=True)
def chain_cost(
    ax: float,
    ay: float,
    ath: float,
    kinds: IntArray,
    lens: FloatArray,
    n: int,
    cp: FloatArray,
    hazard: FloatArray,
    dzdx: FloatArray,
    dzdy: FloatArray,
    from_rest: bool,
) -> float:  # pragma: no cover - compiled
    """Objective of a segment chain from pose a, s: travel time + hazard + shifts + steering.

    Travel time integrates, on pieces ≤ ``cp[C_PIECE]`` m, the speed the vehicle may hold there:
    top speed (reverse speed backwards), the engine-power speed on the grade of the piece in the
    direction of travel, the lateral-acceleration speed of the arc (reduced on a side slope).
    Each change of curvature costs the steering time not covered while driving its ramp window
    ℓ; each cusp its standing time plus the braking and throttle-up time lost. ``from_rest``:
    the chain starts where the vehicle stands with its steering straight (the start of a leg),
    so setting the first curvature costs its steering time. Hazard: Σ cost_per_m × metres
    inside (midpoint rule on the same pieces).
    """
    radius = cp[C_RADIUS]
    vmax, vrev = cp[C_VMAX], cp[C_VREV]
    alat, stab = cp[C_ALAT], cp[C_STAB]
    krate = cp[C_KRATE]
    use_h = cp[C_HAZARD] > 0.5
    use_t = cp[C_TERRAIN] > 0.5
    piece = cp[C_PIECE]
    v_arc = min(vmax, math.sqrt(alat * radius))
    t = 0.0
    x0, y0, th0 = ax, ay, ath
    prev_k = 0.0
    prev_d = 0.0
    for q in range(n):
        length = lens[q]
        d = 1.0 if length >= 0 else -1.0
        k = kinds[q] / radius
        v_nom = vmax if d > 0 else vrev
        if k != 0.0:
            v_nom = min(v_nom, v_arc)
        # transition into this segment
        dk = abs(k - prev_k)
        if q == 0:
            if from_rest and dk > 1e-12:
                t += dk / krate
        elif d != prev_d:
            t += max(2.0 * cp[C_SHIFT], dk / krate) + cp[C_BRAKE]
            t += 0.5 * v_nom / cp[C_ATHR] + 0.5 * v_nom / cp[C_ADEC]
        elif dk > 1e-12:
            ell = math.sqrt(24.0 * cp[C_ALLOW] / dk)
            t += max(0.0, dk / krate - ell / v_nom)
        prev_k, prev_d = k, d
        # pieces of the segment
        alen = abs(length)
        m = max(1, math.ceil(alen / piece - 1e-9))
        h = alen / m
        c0, s0 = math.cos(th0), math.sin(th0)
        for p in range(m):
            if not (use_t or use_h):
                break
            u = length * (p + 0.5) / m
            if k == 0.0:
                xm, ym, thm = x0 + u * c0, y0 + u * s0, th0
            else:
                thm = th0 + u * k
                xm = x0 + (math.sin(thm) - s0) / k
                ym = y0 - (math.cos(thm) - c0) / k
            v = v_nom
            if use_t:
                gx = _grid(dzdx, cp[C_TX0], cp[C_TY0], cp[C_TINV], xm, ym)
                gy = _grid(dzdy, cp[C_TX0], cp[C_TY0], cp[C_TINV], xm, ym)
                cth, sth = math.cos(thm), math.sin(thm)
                climb = math.atan(gx * cth + gy * sth) * d
                resist = cp[C_MG] * (math.sin(climb) + cp[C_CRR] * math.cos(climb))
                if resist > 0.0:
                    v = min(v, cp[C_POWER] / resist)
                if k != 0.0:
                    side = math.atan(-gx * sth + gy * cth)
                    red = (stab * math.cos(side) - abs(math.sin(side))) / stab
                    red = min(max(red, 0.0), 1.0)
                    v = min(v, math.sqrt(alat * red * radius))
            t += h / max(v, 1e-3)
            if use_h:
                t += h * _grid(hazard, cp[C_HX0], cp[C_HY0], cp[C_HINV], xm, ym)
        if not (use_t or use_h):
            t += alen / v_nom
        if k == 0.0:
            x0, y0 = x0 + length * c0, y0 + length * s0
        else:
            th1 = th0 + length * k
            x0, y0 = x0 + (math.sin(th1) - s0) / k, y0 - (math.cos(th1) - c0) / k
            th0 = th1
    return t


@njit(cache=True)
def state_valid(
    x: float,
    y: float,
    yaw: float,
    vp: FloatArray,
    clear: FloatArray,
    dzdx: FloatArray,
    dzdy: FloatArray,
    circ: FloatArray,
    tdist: FloatArray,
    tneed: FloatArray,
    hitch: FloatArray,
) -> bool:  # pragma: no cover - compiled
    """Comms range, footprint circles vs the distance field, grade / side slope, trailer.

    The trailer is checked at every hitch angle of ``hitch`` (rad) it can take driving forward;
    ``tneed`` (m) is each trailer circle's required clearance, inflated for the angle sampling.
    """
    if vp[V_HAS_ST] > 0.5:
        ex, ey = x - vp[V_SX], y - vp[V_SY]
        if ex * ex + ey * ey > vp[V_R2]:
            return False
    ny, nx = clear.shape
    x0, y0, inv = vp[V_X0], vp[V_Y0], vp[V_INV]
    c, s = math.cos(yaw), math.sin(yaw)
    # one circle about the middle covering all the vehicle's circles: most states pass on it
    px, py = x + vp[V_MID] * c, y + vp[V_MID] * s
    j = int((px - x0) * inv + 0.5)
    i = int((py - y0) * inv + 0.5)
    if i < 0 or j < 0 or i >= ny or j >= nx:
        return False
    if clear[i, j] < vp[V_NEED_ALL]:
        for q in range(circ.shape[0]):
            px, py = x + circ[q] * c, y + circ[q] * s
            j = int((px - x0) * inv + 0.5)
            i = int((py - y0) * inv + 0.5)
            if i < 0 or j < 0 or i >= ny or j >= nx or clear[i, j] < vp[V_NEED_V]:
                return False
    if vp[V_FLAT] < 0.5:
        gx = _grid(dzdx, vp[V_TX0], vp[V_TY0], vp[V_TINV], x, y)
        gy = _grid(dzdy, vp[V_TX0], vp[V_TY0], vp[V_TINV], x, y)
        if abs(gx * c + gy * s) > vp[V_TAN_G] or abs(-gx * s + gy * c) > vp[V_TAN_S]:
            return False
    if vp[V_TOWING] > 0.5:
        hx, hy = x - vp[V_HITCH] * c, y - vp[V_HITCH] * s
        for a in range(hitch.shape[0]):
            ct, st = math.cos(yaw - hitch[a]), math.sin(yaw - hitch[a])
            for q in range(tdist.shape[0]):
                px, py = hx - tdist[q] * ct, hy - tdist[q] * st
                j = int((px - x0) * inv + 0.5)
                i = int((py - y0) * inv + 0.5)
                if i < 0 or j < 0 or i >= ny or j >= nx or clear[i, j] < tneed[q]:
                    return False
    return True


@njit(cache=True)
def chain_valid(
    ax: float,
    ay: float,
    ath: float,
    kinds: IntArray,
    lens: FloatArray,
    n: int,
    vp: FloatArray,
    clear: FloatArray,
    dzdx: FloatArray,
    dzdy: FloatArray,
    circ: FloatArray,
    tdist: FloatArray,
    tneed: FloatArray,
    hitch: FloatArray,
) -> bool:  # pragma: no cover - compiled
    """Check every state ≤ ``vp[V_STEP]`` m apart along a chain (its end included, start not)."""
    radius = vp[V_RADIUS]
    step = vp[V_STEP]
    x0, y0, th0 = ax, ay, ath
    for q in range(n):
        length = lens[q]
        k = kinds[q] / radius
        m = max(1, math.ceil(abs(length) / step))
        c0, s0 = math.cos(th0), math.sin(th0)
        x, y, th = x0, y0, th0
        for p in range(1, m + 1):
            u = length * p / m
            if k == 0.0:
                x, y, th = x0 + u * c0, y0 + u * s0, th0
            else:
                th = th0 + u * k
                x = x0 + (math.sin(th) - s0) / k
                y = y0 - (math.cos(th) - c0) / k
            if not state_valid(x, y, th, vp, clear, dzdx, dzdy, circ, tdist, tneed, hitch):
                return False
        x0, y0, th0 = x, y, th
    return True


@njit(cache=True)
def motion_cost(
    ax: float,
    ay: float,
    ath: float,
    bx: float,
    by: float,
    bth: float,
    towing: bool,
    from_rest: bool,
    cp: FloatArray,
    hazard: FloatArray,
    dzdx: FloatArray,
    dzdy: FloatArray,
) -> float:  # pragma: no cover - compiled
    """:func:`chain_cost` of the shortest word a → b."""
    kinds = np.empty(5, np.int64)
    lens = np.empty(5)
    n = shortest_word(ax, ay, ath, bx, by, bth, cp[C_RADIUS], towing, kinds, lens)
    return chain_cost(ax, ay, ath, kinds, lens, n, cp, hazard, dzdx, dzdy, from_rest)


@njit(cache=True)
def motion_valid(
    ax: float,
    ay: float,
    ath: float,
    bx: float,
    by: float,
    bth: float,
    vp: FloatArray,
    clear: FloatArray,
    dzdx: FloatArray,
    dzdy: FloatArray,
    circ: FloatArray,
    tdist: FloatArray,
    tneed: FloatArray,
    hitch: FloatArray,
) -> bool:  # pragma: no cover - compiled
    """:func:`chain_valid` of the shortest word a → b (Dubins when ``vp[V_TOWING]``)."""
    kinds = np.empty(5, np.int64)
    lens = np.empty(5)
    n = shortest_word(ax, ay, ath, bx, by, bth, vp[V_RADIUS], vp[V_TOWING] > 0.5, kinds, lens)
    return chain_valid(
        ax, ay, ath, kinds, lens, n, vp, clear, dzdx, dzdy, circ, tdist, tneed, hitch
    )


@njit(cache=True)
def waypoints_word(
    wps: FloatArray, radius: float, towing: bool, kinds: IntArray, lens: FloatArray
) -> int:  # pragma: no cover - compiled
    """Concatenated shortest words between consecutive waypoints (rows x_m, y_m, yaw_rad).

    ``kinds`` / ``lens`` need room for 5·(len(wps) − 1) entries; returns how many are used.
    """
    k5 = np.empty(5, np.int64)
    l5 = np.empty(5)
    n = 0
    for r in range(wps.shape[0] - 1):
        m = shortest_word(
            wps[r, 0],
            wps[r, 1],
            wps[r, 2],
            wps[r + 1, 0],
            wps[r + 1, 1],
            wps[r + 1, 2],
            radius,
            towing,
            k5,
            l5,
        )
        for q in range(m):
            kinds[n] = k5[q]
            lens[n] = l5[q]
            n += 1
    return n


@njit(cache=True)
def waypoints_cost(
    wps: FloatArray,
    towing: bool,
    cp: FloatArray,
    hazard: FloatArray,
    dzdx: FloatArray,
    dzdy: FloatArray,
) -> float:  # pragma: no cover - compiled
    """The exact objective of a whole leg through waypoints: :func:`chain_cost` of the
    concatenated words from rest, so the curvature steps and cusps at the waypoints count."""
    m = max(1, wps.shape[0] - 1)
    kinds = np.empty(5 * m, np.int64)
    lens = np.empty(5 * m)
    n = waypoints_word(wps, cp[C_RADIUS], towing, kinds, lens)
    return chain_cost(wps[0, 0], wps[0, 1], wps[0, 2], kinds, lens, n, cp, hazard, dzdx, dzdy, True)


@njit(cache=True)
def edge_cost(
    ax: float,
    ay: float,
    ath: float,
    bx: float,
    by: float,
    bth: float,
    towing: bool,
    from_start: bool,
    to_goal: bool,
    cp: FloatArray,
    hazard: FloatArray,
    dzdx: FloatArray,
    dzdy: FloatArray,
) -> float:  # pragma: no cover - compiled
    """RRT*'s edge cost: :func:`chain_cost` of the shortest word a → b, plus, at each end that
    is an interior waypoint, the full steering time from / to straight.

    The exact cost of a path only adds, at each interior waypoint, the steering time not covered
    while driving from the incoming curvature κ_in to the outgoing κ_out, at most
    |κ_out − κ_in|/κ̇_max ≤ (|κ_in| + |κ_out|)/κ̇_max, which the two edges charge here: the sum
    of edge costs along a tree path is an upper bound of its exact cost, equal to it where the
    path passes its waypoints with the steering straight. So the search prefers paths whose
    joints cost nothing, and its best cost bounds the exact cost of its best path.
    """
    kinds = np.empty(5, np.int64)
    lens = np.empty(5)
    n = shortest_word(ax, ay, ath, bx, by, bth, cp[C_RADIUS], towing, kinds, lens)
    c = chain_cost(ax, ay, ath, kinds, lens, n, cp, hazard, dzdx, dzdy, from_start)
    if n > 0:
        krate, radius = cp[C_KRATE], cp[C_RADIUS]
        if not from_start:
            c += abs(kinds[0]) / radius / krate
        if not to_goal:
            c += abs(kinds[n - 1]) / radius / krate
    return c
