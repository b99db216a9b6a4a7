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
and the trailer at every simulated state against the obstacles and the boundary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import LineString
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
    run_of: list[tuple[int, LineString | None]] = []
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
        seg = (
            LineString(np.column_stack([x_ref[i0 : i1 + 1], y_ref[i0 : i1 + 1]]))
            if i1 > i0
            else None
        )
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
        j = 0
        n = len(xs)
        guard = 0
        tau = 0.0
        max_steps = int((10.0 * t_arrive + 60.0) / dt_s)
        while True:
            guard += 1
            # nearest reference sample, searching forward from the last one
            lo, hi = j, min(n, j + 80)
            dd = (xs[lo:hi] - x) ** 2 + (ys[lo:hi] - y) ** 2
            jj = int(np.argmin(dd))
            j = lo + jj
            # arc length of the vehicle's projection on the reference near sample j
            s_here = float(ss[j]) + d * (
                (x - float(xs[j])) * math.cos(float(ths[j]))
                + (y - float(ys[j])) * math.sin(float(ths[j]))
            )
            s_here = min(max(s_here, 0.0), float(ss[-1]))
            ex, ey = x - float(xs[-1]), y - float(ys[-1])
            along_end = ex * math.cos(yaw_ref[i1]) + ey * math.sin(yaw_ref[i1])
            if j >= n - 3 and d * along_end >= 0.0:
                break
            if guard > max_steps or dd[jj] > diverge_m * diverge_m:
                diverged_at = t
                diverged_why = (
                    f"{math.sqrt(float(dd[jj])):.2f} m off the path"
                    if dd[jj] > diverge_m * diverge_m
                    else f"not at the end of the run after {guard * dt_s:.0f} s"
                )
                break
            # speed: the schedule (planned speed at the planned time + arc-length feedback),
            # capped by the planned speed just ahead; a late run creeps to its end
            s_des = float(np.interp(tau, tr, ss))
            v = float(np.interp(tau, tr, vs)) + (s_des - s_here) / 2.0
            v = min(
                v, max(float(np.interp(s_here, ss, vs)), float(np.interp(s_here + 0.3, ss, vs)))
            )
            if tau >= t_arrive:
                v = max(v, creep_m_per_s)
            v = max(v, 0.0)
            # feedforward of the ramped curvature + error feedback (critically damped over
            # gain_m); in reverse the same law acts on the rear axle driving backwards
            xr, yr, thr = float(xs[j]), float(ys[j]), float(ths[j])
            e_lat = -(x - xr) * math.sin(thr) + (y - yr) * math.cos(thr)
            e_head = math.remainder(th - thr, 2.0 * math.pi)
            k_ff = float(kff[min(j + 1, n - 1)])
            gain = gain_m + 2.0 * v  # slower correction at speed: the steering is slow
            if d > 0:
                kappa_cmd = k_ff - e_lat / gain**2 - 2.0 * math.sin(e_head) / gain
            else:
                kappa_cmd = k_ff - e_lat / gain**2 + 2.0 * math.sin(e_head) / gain
            steer_toward(
                max(-max_steer_rad, min(max_steer_rad, math.atan(wheelbase_m * kappa_cmd))), dt_s
            )
            vs_signed = d * v
            kappa = math.tan(delta) / wheelbase_m
            phi = th - th_t
            th_t += (
                dt_s
                * vs_signed
                / fp.trailer_length_m
                * (math.sin(phi) - fp.hitch_m * kappa * math.cos(phi))
            )
            x += dt_s * vs_signed * math.cos(th)
            y += dt_s * vs_signed * math.sin(th)
            th += dt_s * vs_signed * kappa
            t += dt_s
            tau += dt_s
            record(vs_signed)
            run_of.append((len(rec) - 1, seg))
    # final standing time (brake)
    t += dwell_s[-1]
    record(0.0)
    arr = np.asarray(rec)
    # cross-track: distance of each driving state from its own run's planned path (vectorised)
    cross = np.zeros(len(rec))
    by_run: dict[int, tuple[LineString, list[int]]] = {}
    for idx, line in run_of:
        if line is not None:
            by_run.setdefault(id(line), (line, []))[1].append(idx)
    for line, idxs in by_run.values():
        ii = np.asarray(idxs)
        cross[ii] = shapely.distance(line, shapely.points(arr[ii, 1], arr[ii, 2]))
    # standing states keep the error of the state before them
    driving = np.zeros(len(rec), bool)
    driving[[i for i, _ in run_of]] = True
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
