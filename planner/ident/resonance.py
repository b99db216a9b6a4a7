"""The two-body resonance seen in the plant's frequency response, for the compliance's starts.

A compliant transmission's output-error cost is narrow in the spring's stiffness: on a held-out
EMPS-like closed loop (a 24 Hz resonance, ζ 0.07) the fit runs' gap grows twelvefold 7 % away
from the true frequency, so a start grid ×1.6 apart never lands in the valley. In closed loop
the ringing after a step (:func:`planner.ident.models.ringing_screen`) is the loop's pole, not
the spring's. What the loop does not change is the plant between the logged drive force and the
measured position: its frequency response, estimated from the logs (H1: the cross-spectrum of
force and position over the force's spectrum, Welch averages pooled over the runs), shows the
two-body structure directly. From the force to the motor body's position it has an
anti-resonance at √(k/J_load) and a resonance at √(k/J_r) (J_r = J_m·J_l/M), and the
accelerance falls from 1/M below them to 1/J_m above: frequency, damping ratio and motor share
of the mass, all three read from one curve.

:func:`resonance_screen` fits the two-body plant's exact sampled response (zero-order-hold
equivalent, so that the held force and the sampled position need no correction up to the band's
top) to the measured one, in log magnitude, weighted by the coherence. A grid of starts (log
frequency, motor share, damping ratio) is refined by least squares; the distinct minima are
returned best first. They are starts, not a decision: the candidate's output-error fit and the
selection runs decide whether the joint is compliant.

Direct estimation in closed loop is biased where the unlogged drive noise is a sizeable part of
the force's spectrum (the loop feeds it back); the coherence weight discounts those bins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares
from scipy.signal import csd, welch

__all__ = ["Resonance", "resonance_screen", "two_body_response"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

_MIN_COHERENCE = 0.3
"""Bins with a lower coherence (force → position) are left out (assumed: below it the noise is
most of the position's spectrum, the estimate's log magnitude spread is over 0.6)."""
_TOP = 0.4
"""The band's top, × the sample rate (assumed: below the Nyquist frequency with room for the
position's anti-alias-free part; the ZOH-exact model needs no sinc correction there)."""
_ALIASES = 16
_APART = math.log(1.35)
"""Two minima are distinct when their frequencies differ by more (assumed: the ringing screen's
spacing, below the compliance grid's ×1.6)."""


@dataclass(frozen=True)
class Resonance:
    """A two-body fit to the measured frequency response.

    Attributes:
        frequency_hz: the undamped two-body resonance √(k/J_r)/2π.
        damping_ratio: the spring damper's c/(2·J_r·ω).
        motor_fraction: the motor body's share of the mass, J_m/M.
        mass: the total mass M of the fit (joint-side units).
        cost: the weighted log-magnitude misfit (sum of squares).
        rigid_cost: the same misfit of a rigid body of the same mass.
    """

    frequency_hz: float
    damping_ratio: float
    motor_fraction: float
    mass: float
    cost: float
    rigid_cost: float


def two_body_response(
    freq_hz: FloatArray,
    dt_s: float,
    mass: float,
    motor_fraction: float,
    frequency_hz: float,
    damping_ratio: float,
    damping_motor: float,
    damping_load: float,
    *,
    sensor_on_motor: bool = True,
) -> ComplexArray:
    """Sampled response position/force of two bodies joined by a spring-damper, shape like
    ``freq_hz`` (Hz, each in (0, Nyquist)).

    The force is held over each sample (zero-order hold) and acts on the motor body; viscous
    damping to the ground ``damping_motor`` (with a voltage drive's back-EMF) and
    ``damping_load``; the position is the motor body's (or the load's). Joint-side SI.
    """
    jm = motor_fraction * mass
    jl = mass - jm
    jr = jm * jl / mass
    w = 2.0 * math.pi * frequency_hz
    k = jr * w * w
    c = 2.0 * damping_ratio * jr * w
    f = np.asarray(freq_hz, dtype=np.float64)
    fs = 1.0 / dt_s
    # the held force's response sampled: (1 − e^{−sT})/T · Σ_k H(s_k)/s_k over the aliases
    # s_k = j2π(f + k·fs) (the sum falls as 1/k³; 16 aliases each side leave < 0.3 %)
    ks = np.arange(-_ALIASES, _ALIASES + 1, dtype=np.float64)
    s = 2j * np.pi * (f[:, None] + ks[None, :] * fs)
    num = (jl * s * s + (c + damping_load) * s + k) if sensor_on_motor else (c * s + k)
    den = (jm * s * s + (damping_motor + c) * s + k) * (jl * s * s + (damping_load + c) * s + k) - (
        c * s + k
    ) ** 2
    total = np.sum(num / (den * s), axis=1)
    hold = (1.0 - np.exp(-2j * np.pi * f * dt_s)) * fs
    return np.asarray(hold * total, dtype=np.complex128)


def _measured_response(
    runs: list[tuple[FloatArray, FloatArray]], dt_s: float, segment_s: float
) -> tuple[FloatArray, ComplexArray, FloatArray] | None:
    """(frequency Hz, position/force, coherence), spectra pooled over the runs long enough for
    one segment; None when none is."""
    n_seg = round(segment_s / dt_s)
    s_qf: ComplexArray | None = None
    s_ff = s_qq = np.zeros(0)
    freq = np.zeros(0)
    for q, f in runs:
        if q.size < n_seg or float(np.ptp(f)) <= 0.0:
            continue
        freq, p_qf = csd(f, q, fs=1.0 / dt_s, nperseg=n_seg, detrend="linear")
        _, p_ff = welch(f, fs=1.0 / dt_s, nperseg=n_seg, detrend="linear")
        _, p_qq = welch(q, fs=1.0 / dt_s, nperseg=n_seg, detrend="linear")
        if s_qf is None:
            s_qf, s_ff, s_qq = p_qf, p_ff, p_qq
        else:
            s_qf, s_ff, s_qq = s_qf + p_qf, s_ff + p_ff, s_qq + p_qq
    if s_qf is None:
        return None
    ok = (s_ff > 0.0) & (s_qq > 0.0)
    h = np.where(ok, s_qf / np.where(ok, s_ff, 1.0), 0.0)
    coh = np.where(ok, np.abs(s_qf) ** 2 / np.where(ok, s_ff * s_qq, 1.0), 0.0)
    return freq, h.astype(np.complex128), coh


def resonance_screen(
    runs: list[tuple[FloatArray, FloatArray]],
    dt_s: float,
    mass: float,
    damping: float,
    low_hz: float,
    *,
    damping_motor: float = 0.0,
    sensor_on_motor: bool = True,
    keep: int = 2,
) -> tuple[Resonance, ...]:
    """Two-body fits to the frequency response from the drive force to the measured position.

    Args:
        runs: (position, drive force) per run, shape (n,) each, joint-side SI, sampled at dt_s.
        dt_s: sample period, s.
        mass: the rigid fit's mass (the level of the response below the resonance; refitted).
        damping: viscous friction at the joint (split evenly between the bodies: its share does
            not move the resonance much).
        low_hz: the band's bottom, Hz (the loop's or the mechanics' own frequency: below it
            friction's stick and slip, not the transmission, shapes the response).
        damping_motor: damping on the motor body only (a voltage drive's back-EMF).
        sensor_on_motor: the encoder reads the motor body (else the load).
        keep: the most fits returned (distinct frequencies, best first).

    Returns:
        Fits best first; empty when no run holds a segment or the band is empty.
    """
    fs = 1.0 / dt_s
    lo = max(low_hz, 0.0)
    if not math.isfinite(lo) or lo <= 0.0 or mass <= 0.0:
        return ()
    longest = max((q.size for q, _ in runs), default=0) * dt_s
    # segments long enough for a few bins below the band's bottom (assumed: 8 periods), at most
    # the longest run (pooled Welch averages of the runs keep the spread down)
    segment = min(max(8.0 / lo, 0.5), longest)
    if segment <= 0.0:
        return ()
    measured = _measured_response(runs, dt_s, segment)
    if measured is None:
        return ()
    freq, h, coh = measured
    top = _TOP * fs
    band = (freq >= lo) & (freq <= top) & (coh > _MIN_COHERENCE) & (np.abs(h) > 0.0)
    if int(band.sum()) < 8:
        return ()
    f_b, h_b, c_b = freq[band], h[band], np.minimum(coh[band], 0.99)
    # the log magnitude's spread falls as the coherence rises: weight ≈ 1/sd
    weight = np.sqrt(c_b / (1.0 - c_b))
    log_h = np.log(np.abs(h_b))
    bv = max(damping, 0.0)

    def misfit(x: FloatArray) -> FloatArray:
        m = mass * math.exp(float(x[0]))
        g = two_body_response(
            f_b,
            dt_s,
            m,
            float(x[1]),
            math.exp(float(x[2])),
            math.exp(float(x[3])),
            damping_motor + 0.5 * bv,
            0.5 * bv,
            sensor_on_motor=sensor_on_motor,
        )
        return np.asarray(weight * (np.log(np.maximum(np.abs(g), 1e-300)) - log_h))

    # the rigid body (a stiff spring far above the band) of the same mass: the reference misfit
    stiff = 2.0 * fs
    r_rigid = misfit(np.array([0.0, 0.5, math.log(stiff), math.log(1.0)]))
    rigid_cost = float(r_rigid @ r_rigid)
    lower = np.array([math.log(0.5), 0.02, math.log(lo), math.log(0.005)])
    upper = np.array([math.log(2.0), 0.95, math.log(top), math.log(3.0)])
    grid = []
    # starts: resonances across the band ×~1.1 apart (the misfit's valley in frequency is a
    # few bins wide), three motor shares and damping ratios (assumed: the spans of real drives)
    n_f = max(2, math.ceil(math.log(top / lo) / math.log(1.1)))
    for f0 in np.exp(np.linspace(math.log(lo), math.log(top), n_f)):
        for frac in (0.1, 0.3, 0.6):
            for zeta in (0.03, 0.1, 0.3):
                x0 = np.array([0.0, frac, math.log(float(f0)), math.log(zeta)])
                r = misfit(x0)
                grid.append((float(r @ r), x0))
    grid.sort(key=lambda t: t[0])
    fits: list[tuple[float, FloatArray]] = []
    for _, x0 in grid[: 4 * keep]:
        sol = least_squares(misfit, np.clip(x0, lower, upper), bounds=(lower, upper))
        fits.append((2.0 * float(sol.cost), np.asarray(sol.x, dtype=np.float64)))
    fits.sort(key=lambda t: t[0])
    out: list[Resonance] = []
    for cost, x in fits:
        f_r = math.exp(float(x[2]))
        if any(abs(math.log(f_r / o.frequency_hz)) <= _APART for o in out):
            continue
        out.append(
            Resonance(
                frequency_hz=f_r,
                damping_ratio=math.exp(float(x[3])),
                motor_fraction=float(x[1]),
                mass=mass * math.exp(float(x[0])),
                cost=cost,
                rigid_cost=rigid_cost,
            )
        )
        if len(out) == keep:
            break
    return tuple(out)
