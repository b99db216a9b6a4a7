"""Speed along a path from the vehicle's real limits (guide vehicle, seed 3.2, 4.3, table D.1).

Models (SI):

- **Engine power against grade and payload.** At steady speed on a grade α the wheels deliver
  η·P = m·g·(sin α + C_rr·cos α)·v, so ``v_power = η·P / (m·g·(sin α + C_rr·cos α))``; the
  hydrostatic transmission's top speed caps it: ``v = min(v_max, v_power)``. Calibration
  (:func:`calibrate_drivetrain`): v_max is the 15 mph of the level field test (with 700 lb the
  power-limited speed is far above it, so the level run measured the transmission's top speed);
  η follows from the 6 mph climb of 22° with 500 lb at the assumed C_rr of unpaved ground.
  Fitting both η and C_rr to the two runs instead, as if both were power-limited, needs
  C_rr ≈ 0.17 (soft sand) and η ≈ 0.81 (above a belt + hydrostatic drive) — rejected.
- **Lateral acceleration / tipping.** ``v ≤ sqrt(a_lat / |κ|)``; on a side slope φ the allowed
  a_lat shrinks with the static stability margin: a_lat·(S·cos φ − |sin φ|)/S, S = track/(2·h_cg).
- **Steering actuator rate.** Lock to lock (κ from −1/R to +1/R) takes stroke/speed ≈ 24 s, so
  κ̇_max = 2/(R·T). A curvature step Δκ of the planned path is driven as a ramp over a window
  ``ℓ = sqrt(24·e/Δκ)`` (e: the tracking allowance; a linear ramp across a step offsets the path
  by Δκ·ℓ²/24) with ``v ≤ κ̇_max·ℓ/Δκ`` in it, which is v·|dκ/ds| ≤ κ̇_max for the ramp.
- **Throttle and brake actuators.** The throttle opens over its full stroke in T_thr ≈ 5.7 s;
  power growing linearly in time from rest gives a constant acceleration
  ``a_thr = sqrt(η·P/(m·T_thr))`` (½mv² = ηP·t²/(2T)), used as the acceleration ceiling, with
  the power limit ηP/(m·v) above it and the grade's resistance subtracted. The brake strokes in
  T_brk ≈ 0.29 s; braking uses ``max_decel`` and every stop holds T_brk before the next action.
- **Shifts at cusps.** F→N→R is two shifts (2 × ``shift_time_s``); the steering may turn while
  the vehicle stands, so a cusp stands for max(2·shift, |Δκ|/κ̇_max) + T_brk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.machines.schema import VehicleModel

__all__ = [
    "G",
    "SpeedLimits",
    "SpeedProfile",
    "calibrate_drivetrain",
    "ramped_curvature",
    "speed_limits",
    "speed_profile",
    "steady_speed_m_per_s",
]

G = 9.80665


@dataclass(frozen=True)
class SpeedLimits:
    """The vehicle's speed-relevant numbers, SI, for one load case.

    Attributes:
        mass_kg: vehicle + payload (+ trailer when towing), kg.
        wheel_power_W: η·P at the wheels, W.
        rolling_resistance: C_rr.
        v_max_m_per_s, v_reverse_m_per_s: top speeds forward and in reverse, m/s.
        a_lat_m_per_s2: lateral acceleration limit on level ground, m/s².
        stability: S = track/(2·h_cg).
        a_throttle_m_per_s2: acceleration ceiling from the throttle ramp, m/s².
        a_decel_m_per_s2: braking deceleration, m/s².
        kappa_rate_per_m_s: κ̇_max, 1/(m·s).
        brake_s, shift_s: brake stroke time and one shift (F–N or N–R), s.
        radius_m: minimum turning radius, m.
        tracking_allowance_m: e of the steering window, m.
    """

    mass_kg: float
    wheel_power_W: float
    rolling_resistance: float
    v_max_m_per_s: float
    v_reverse_m_per_s: float
    a_lat_m_per_s2: float
    stability: float
    a_throttle_m_per_s2: float
    a_decel_m_per_s2: float
    kappa_rate_per_m_s: float
    brake_s: float
    shift_s: float
    radius_m: float
    tracking_allowance_m: float

    def steady(self, grade_rad: float | NDArray[np.float64]) -> NDArray[np.float64]:
        """Steady top speed on a grade (uphill > 0 in the direction of travel), m/s."""
        g = np.asarray(grade_rad, float)
        resist = self.mass_kg * G * (np.sin(g) + self.rolling_resistance * np.cos(g))
        with np.errstate(divide="ignore"):
            v_power = np.where(resist > 0, self.wheel_power_W / np.maximum(resist, 1e-9), np.inf)
        return np.minimum(self.v_max_m_per_s, v_power)

    def lateral_cap(
        self, kappa_per_m: NDArray[np.float64], side_rad: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Speed allowed by lateral acceleration / tipping on a side slope, m/s."""
        s = self.stability
        a = self.a_lat_m_per_s2 * np.clip(
            (s * np.cos(side_rad) - np.abs(np.sin(side_rad))) / s, 0.0, 1.0
        )
        k = np.abs(kappa_per_m)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(k > 1e-12, np.sqrt(a / np.maximum(k, 1e-12)), np.inf)

    def steer_window_m(self, dkappa: float) -> float:
        """Length ℓ over which a curvature step is ramped, m."""
        return math.sqrt(24.0 * self.tracking_allowance_m / max(abs(dkappa), 1e-12))

    def steer_speed_m_per_s(self, dkappa: float) -> float:
        """Speed in the ramp window of a curvature step: κ̇_max·ℓ/Δκ, m/s."""
        return self.kappa_rate_per_m_s * self.steer_window_m(dkappa) / max(abs(dkappa), 1e-12)

    def steer_time_s(self, dkappa: float) -> float:
        """Time for the steering to change curvature by Δκ, s."""
        return abs(dkappa) / self.kappa_rate_per_m_s

    def cusp_time_s(self, dkappa: float) -> float:
        """Standing time at a change of direction (two shifts, steering meanwhile, brake), s."""
        return max(2.0 * self.shift_s, self.steer_time_s(dkappa)) + self.brake_s


def _base_mass(vehicle: VehicleModel, payload_kg: float, towing: bool) -> float:
    return vehicle.mass.curb_kg.v + payload_kg + (vehicle.trailer.mass_kg.v if towing else 0.0)


def steady_speed_m_per_s(
    vehicle: VehicleModel, grade_rad: float, payload_kg: float, towing: bool = False
) -> float:
    """Steady top speed on a uniform grade with a payload (the field-test quantity), m/s."""
    lim = speed_limits(vehicle, payload_kg, towing)
    return float(lim.steady(grade_rad))


def calibrate_drivetrain(vehicle: VehicleModel) -> float:
    """Drivetrain efficiency η that makes the observed climb (22°, 500 lb, 6 mph) exact.

    Uses the first ``observed`` field-test point on a grade, the model's assumed C_rr and
    engine power. Raises ValueError if the model has no such point.
    """
    for pt in vehicle.field_test:
        if pt.kind == "observed" and pt.grade_rad.v > 0:
            m = vehicle.mass.curb_kg.v + pt.payload_kg.v
            g = pt.grade_rad.v
            crr = vehicle.engine.rolling_resistance.v
            return (
                m
                * G
                * (math.sin(g) + crr * math.cos(g))
                * pt.speed_m_per_s.v
                / (vehicle.engine.power_W.v)
            )
    raise ValueError("the vehicle model has no observed field-test point on a grade")


def speed_limits(
    vehicle: VehicleModel,
    payload_kg: float,
    towing: bool = False,
    tracking_allowance_m: float = 0.25,
) -> SpeedLimits:
    """Collect the speed-relevant numbers of ``vehicle`` for one load case (SI)."""
    m = _base_mass(vehicle, payload_kg, towing)
    eta_p = vehicle.engine.drivetrain_efficiency.v * vehicle.engine.power_W.v
    steer = vehicle.actuators["steering"]
    radius = vehicle.steering.min_turn_radius_m.v
    thr = vehicle.actuators["throttle"].full_stroke_s
    geo = vehicle.geometry
    return SpeedLimits(
        mass_kg=m,
        wheel_power_W=eta_p,
        rolling_resistance=vehicle.engine.rolling_resistance.v,
        v_max_m_per_s=vehicle.limits.max_speed_m_per_s.v,
        v_reverse_m_per_s=vehicle.limits.max_reverse_speed_m_per_s.v,
        a_lat_m_per_s2=vehicle.limits.max_lateral_accel_m_per_s2.v,
        stability=geo.track_m.v / (2.0 * geo.cg_height_m.v),
        a_throttle_m_per_s2=math.sqrt(eta_p / (m * thr)),
        a_decel_m_per_s2=vehicle.limits.max_decel_m_per_s2.v,
        # dκ/dt = δ̇·sec²δ / L_wb is slowest at δ = 0: use that, so the steering always keeps up
        kappa_rate_per_m_s=(2.0 * vehicle.steering.max_steer_rad.v / steer.full_stroke_s)
        / geo.wheelbase_m.v,
        brake_s=vehicle.actuators["brake"].full_stroke_s,
        shift_s=vehicle.shift_time_s.v,
        radius_m=radius,
        tracking_allowance_m=tracking_allowance_m,
    )


@dataclass(frozen=True)
class SpeedProfile:
    """Speed and time along a sampled path.

    Attributes:
        s_m: driven length at each sample, shape (N,), m (non-decreasing).
        v_m_per_s: speed (≥ 0, magnitude) at each sample, shape (N,).
        t_s: time at each sample, shape (N,), s; includes the standing times at stops.
        v_cap_m_per_s: the speed limit before acceleration limits, shape (N,).
        binding: which limit sets ``v_cap`` at each sample ("top_speed", "power", "reverse",
            "lateral", "steering", "stop"), length N.
        stops: indices of the samples where the vehicle stands (start, cusps, end).
        dwell_s: standing time at each stop, same length as ``stops``, s.
    """

    s_m: NDArray[np.float64]
    v_m_per_s: NDArray[np.float64]
    t_s: NDArray[np.float64]
    v_cap_m_per_s: NDArray[np.float64]
    binding: tuple[str, ...]
    stops: tuple[int, ...]
    dwell_s: tuple[float, ...]

    @property
    def duration_s(self) -> float:
        """Total time, s."""
        return float(self.t_s[-1])


def ramped_curvature(
    lim: SpeedLimits,
    s_m: NDArray[np.float64],
    kappa_per_m: NDArray[np.float64],
    direction: NDArray[np.float64],
) -> NDArray[np.float64]:
    """The curvature the steering follows: each step of the planned curvature ramped linearly
    over a window centred on it, ``steer_window_m`` long, shortened (still centred, so the
    heading change is kept) where a stop is nearer; steps at stops stay steps (the steering
    turns while the vehicle stands).

    Arrays of shape (N,) as in :func:`speed_profile`; returns 1/m at each sample.
    """
    n = len(s_m)
    out = kappa_per_m.astype(float).copy()
    cusps = [i for i in range(1, n - 1) if direction[i + 1] != direction[i]]
    bounds = [0, *cusps, n - 1]
    for r in range(len(bounds) - 1):
        lo_i, hi_i = bounds[r], bounds[r + 1]
        s0, s1 = s_m[lo_i], s_m[hi_i]
        for i in range(lo_i + 1, hi_i):
            dk = kappa_per_m[i + 1] - kappa_per_m[i]
            if abs(dk) < 1e-9:
                continue
            half = min(0.5 * lim.steer_window_m(dk), s_m[i] - s0, s1 - s_m[i])
            if half <= 1e-9:
                continue
            sl = slice(lo_i, hi_i + 1)
            ss = s_m[sl]
            frac = np.clip((ss - (s_m[i] - half)) / (2.0 * half), 0.0, 1.0)
            idx = np.arange(lo_i, hi_i + 1)
            after = idx > i  # samples that already carry the new curvature
            out[sl] = out[sl] + dk * frac - np.where(after, dk, 0.0)
    return out


def speed_profile(
    lim: SpeedLimits,
    s_m: NDArray[np.float64],
    kappa_per_m: NDArray[np.float64],
    direction: NDArray[np.float64],
    grade_rad: NDArray[np.float64],
    side_rad: NDArray[np.float64],
) -> SpeedProfile:
    """Time-optimal speed along a sampled path under the limits of :class:`SpeedLimits`.

    Args:
        s_m: driven length at samples, shape (N,), m.
        kappa_per_m: steering curvature arriving at each sample, shape (N,), 1/m (left > 0).
        direction: +1 forward / −1 reverse of the motion arriving at each sample, shape (N,).
        grade_rad: grade along the vehicle's heading (nose up > 0), shape (N,), rad.
        side_rad: side slope, shape (N,), rad.

    Returns:
        the profile; standing at the start, at every cusp and at the end.
    """
    n = len(s_m)
    # the slope that resists motion: nose-up grade when driving forward, nose-down in reverse
    climb = grade_rad * direction
    steady = lim.steady(climb)
    v_cap = steady.copy()
    binding = np.where(steady < lim.v_max_m_per_s - 1e-9, "power", "top_speed").astype(object)
    rev = direction < 0
    over = rev & (v_cap > lim.v_reverse_m_per_s)
    v_cap[over] = lim.v_reverse_m_per_s
    binding[over] = "reverse"
    lat = lim.lateral_cap(kappa_per_m, side_rad)
    low = lat < v_cap
    v_cap[low] = lat[low]
    binding[low] = "lateral"
    # stops: start, cusps (direction changes), end
    cusp_idx = [i for i in range(1, n - 1) if direction[i + 1] != direction[i]]
    stops = [0, *cusp_idx, n - 1]
    is_stop = np.zeros(n, bool)
    is_stop[stops] = True
    # steering actuator: v·|dκ/ds| ≤ κ̇_max on the ramped curvature the steering follows
    k_ramp = ramped_curvature(lim, s_m, kappa_per_m, direction)
    ds_all = np.diff(s_m)
    slope = np.abs(np.diff(k_ramp)) / np.maximum(ds_all, 1e-12)
    cusp_at = [i for i in range(1, n - 1) if direction[i + 1] != direction[i]]
    slope[cusp_at] = 0.0  # the step at a cusp is steered while standing
    with np.errstate(divide="ignore"):
        v_steer = np.where(slope > 1e-12, lim.kappa_rate_per_m_s / np.maximum(slope, 1e-12), np.inf)
    cap = np.minimum(np.concatenate([v_steer, [np.inf]]), np.concatenate([[np.inf], v_steer]))
    tighter = cap < v_cap
    v_cap[tighter] = cap[tighter]
    binding[tighter] = "steering"
    v_cap[is_stop] = 0.0
    binding[is_stop] = "stop"
    # forward pass: throttle ramp / power / grade; backward pass: brake
    v = v_cap.copy()
    for i in range(n - 1):
        ds = s_m[i + 1] - s_m[i]
        if ds <= 0:
            v[i + 1] = min(v[i + 1], v[i])
            continue
        g = climb[i]
        resist = G * (math.sin(g) + lim.rolling_resistance * math.cos(g))
        vi = v[i]
        a_pow = lim.wheel_power_W / (lim.mass_kg * vi) if vi > 1e-6 else math.inf
        a = min(lim.a_throttle_m_per_s2, a_pow) - resist
        a = max(a, 0.05)  # the caps already keep v below what power sustains on this grade
        v[i + 1] = min(v[i + 1], math.sqrt(vi * vi + 2.0 * a * ds))
    for i in range(n - 1, 0, -1):
        ds = s_m[i] - s_m[i - 1]
        v[i - 1] = min(v[i - 1], math.sqrt(v[i] * v[i] + 2.0 * lim.a_decel_m_per_s2 * ds))
    # time: trapezoid in s, plus standing times
    dwell = []
    for k, i in enumerate(stops):
        if k == 0:
            nxt = k_ramp[0] if n > 1 else 0.0
            dwell.append(lim.steer_time_s(nxt))  # steering set from straight before moving off
        elif k == len(stops) - 1:
            dwell.append(lim.brake_s)
        else:
            dwell.append(lim.cusp_time_s(k_ramp[i + 1] - k_ramp[i]))
    t = np.zeros(n)
    stop_dwell = dict(zip(stops, dwell, strict=True))
    t[0] = stop_dwell[0]
    for i in range(n - 1):
        ds = s_m[i + 1] - s_m[i]
        vm = v[i] + v[i + 1]
        dt = 2.0 * ds / vm if vm > 1e-9 else 0.0
        t[i + 1] = t[i] + dt + stop_dwell.get(i + 1, 0.0)
    return SpeedProfile(
        s_m=np.asarray(s_m, float),
        v_m_per_s=v,
        t_s=t,
        v_cap_m_per_s=v_cap,
        binding=tuple(str(b) for b in binding),
        stops=tuple(stops),
        dwell_s=tuple(float(d) for d in dwell),
    )
