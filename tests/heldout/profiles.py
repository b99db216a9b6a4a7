"""Run profiles: open-loop commands and closed-loop references, sampled at the log's period.

Every function returns an array of shape (n,) of the command (V) or reference (sensor units),
one value per sample, held over the sample period.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "chirp",
    "pulses",
    "ramp",
    "random_steps",
    "sine",
    "staircase",
    "step",
    "trapezoid_moves",
    "triangle",
]

FloatArray = NDArray[np.float64]


def _t(n: int, ts: float) -> FloatArray:
    return ts * np.arange(n)


def step(n: int, ts: float, level: float, t_on: float, t_off: float) -> FloatArray:
    """``level`` from ``t_on`` to ``t_off`` (s), zero elsewhere."""
    t = _t(n, ts)
    return np.where((t >= t_on) & (t < t_off), level, 0.0)


def staircase(n: int, ts: float, levels: list[float], hold_s: float, t0: float = 0.1) -> FloatArray:
    """Zero until ``t0``, then each level for ``hold_s``, then zero (a multi-level step)."""
    t = _t(n, ts)
    u = np.zeros(n)
    for k, lv in enumerate(levels):
        u[(t >= t0 + k * hold_s) & (t < t0 + (k + 1) * hold_s)] = lv
    return u


def triangle(n: int, ts: float, amplitude: float, period_s: float) -> FloatArray:
    """A triangle wave starting at 0 and rising, amplitude ``amplitude``."""
    t = _t(n, ts)
    ph = (t / period_s + 0.25) % 1.0
    return amplitude * (4.0 * np.abs(ph - 0.5) - 1.0) * -1.0


def chirp(
    n: int, ts: float, amplitude: float, f0: float, f1: float, bias: float = 0.0
) -> FloatArray:
    """Linear chirp from ``f0`` to ``f1`` Hz over the run, around ``bias``."""
    t = _t(n, ts)
    dur = t[-1] if t[-1] > 0 else 1.0
    phase = 2 * math.pi * (f0 * t + 0.5 * (f1 - f0) / dur * t**2)
    return bias + amplitude * np.sin(phase)


def random_steps(
    n: int, ts: float, rng: np.random.Generator, amplitude: float, hold_s: tuple[float, float]
) -> FloatArray:
    """Levels uniform in ±``amplitude``, each held a uniform time in ``hold_s``."""
    u = np.zeros(n)
    k = 0
    while k < n:
        m = max(1, round(rng.uniform(*hold_s) / ts))
        u[k : k + m] = rng.uniform(-amplitude, amplitude)
        k += m
    return u


def trapezoid_moves(
    n: int, ts: float, distance: float, speed: float, accel: float, dwell_s: float
) -> FloatArray:
    """Back-and-forth moves 0 → ``distance`` → 0 … with a trapezoidal speed profile."""
    t_acc = speed / accel
    d_acc = 0.5 * accel * t_acc**2
    if 2 * d_acc > abs(distance):  # triangular profile
        t_acc = math.sqrt(abs(distance) / accel)
        speed = accel * t_acc
        d_acc = 0.5 * abs(distance)
    t_cruise = (abs(distance) - 2 * d_acc) / speed
    t_move = 2 * t_acc + t_cruise

    def one(tau: FloatArray) -> FloatArray:
        s = np.where(
            tau < t_acc,
            0.5 * accel * tau**2,
            np.where(
                tau < t_acc + t_cruise,
                d_acc + speed * (tau - t_acc),
                abs(distance) - 0.5 * accel * np.clip(t_move - tau, 0, None) ** 2,
            ),
        )
        return np.clip(s, 0.0, abs(distance)) * math.copysign(1.0, distance)

    t = _t(n, ts)
    cycle = 2 * (t_move + dwell_s)
    tc = (t - dwell_s) % cycle
    out = np.empty(n)
    first = tc < t_move + dwell_s
    out[first] = one(np.clip(tc[first], 0.0, t_move))
    back = ~first
    out[back] = distance - one(np.clip(tc[back] - (t_move + dwell_s), 0.0, t_move))
    out[t < dwell_s] = 0.0
    return out


def sine(n: int, ts: float, amplitude: float, freq_hz: float) -> FloatArray:
    """``amplitude·(1 − cos 2πft)``: starts at rest."""
    t = _t(n, ts)
    return amplitude * (1.0 - np.cos(2 * math.pi * freq_hz * t))


def ramp(n: int, ts: float, speed: float, t0: float = 0.2) -> FloatArray:
    """Zero until ``t0``, then a constant speed."""
    t = _t(n, ts)
    return np.clip(t - t0, 0.0, None) * speed


def pulses(
    n: int, ts: float, rng: np.random.Generator, amplitude: float, width_s: float, every_s: float
) -> FloatArray:
    """Rectangular pulses of random sign, ``width_s`` long, about every ``every_s``."""
    u = np.zeros(n)
    w = max(1, round(width_s / ts))
    k = round(rng.uniform(0.2, 1.0) * every_s / ts)
    while k + w < n:
        u[k : k + w] = amplitude * rng.choice([-1.0, 1.0])
        k += round(rng.uniform(0.6, 1.4) * every_s / ts)
    return u
