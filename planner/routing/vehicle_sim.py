"""Forward simulation of a route: kinematic bicycle (+ trailer), slow steering, a path tracker.

Model (rear-axle reference, local frame): ẋ = v·cos θ, ẏ = v·sin θ, θ̇ = v·tan δ / L_wb, the
steering angle δ moving toward the tracker's command at most 2·δ_max / T_lock (T_lock = the
steering actuator's full stroke, ≈ 24 s). Trailer (hitch a behind the rear axle, hitch to axle
L_t): θ̇_t = v/L_t·(sin φ − a·κ·cos φ), φ = θ − θ_t, κ = tan δ / L_wb. Speed follows the planned
profile **in time**: the speed command is the planned speed at the planned time plus a
feedback on the arc length the vehicle is behind its schedule (2 s time constant), capped by the
planned speed just ahead of the vehicle, so it never drives a steering-limited stretch faster
than planned (an earlier version crept at a fixed minimum speed where the profile was slower,
and the steering could not keep up on short curvy legs); a creep of 10 cm/s finishes a run
that is late at its planned arrival. At each stop the steering turns toward the next run's curvature
for the standing time. A run whose vehicle strays more than ``diverge_m`` from the path, or
that takes 10 × its planned time (+ 60 s), is stopped there and the trace says so
(``diverged_at_s``): a tracker that lost the path is reported, not driven on. The tracker feeds
forward the ramped curvature the speed profile was made for and feeds back the lateral and
heading errors (κ = κ_ff − e/D² − 2·sin(e_θ)/D, critically damped over D = 5 m + 2 s·v; in
reverse the same law acts on the rear axle driving backwards).

The footprint check is independent of the planner's: exact rectangles (shapely) of the vehicle
and the trailer at every simulated state against the obstacles and the boundary. The tracker's
loop and the cross-track distance (to the run's planned polyline) are compiled (numba): in
Python they were most of a leg's verification time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from numba import njit
from numpy.typing import NDArray
from shapely.ops import unary_union

from planner.routing.ompl_planner import Footprint
from planner.routing.site import Site

__all__ = ["SimTrace", "footprint_polygons", "min_clearance_m", "simulate_route"]


@dataclass(frozen=True)
class SimTrace:
    """Simulated states, each array shape (N,), SI, local frame.

    Attributes:
        t_s, x_m, y_m, yaw_rad, steer_rad, v_m_per_s (signed: < 0 in reverse),
        hitch_rad (θ − θ_trailer; zeros when not towing), cross_track_m (distance of the rear
        axle from the planned path of its run).
        diverged_at_s: time at which the tracker lost the path and the simulation stopped
            (None if it drove every run to its end); ``diverged_why`` says how.
    """

    t_s: NDArray[np.float64]
    x_m: NDArray[np.float64]
    y_m: NDArray[np.float64]
    yaw_rad: NDArray[np.float64]
    steer_rad: NDArray[np.float64]
    v_m_per_s: NDArray[np.float64]
    hitch_rad: NDArray[np.float64]
    cross_track_m: NDArray[np.float64]
    diverged_at_s: float | None = None
    diverged_why: str = ""

    @property
    def trailer_yaw_rad(self) -> NDArray[np.float64]:
        """Trailer heading, rad."""
        return self.yaw_rad - self.hitch_rad


def footprint_polygons(
    fp: Footprint,
    x_m: NDArray[np.float64],
    y_m: NDArray[np.float64],
    yaw_rad: NDArray[np.float64],
    trailer_yaw_rad: NDArray[np.float64] | None = None,
) -> NDArray[np.object_]:
    """Vehicle (and trailer, if its yaw is given) rectangles at poses: shapely, (N,) or (2N,)."""

    def rects(
        cx: NDArray[np.float64],
        cy: NDArray[np.float64],
        th: NDArray[np.float64],
        back: float,
        front: float,
        half: float,
    ) -> NDArray[np.object_]:
        c, s = np.cos(th), np.sin(th)
        corners = []
        for lx, ly in ((-back, -half), (front, -half), (front, half), (-back, half)):
            corners.append(np.stack([cx + c * lx - s * ly, cy + s * lx + c * ly], axis=-1))
        ring = np.stack(corners, axis=1)  # (N, 4, 2)
        return np.asarray(shapely.polygons(ring))

    out = rects(x_m, y_m, yaw_rad, fp.rear_m, fp.front_m, fp.half_width_m)
    if trailer_yaw_rad is not None:
        hx, hy = x_m - fp.hitch_m * np.cos(yaw_rad), y_m - fp.hitch_m * np.sin(yaw_rad)
        ax = hx - fp.trailer_length_m * np.cos(trailer_yaw_rad)
        ay = hy - fp.trailer_length_m * np.sin(trailer_yaw_rad)
        tr = rects(
            ax, ay, trailer_yaw_rad, fp.trailer_rear_m, fp.trailer_front_m, fp.trailer_half_width_m
        )
        out = np.concatenate([out, tr])
    return out


def min_clearance_m(site: Site, polygons: NDArray[np.object_]) -> tuple[float, int]:
    """Smallest clearance of the polygons from obstacles and the boundary (< 0: overlap), m.

    Returns:
        (clearance_m, index of the polygon where it occurs).
    """
    if len(polygons) == 0:
        return math.inf, -1
    outside = site.boundary.exterior
    d_b = np.asarray(shapely.distance(outside, polygons), float)
    inside = np.asarray(shapely.within(polygons, site.boundary), bool)
    d_b = np.where(inside, d_b, -d_b)
    d = d_b
    if site.obstacles:
        obst = unary_union([z.polygon for z in site.obstacles])
        shapely.prepare(obst)
        d_o = np.asarray(shapely.distance(obst, polygons), float)
        hit = np.asarray(shapely.intersects(obst, polygons), bool)
        d_o = np.where(hit, -np.maximum(d_o, 1e-9), d_o)
        d = np.minimum(d_b, d_o)
    k = int(np.argmin(d))
    return float(d[k]), k


def _ramped_reference(
    x0: float,
    y0: float,
    yaw0: float,
    s: NDArray[np.float64],
    kappa: NDArray[np.float64],
    d: float,
    end_xy: tuple[float, float],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    # the path the ramped curvature draws (what the steering can follow), its small end offset
    # from the planned run spread linearly along the run so it ends where the run ends
    ds = np.diff(s)
    k_mid = 0.5 * (kappa[1:] + kappa[:-1])
    th = yaw0 + np.concatenate([[0.0], np.cumsum(d * k_mid * ds)])
    th_mid = 0.5 * (th[1:] + th[:-1])
    x = x0 + np.concatenate([[0.0], np.cumsum(d * np.cos(th_mid) * ds)])
    y = y0 + np.concatenate([[0.0], np.cumsum(d * np.sin(th_mid) * ds)])
    if len(s) > 1 and s[-1] > 0:
        f = s / s[-1]
        x = x + f * (end_xy[0] - x[-1])
        y = y + f * (end_xy[1] - y[-1])
    return x, y, th


def simulate_route(
    x_ref: NDArray[np.float64],
    y_ref: NDArray[np.float64],
    yaw_ref: NDArray[np.float64],
    kappa_ref: NDArray[np.float64],
    dir_ref: NDArray[np.float64],
    s_ref: NDArray[np.float64],
    v_ref: NDArray[np.float64],
    kappa_ff: NDArray[np.float64],
    stops: tuple[int, ...],
    dwell_s: tuple[float, ...],
    wheelbase_m: float,
    max_steer_rad: float,
    steer_lock_to_lock_s: float,
    fp: Footprint,
    dt_s: float = 0.05,
    creep_m_per_s: float = 0.1,
    gain_m: float = 5.0,
    t_ref: NDArray[np.float64] | None = None,
    diverge_m: float = 3.0,
) -> SimTrace:
    """Drive the planned path (arrays of shape (N,), SI, local frame) at the planned speeds.

    ``stops`` are the sample indices where the vehicle stands (start, cusps, end) and
    ``dwell_s`` the standing times there; ``t_ref`` (N,) is the planned time at each sample, s
    (the speed profile's; derived from ``v_ref`` when None).
    """
    rate = 2.0 * max_steer_rad / steer_lock_to_lock_s
    x, y, th = float(x_ref[0]), float(y_ref[0]), float(yaw_ref[0])
    th_t = th
    delta = 0.0
    t = 0.0
    rec: list[tuple[float, ...]] = []

    def record(v: float) -> None:
        rec.append((t, x, y, th, delta, v, th - th_t))

    def steer_toward(target: float, duration: float) -> None:
        nonlocal delta
        step = rate * duration
        delta += max(-step, min(step, target - delta))

    if t_ref is None:
        ds_r = np.diff(s_ref)
        vm_r = v_ref[1:] + v_ref[:-1]
        dt_r = np.where(vm_r > 1e-9, 2.0 * ds_r / np.maximum(vm_r, 1e-9), 0.0)
        t_ref = np.concatenate([[0.0], np.cumsum(dt_r)])
        for i_stop, w in zip(stops, dwell_s, strict=True):
            t_ref[i_stop:] += w
    record(0.0)
    # (first record, rows) of each run's driving states, with the run's planned polyline
    runs: list[tuple[int, int, int, int]] = []  # (first, rows, i0, i1)
    diverged_at: float | None = None
    diverged_why = ""
    for k in range(len(stops) - 1):
        if diverged_at is not None:
            break
        i0, i1 = stops[k], stops[k + 1]
        d = 1.0 if dir_ref[min(i0 + 1, i1)] >= 0 else -1.0
        # standing: steering turns toward the run's first curvature during the dwell
        k_first = float(kappa_ff[i0]) if k == 0 else float(kappa_ff[min(i0 + 1, i1)])
        wait = dwell_s[k]
        while wait > 1e-9:
            h = min(dt_s, wait)
            steer_toward(math.atan(wheelbase_m * k_first), h)
            t += h
            wait -= h
            record(0.0)
        ss, vs = s_ref[i0 : i1 + 1] - s_ref[i0], v_ref[i0 : i1 + 1]
        kff = kappa_ff[i0 : i1 + 1].copy()
        if len(kff) > 1:
            kff[0] = kff[1]  # at a cusp the stop sample carries the arriving run's curvature
        xs, ys, ths = _ramped_reference(
            float(x_ref[i0]),
            float(y_ref[i0]),
            float(yaw_ref[i0]),
            ss,
            kff,
            d,
            (float(x_ref[i1]), float(y_ref[i1])),
        )
        # planned times of the run, from when it starts moving to its arrival (without the dwell)
        tr = t_ref[i0 : i1 + 1] - t_ref[i0]
        tr[-1] = max(tr[-2] if len(tr) > 1 else 0.0, tr[-1] - dwell_s[k + 1])
        t_arrive = float(tr[-1])
        max_steps = int((10.0 * t_arrive + 60.0) / dt_s)
        out = np.empty((max_steps + 2, 7))
        state = np.array([t, x, y, th, th_t, delta])
        m, status, off = _track_run(
            xs, ys, ths, ss, vs, tr, kff, d, float(yaw_ref[i1]), t_arrive, max_steps, state,
            out, dt_s, creep_m_per_s, gain_m, wheelbase_m, max_steer_rad, rate,
            fp.trailer_length_m, fp.hitch_m, diverge_m,
        )  # fmt: skip
        t, x, y, th, th_t, delta = (float(v) for v in state)
        first = len(rec)
        rec.extend(tuple(row) for row in out[:m].tolist())
        runs.append((first, m, i0, i1))
        if status != 0:
            diverged_at = t
            diverged_why = (
                f"{off:.2f} m off the path"
                if status == 1
                else f"not at the end of the run after {(m + 1) * dt_s:.0f} s"
            )
    # final standing time (brake)
    t += dwell_s[-1]
    record(0.0)
    arr = np.asarray(rec)
    # cross-track: distance of each driving state from its own run's planned path (vectorised)
    cross = np.zeros(len(rec))
    driving = np.zeros(len(rec), bool)
    for first, m, i0, i1 in runs:
        driving[first : first + m] = True
        if i1 > i0:  # exact distance to the run's polyline (as shapely's, compiled)
            cross[first : first + m] = _polyline_distance(
                arr[first : first + m, 1],
                arr[first : first + m, 2],
                np.ascontiguousarray(x_ref[i0 : i1 + 1], float),
                np.ascontiguousarray(y_ref[i0 : i1 + 1], float),
            )
    # standing states keep the error of the state before them
    for i in np.nonzero(~driving)[0]:
        if i > 0:
            cross[i] = cross[i - 1]
    return SimTrace(
        t_s=arr[:, 0],
        x_m=arr[:, 1],
        y_m=arr[:, 2],
        yaw_rad=arr[:, 3],
        steer_rad=arr[:, 4],
        v_m_per_s=arr[:, 5],
        hitch_rad=np.asarray([math.remainder(h, 2 * math.pi) for h in arr[:, 6]]),
        cross_track_m=cross,
        diverged_at_s=diverged_at,
        diverged_why=diverged_why,
    )


@njit(cache=True)
def _remainder(x: float, y: float) -> float:  # pragma: no cover - compiled
    """IEEE remainder, as CPython's ``math.remainder`` computes it (numba has none)."""
    absx, absy = abs(x), abs(y)
    m = np.fmod(absx, absy)
    c = absy - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:
        r = m - 2.0 * np.fmod(0.5 * (absx - m), absy)
    return math.copysign(1.0, x) * r


@njit(cache=True)
def _track_run(
    xs: NDArray[np.float64],
    ys: NDArray[np.float64],
    ths: NDArray[np.float64],
    ss: NDArray[np.float64],
    vs: NDArray[np.float64],
    tr: NDArray[np.float64],
    kff: NDArray[np.float64],
    d: float,
    yaw_end: float,
    t_arrive: float,
    max_steps: int,
    state: NDArray[np.float64],
    out: NDArray[np.float64],
    dt_s: float,
    creep_m_per_s: float,
    gain_m: float,
    wheelbase_m: float,
    max_steer_rad: float,
    rate: float,
    trailer_length_m: float,
    hitch_m: float,
    diverge_m: float,
) -> tuple[int, int, float]:  # pragma: no cover - compiled
    """Drive one run (stop to stop) of :func:`simulate_route` (the reference ``xs, ys, ths``
    (M,), m | rad, ramped; arc length ``ss``, planned speed ``vs`` and time ``tr`` (M,)).

    ``state`` (t_s, x_m, y_m, yaw_rad, trailer_yaw_rad, steer_rad) is updated in place; each
    step's record (t, x, y, yaw, steer, signed speed, hitch) goes to a row of ``out``.
    Returns (rows written, status: 0 arrived / 1 off the path / 2 too long, the distance off
    the path at the stop, m)."""
    t, x, y, th, th_t, delta = state[0], state[1], state[2], state[3], state[4], state[5]
    n = len(xs)
    j = 0
    guard = 0
    tau = 0.0
    rows = 0
    status = 0
    off = 0.0
    step = rate * dt_s
    ce, se = math.cos(yaw_end), math.sin(yaw_end)
    while True:
        guard += 1
        # nearest reference sample, searching forward from the last one
        hi = min(n, j + 80)
        best = math.inf
        jbest = j
        for q in range(j, hi):
            dq = (xs[q] - x) ** 2 + (ys[q] - y) ** 2
            if dq < best:
                best, jbest = dq, q
        j = jbest
        # arc length of the vehicle's projection on the reference near sample j
        s_here = ss[j] + d * ((x - xs[j]) * math.cos(ths[j]) + (y - ys[j]) * math.sin(ths[j]))
        s_here = min(max(s_here, 0.0), ss[n - 1])
        ex, ey = x - xs[n - 1], y - ys[n - 1]
        along_end = ex * ce + ey * se
        if j >= n - 3 and d * along_end >= 0.0:
            break
        if guard > max_steps or best > diverge_m * diverge_m:
            status = 1 if best > diverge_m * diverge_m else 2
            off = math.sqrt(best)
            break
        # speed: the schedule (planned speed at the planned time + arc-length feedback),
        # capped by the planned speed just ahead; a late run creeps to its end
        s_des = np.interp(tau, tr, ss)
        v = np.interp(tau, tr, vs) + (s_des - s_here) / 2.0
        v = min(v, max(np.interp(s_here, ss, vs), np.interp(s_here + 0.3, ss, vs)))
        if tau >= t_arrive:
            v = max(v, creep_m_per_s)
        v = max(v, 0.0)
        # feedforward of the ramped curvature + error feedback (critically damped over
        # gain_m); in reverse the same law acts on the rear axle driving backwards
        xr, yr, thr = xs[j], ys[j], ths[j]
        e_lat = -(x - xr) * math.sin(thr) + (y - yr) * math.cos(thr)
        e_head = _remainder(th - thr, 2.0 * math.pi)
        k_ff = kff[min(j + 1, n - 1)]
        gain = gain_m + 2.0 * v  # slower correction at speed: the steering is slow
        if d > 0:
            kappa_cmd = k_ff - e_lat / gain**2 - 2.0 * math.sin(e_head) / gain
        else:
            kappa_cmd = k_ff - e_lat / gain**2 + 2.0 * math.sin(e_head) / gain
        target = max(-max_steer_rad, min(max_steer_rad, math.atan(wheelbase_m * kappa_cmd)))
        delta += max(-step, min(step, target - delta))
        vs_signed = d * v
        kappa = math.tan(delta) / wheelbase_m
        phi = th - th_t
        th_t += (
            dt_s * vs_signed / trailer_length_m * (math.sin(phi) - hitch_m * kappa * math.cos(phi))
        )
        x += dt_s * vs_signed * math.cos(th)
        y += dt_s * vs_signed * math.sin(th)
        th += dt_s * vs_signed * kappa
        t += dt_s
        tau += dt_s
        out[rows, 0] = t
        out[rows, 1] = x
        out[rows, 2] = y
        out[rows, 3] = th
        out[rows, 4] = delta
        out[rows, 5] = vs_signed
        out[rows, 6] = th - th_t
        rows += 1
    state[0], state[1], state[2], state[3], state[4], state[5] = t, x, y, th, th_t, delta
    return rows, status, off


@njit(cache=True)
def _polyline_distance(
    px: NDArray[np.float64],
    py: NDArray[np.float64],
    lx: NDArray[np.float64],
    ly: NDArray[np.float64],
) -> NDArray[np.float64]:  # pragma: no cover - compiled
    """Distance of each point (px, py) (P,) to the polyline (lx, ly) (V ≥ 2,), m: the least
    over its segments of the distance to the segment (the projection clamped to its ends)."""
    out = np.empty(len(px))
    for k in range(len(px)):
        x, y = px[k], py[k]
        best = math.inf
        for q in range(len(lx) - 1):
            ax, ay = lx[q], ly[q]
            dx, dy = lx[q + 1] - ax, ly[q + 1] - ay
            den = dx * dx + dy * dy
            u = 0.0 if den <= 0.0 else ((x - ax) * dx + (y - ay) * dy) / den
            u = min(max(u, 0.0), 1.0)
            ex, ey = x - (ax + u * dx), y - (ay + u * dy)
            d2 = ex * ex + ey * ey
            if d2 < best:
                best = d2
        out[k] = math.sqrt(best)
    return out
