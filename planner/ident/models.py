"""Joint models of described logs: the nominal structure, the candidate effects, model files.

The nominal structure is the IDM with asymmetric friction and a break-away level (joint-side SI,
:class:`planner.ident.plant.PlantParams`). Each candidate effect is a physical term the nominal
model lacks, with a normalised parameter vector z (O(1), bounded), its map to SI and a few
starting points built from scales of the data (:class:`Scales`) — not from any simulator's
defaults. The candidates are the effects real drives show (issue 12): an input offset and a gain
error of the drive, Stribeck friction, friction growing faster than linearly with speed, drive
saturation, backlash between two inertias with the friction on the load, and a compliant
transmission; for revolute joints also a load periodic in the joint angle (a tilted base).

:func:`read_model_file` reads a joint model from YAML (for ``planner discrepancy
--score-model``): the ``load_side`` names of ``planner identify --json`` (``mass_kg``,
``coulomb_pos_N``, …) or the generic ones (``mass``, ``coulomb_pos``, …).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from numpy.typing import NDArray

from planner.errors import DatasetError
from planner.ident.idim import IdimColumn, IdimResult, StribeckColumn
from planner.ident.plant import PlantParams

__all__ = [
    "EFFECTS",
    "Effect",
    "MeasuredStart",
    "Scales",
    "model_document",
    "read_model_file",
    "ringing_screen",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Scales:
    """Scales of the data that set the effects' units and starting points (joint-side SI).

    Attributes:
        force: typical friction force (mean Coulomb level of the IDIM fit, floored).
        viscous: typical viscous coefficient.
        mass: fitted mass.
        speed: median speed while moving.
        force_peak: largest logged drive force.
        quantum: one encoder count.
        travel: range of the measured position.
        f_dyn_hz: the loop's or the mechanics' natural frequency.
        sample_hz: sampling rate.
        motor_fraction: motor-side share of the mass when known (rotor inertia given), else None.
        revolute: a revolute joint (the joint-angle load applies).
        motor_mass: the motor side's inertia at the joint (n²·J_rotor) when the description
            gives the rotor: then the two-body effects fit a factor on it (0.5–1.5), not a
            share of a total mass that a rigid fit of a two-body joint gets wrong.
        back_emf: the drive has a known back-EMF damping (a voltage drive): only then is a gain
            error of the drive distinguishable from a scaled mass and friction.
        motor_rev: one motor revolution in joint units (2π/n: rad or m).
        ripple: (cycles per motor revolution, a, b) of the force residual's best periods against
            position (a·sin + b·cos, force units), best first, from the inverse-dynamics screen.
        applied_peak: the largest force the measured motion shows the drive delivering (the
            IDIM model's M·q̈ + friction, a high quantile over the fit runs), or None: a drive
            that clips below its command shows it as a ceiling there.
        mass_start: the mass the scales were made with (``mass`` is the model's own while it is
            fitted), or None.
        back_emf_damping: the drive's back-EMF damping at the joint (n²·Km·Kb/Ra, 0 for a force
            drive): it acts on the motor body, so it shapes the two-body resonance.
        ringing: (frequency Hz, damping ratio) of the oscillations seen in the measured position
            after the input's steps (:func:`ringing_screen`), strongest first: the observed
            pole pair of a compliant joint, from which the compliance starts solve for the
            spring and damper.
        resonance: (frequency Hz, damping ratio, motor share, total mass) of two-body fits to
            the measured frequency response from the drive force to the position
            (:func:`planner.ident.resonance.resonance_screen`), best first: in closed loop,
            where the ringing after a step is the loop's pole, the compliance starts there.
    """

    force: float
    viscous: float
    mass: float
    speed: float
    force_peak: float
    quantum: float
    travel: float
    f_dyn_hz: float
    sample_hz: float
    motor_fraction: float | None
    revolute: bool
    motor_mass: float | None = None
    back_emf: bool = False
    motor_rev: float = 2.0 * math.pi
    ripple: tuple[tuple[float, float, float], ...] = ()
    applied_peak: float | None = None
    mass_start: float | None = None
    back_emf_damping: float = 0.0
    ringing: tuple[tuple[float, float], ...] = ()
    resonance: tuple[tuple[float, float, float, float], ...] = ()


@dataclass(frozen=True)
class MeasuredStart:
    """A start of an effect measured from the data.

    Attributes:
        z: the effect's normalised parameters.
        mass: the total mass the measurement shows, or None (the nominal's): a rigid fit of a
            two-body joint gets the mass wrong (on a held-out EMPS-like closed loop 102 kg
            against 90), and the compliance's cost is narrow in the spring, which that mass
            scales.
    """

    z: FloatArray
    mass: float | None = None


IdimTerms = Callable[
    ["Scales"], list[tuple[tuple[IdimColumn, ...], Callable[[IdimResult, "Scales"], FloatArray]]]
]


@dataclass(frozen=True)
class Effect:
    """One candidate effect.

    Attributes:
        name: effect name (a key of ``PlantParams.effects``).
        lower, upper: bounds of z.
        to_si: z, scales → the effect's SI parameters.
        starts: scales → starting points of z.
        meaning: one line on the physics.
        applies: scales → whether the effect can apply to this joint.
        idim_terms: for an effect linear in (some of) its parameters, scales → a list of
            (extra IDIM columns, map of the IDIM fit with them → z): the inverse model with the
            effect's own columns fits the nominal part and the effect together on measured
            states, a start close to the optimum where the nominal fit has bent its terms to
            mimic the effect (a steep viscous slope for a quadratic one).
        scale_index: the index in z of the effect's scale (a log: a resonance, a gap) when its
            cost has several valleys along it: the fitter then refits a start at another scale
            beside the best one.
        measured_starts: scales → starts measured from the data (the compliance's, solved from
            the ringing after the input's steps or fitted to the frequency response); the best
            of them is always refitted beside the best starts of the grid.
    """

    name: str
    lower: Callable[[Scales], tuple[float, ...]]
    upper: Callable[[Scales], tuple[float, ...]]
    to_si: Callable[[FloatArray, Scales], dict[str, float]]
    starts: Callable[[Scales], list[FloatArray]]
    meaning: str
    applies: Callable[[Scales], bool] = lambda s: True
    idim_terms: IdimTerms | None = None
    scale_index: int | None = None
    measured_starts: Callable[[Scales], list[MeasuredStart]] | None = None

    def n_params(self, s: Scales) -> int:
        """Parameters the effect adds."""
        return len(self.lower(s))


def _fraction_bounds(s: Scales) -> tuple[float, float]:
    if s.motor_mass is not None:
        return 0.5, 1.5  # a factor on the known motor-side inertia
    return 0.02, 0.95


def _frac_starts(s: Scales) -> list[float]:
    if s.motor_mass is not None:
        return [1.0]
    return [0.1, 0.4]


def _fraction(z: float, s: Scales) -> float:
    """The motor side's share of the mass (``s.mass`` is the model's current mass here)."""
    if s.motor_mass is not None:
        return float(np.clip(z * s.motor_mass / s.mass, 0.005, 0.95))
    return z


def _compliance_si(z: FloatArray, s: Scales) -> dict[str, float]:
    w = 2.0 * math.pi * math.exp(float(z[0]))
    zeta = math.exp(float(z[1]))
    frac = _fraction(float(z[2]), s)
    jr = frac * (1.0 - frac) * s.mass
    return {
        "stiffness": jr * w * w,
        "damping": 2.0 * zeta * jr * w,
        "motor_fraction": frac,
        "frequency_hz": w / (2.0 * math.pi),
        "damping_ratio": zeta,
        "load_friction_share": float(z[3]),
    }


def _compliance_starts(s: Scales) -> list[FloatArray]:
    top = 0.3 * s.sample_hz
    # resonances from 1.5 Hz up, about ×1.6 apart, and at multiples of the loop's (or the
    # mechanics') own frequency: the cost is narrow around the true one
    freqs = [f for f in (s.f_dyn_hz * k for k in (1.5, 3.0, 6.0)) if f < top]
    freqs += [f for f in (1.5 * 1.6**k for k in range(12)) if f < top]
    return [
        np.array([math.log(f), math.log(zeta), fr, share])
        for f in sorted(set(freqs))
        for zeta in (0.04, 0.2)
        for fr in _frac_starts(s)
        for share in (0.0, 0.9)
    ]


def _spring_of_pole(
    f_hz: float, zeta: float, jm: float, jl: float, bm: float, bl: float
) -> tuple[float, float] | None:
    """The spring k and damper c joining two bodies (inertias jm, jl; viscous damping to the
    ground bm on the motor, with the back-EMF, and bl on the load) whose oscillating pole pair
    is s = ω(−ζ ± i√(1−ζ²)), ω = 2π·f_hz; None when no k > 0 gives it.

    The two-body characteristic polynomial, without its free-motion root s = 0, is
    jm·jl·s³ + (jm·bl + jl·bm + c·(jm+jl))·s² + (k·(jm+jl) + bm·bl + c·(bm+bl))·s + k·(bm+bl),
    linear in (c, k): one complex root gives two real equations. A motor held by a strong
    back-EMF makes the observed pole the load swinging on the spring, far from the undamped
    two-body resonance √(k/j_r) that the compliance's parameters name.
    """
    w = 2.0 * math.pi * f_hz
    z = min(max(zeta, 0.0), 0.99)
    sp = complex(-z * w, w * math.sqrt(1.0 - z * z))
    j = jm + jl
    b = bm + bl
    a_c = j * sp * sp + b * sp
    a_k = j * sp + b
    rhs = -(jm * jl * sp**3 + (jm * bl + jl * bm) * sp * sp + bm * bl * sp)
    mat = np.array([[a_c.real, a_k.real], [a_c.imag, a_k.imag]])
    if abs(np.linalg.det(mat)) < 1e-300:
        return None
    c, k = np.linalg.solve(mat, np.array([rhs.real, rhs.imag]))
    if not (math.isfinite(k) and k > 0.0):
        return None
    return float(k), float(max(c, 0.0))


def _compliance_ringing_starts(s: Scales) -> list[FloatArray]:
    """Compliance starts solved from the observed ringing (:data:`Scales.ringing`): for each
    motor share and friction share, the spring and damper whose two-body pole is the one seen."""
    out = []
    lo = math.log(0.003)
    fv = max(s.viscous - s.back_emf_damping, 0.0)
    for f_obs, zeta_obs in s.ringing:
        for fr in _frac_starts(s):
            frac = _fraction(fr, s)
            jm, jl = frac * s.mass, (1.0 - frac) * s.mass
            jr = jm * jl / s.mass
            # the Coulomb shares do not move the linear pole (only the viscous ones, little):
            # the backlash's grid of shares
            for share in (0.1, 0.5, 0.9):
                found = _spring_of_pole(
                    f_obs, zeta_obs, jm, jl, s.back_emf_damping + (1.0 - share) * fv, share * fv
                )
                if found is None:
                    continue
                k, c = found
                w = math.sqrt(k / jr)
                zeta = max(c / (2.0 * jr * w), math.exp(lo))
                out.append(np.array([math.log(w / (2.0 * math.pi)), math.log(zeta), fr, share]))
    return out


def _compliance_measured_starts(s: Scales) -> list[MeasuredStart]:
    """The compliance's starts from the ringing (open loop) and from the frequency response."""
    ring = [MeasuredStart(z) for z in _compliance_ringing_starts(s)]
    return ring + _compliance_resonance_starts(s)


def _compliance_resonance_starts(s: Scales) -> list[MeasuredStart]:
    """Compliance starts at the two-body fits to the measured frequency response
    (:data:`Scales.resonance`): their frequency, damping ratio and motor share are the
    compliance's own parameters; the friction's split is not seen there (the backlash's grid
    of shares)."""
    lo, hi = _fraction_bounds(s)
    out = []
    for f_hz, zeta, frac, mass in s.resonance:
        # a factor on the known motor-side inertia, or the share itself
        fr = frac * mass / s.motor_mass if s.motor_mass is not None else frac
        fr = min(max(fr, lo), hi)
        for share in (0.1, 0.5, 0.9):
            z = np.array([math.log(f_hz), math.log(max(zeta, 0.003)), fr, share])
            out.append(MeasuredStart(z, mass))
    return out


def ringing_screen(
    runs: list[tuple[FloatArray, FloatArray]],
    dt_s: float,
    rigid_time_constant_s: float,
) -> tuple[tuple[float, float], ...]:
    """Oscillations in the measured position after the input's steps (open loop).

    After a step of the drive input a rigid joint's position is smooth: a ramp and the first-
    order settling of its speed (``rigid_time_constant_s`` = M/damping) and the slow trends a
    quadratic holds. A compliant one rings besides: a damped sine. Each window from a step to
    the next (at most 1 s) is fitted by least squares with the smooth part alone and with a
    damped sine e^{−ζωt}·(a·sin ω_d t + b·cos ω_d t) added, on a grid of frequencies (1.6 per
    period of the window to a quarter of the sample rate) and damping ratios; the pairs that
    remove the most squared error, summed over the windows, are returned, strongest first (at
    most two, ×1.35 apart in frequency).

    Args:
        runs: (position, drive force) per run, shape (n,) each, joint-side SI, sampled at dt_s.
        dt_s: sample period, s.
        rigid_time_constant_s: the rigid model's speed time constant, s (≤ 0: not used).

    Returns:
        (frequency Hz, damping ratio) pairs; empty when no run has a step.
    """
    fs = 1.0 / dt_s
    windows: list[tuple[FloatArray, FloatArray]] = []
    longest = 0.0
    for q, u in runs:
        if q.size < 20:
            continue
        du = np.abs(np.diff(u))
        span = float(np.ptp(u))
        if span <= 0.0:
            continue
        # a step: one sample's change of a fifth of the run's range (a sweep or ramp moves
        # far less per sample; input noise far less again)
        steps = np.flatnonzero(du > 0.2 * span) + 1
        edges = np.append(steps, q.size)
        for a0, b0 in itertools.pairwise(edges):
            a, b = int(a0), min(int(b0), int(a0) + round(1.0 * fs))
            if b - a < round(0.1 * fs):
                continue
            t = np.arange(b - a, dtype=np.float64) * dt_s
            windows.append((t, np.asarray(q[a:b] - q[a], dtype=np.float64)))
            longest = max(longest, float(t[-1]))
    if not windows:
        return ()
    f_lo = max(1.6 / longest, 0.5)
    f_hi = 0.25 * fs
    if f_hi <= f_lo:
        return ()
    freqs = np.exp(np.linspace(math.log(f_lo), math.log(f_hi), 48))
    zetas = (0.03, 0.06, 0.12, 0.25, 0.4, 0.6, 0.8)
    gain = np.zeros((freqs.size, len(zetas)))
    for t, y in windows:
        smooth = [np.ones_like(t), t, t * t]
        if rigid_time_constant_s > 0.0:
            smooth.append(np.exp(-t / rigid_time_constant_s))
        base = np.column_stack(smooth)
        r0 = y - base @ np.linalg.lstsq(base, y, rcond=None)[0]
        sse0 = float(r0 @ r0)
        for i, f in enumerate(freqs):
            w = 2.0 * math.pi * f
            for j, zeta in enumerate(zetas):
                env = np.exp(-zeta * w * t)
                wd = w * math.sqrt(1.0 - zeta * zeta)
                x = np.column_stack([base, env * np.sin(wd * t), env * np.cos(wd * t)])
                r = y - x @ np.linalg.lstsq(x, y, rcond=None)[0]
                gain[i, j] += sse0 - float(r @ r)
    out: list[tuple[float, float]] = []
    order = np.argsort(gain, axis=None)[::-1]
    for flat in order:
        ii, jj = np.unravel_index(int(flat), gain.shape)
        if gain[ii, jj] <= 0.0:
            break
        f = float(freqs[ii])
        if all(abs(math.log(f / g)) > math.log(1.35) for g, _ in out):
            out.append((f, float(zetas[int(jj)])))
        if len(out) == 2:
            break
    return tuple(out)


def _backlash_si(z: FloatArray, s: Scales) -> dict[str, float]:
    return {
        "gap": s.quantum * math.exp(float(z[0])),
        "motor_fraction": _fraction(float(z[1]), s),
        "load_friction_share": float(z[2]),
    }


def _backlash_starts(s: Scales) -> list[FloatArray]:
    top = max(0.1 * s.travel / s.quantum, 4.0)
    gaps = np.exp(np.linspace(math.log(2.0), math.log(top), 6))
    return [
        np.array([math.log(g), fr, share])
        for g in gaps
        for fr in _frac_starts(s)
        for share in (0.1, 0.5, 0.9)
    ]


def _max_cycles(s: Scales) -> float:
    return float(max(1.0, min(48.0, s.motor_rev / s.quantum / 8.0)))


def _ripple_si(z: FloatArray, s: Scales) -> dict[str, float]:
    a, b = float(z[0]) * s.force, float(z[1]) * s.force
    cycles = float(z[2])
    return {
        "amplitude": math.hypot(a, b),
        "period": s.motor_rev / cycles,
        "phase": math.atan2(b, a),
        "cycles_per_motor_rev": cycles,
    }


def _ripple_starts(s: Scales) -> list[FloatArray]:
    out = []
    for c, a, b in s.ripple[:3]:
        for k in (1.0, 1.6, 2.5):
            out.append(np.array([k * a / s.force, k * b / s.force, c]))
    return out


_STRIBECK_EXPONENT = (0.5, 2.5)
"""Bounds of the Stribeck curve's shape exponent δ in exp(−|q̇/v_s|^δ): 2 is the Gaussian curve
(Armstrong-Hélouvry), 0.5–1 the exponential ones fitted by Bo and Pavelescu (Olsson et al.
1998, "Friction models and friction compensation", §3 give 0.5–2); a fixed δ = 2 fits an
exponential dip only partly (the excess lingers at speeds where a Gaussian has gone)."""


def _stribeck_starts(s: Scales) -> list[FloatArray]:
    return [
        np.array([x, math.log(v), d])
        for x in (0.3, 0.8)
        for v in (0.01, 0.04, 0.15, 0.5)
        for d in (1.0, 2.0)
    ]


def _stribeck_idim_terms(
    s: Scales,
) -> list[tuple[tuple[IdimColumn, ...], Callable[[IdimResult, Scales], FloatArray]]]:
    # characteristic speeds over the starts' range (a fraction of the median moving speed, ×2
    # apart), both usual shapes: at a fixed speed and shape the excess is a linear term
    out: list[tuple[tuple[IdimColumn, ...], Callable[[IdimResult, Scales], FloatArray]]] = []
    for frac in (0.01, 0.02, 0.04, 0.08, 0.16, 0.32, 0.64):
        for d in (1.0, 2.0):

            def to_z(a: IdimResult, s: Scales, frac: float = frac, d: float = d) -> FloatArray:
                return np.array([a.get("stribeck") / s.force, math.log(frac), d])

            out.append(((StribeckColumn(frac * s.speed, d),), to_z))
    return out


def _speed_viscous_unit(s: Scales) -> float:
    """Fv2 per unit of z: the viscous level (or Coulomb/speed) per median speed."""
    return max(s.viscous, s.force / s.speed) / s.speed


def _saturation_si(z: FloatArray, s: Scales) -> dict[str, float]:
    # the limit in units of the model's own mass: what a clipped move shows is the acceleration
    # the drive can give (limit/M), so the mass and the limit move together in z (a narrow
    # valley across them otherwise)
    ratio = s.mass / s.mass_start if s.mass_start else 1.0
    return {"limit": float(z[0]) * s.force_peak * ratio}


def _saturation_starts(s: Scales) -> list[FloatArray]:
    # the cost is narrow about the true limit (a clipped move drifts away from the data), so
    # the ceiling of the force the motion shows gets a close grid; the coarse grid stays
    out = [np.array([f]) for f in (0.3, 0.5, 0.7, 0.9)]
    if s.applied_peak is not None:
        top = s.applied_peak / s.force_peak
        out += [np.array([top * k]) for k in (0.94, 0.97, 1.0, 1.03, 1.06) if 0.05 < top * k < 1]
    return out


EFFECTS: dict[str, Effect] = {
    "input_offset": Effect(
        "input_offset",
        lambda s: (-3.0,),
        lambda s: (3.0,),
        lambda z, s: {"offset": float(z[0]) * s.force},
        lambda s: [np.array([0.3]), np.array([-0.3])],
        "a constant force error of the drive (current-sensor or amplifier offset)",
    ),
    "input_gain": Effect(
        "input_gain",
        lambda s: (-0.6,),
        lambda s: (1.5,),
        lambda z, s: {"gain_error": float(z[0])},
        lambda s: [np.array([0.15]), np.array([-0.15])],
        "the drive's gain differs from the description's (torque constant, amplifier gain)",
        applies=lambda s: s.back_emf,
    ),
    "stribeck": Effect(
        "stribeck",
        lambda s: (0.0, math.log(0.003), _STRIBECK_EXPONENT[0]),
        lambda s: (4.0, math.log(1.5), _STRIBECK_EXPONENT[1]),
        lambda z, s: {
            "excess": float(z[0]) * s.force,
            "speed": s.speed * math.exp(float(z[1])),
            "exponent": float(z[2]),
        },
        _stribeck_starts,
        "friction falls from a break-away level to the Coulomb level as speed rises",
        idim_terms=_stribeck_idim_terms,
    ),
    "speed_viscous": Effect(
        "speed_viscous",
        lambda s: (0.0,),
        lambda s: (30.0,),
        lambda z, s: {"coefficient": float(z[0]) * _speed_viscous_unit(s)},
        lambda s: [np.array([0.2]), np.array([1.0])],
        "viscous friction that grows with speed (Fv2·q̇·|q̇|: lubricant, seals)",
        idim_terms=lambda s: [
            (
                ("speed_viscous",),
                lambda a, s: np.array([a.get("speed_viscous") / _speed_viscous_unit(s)]),
            )
        ],
    ),
    "saturation": Effect(
        "saturation",
        lambda s: (0.05,),
        lambda s: (1.0,),
        _saturation_si,
        _saturation_starts,
        "the drive clips its force (current limit, supply voltage)",
    ),
    "backlash": Effect(
        "backlash",
        lambda s: (0.0, _fraction_bounds(s)[0], 0.0),
        lambda s: (math.log(max(0.3 * s.travel / s.quantum, 8.0)), _fraction_bounds(s)[1], 1.0),
        _backlash_si,
        _backlash_starts,
        "a dead zone between motor and load: the motor crosses it alone at each reversal "
        "(two inertias, the friction shared between them, seen from the encoder's side)",
        scale_index=0,
    ),
    "compliance": Effect(
        "compliance",
        lambda s: (math.log(0.3), math.log(0.003), _fraction_bounds(s)[0], 0.0),
        lambda s: (math.log(0.4 * s.sample_hz), math.log(3.0), _fraction_bounds(s)[1], 1.0),
        _compliance_si,
        _compliance_starts,
        "a flexible transmission: motor and load joined by a spring-damper (screw, belt, gear)",
        scale_index=0,
        measured_starts=_compliance_measured_starts,
    ),
    "position_ripple": Effect(
        "position_ripple",
        lambda s: (-5.0, -5.0, 0.5),
        lambda s: (5.0, 5.0, max(_max_cycles(s) + 0.5, 1.5)),
        _ripple_si,
        _ripple_starts,
        "a force periodic in position (cogging, harmonic-drive or screw ripple), whole cycles "
        "per motor revolution",
        applies=lambda s: bool(s.ripple),
    ),
    "drive_lag": Effect(
        "drive_lag",
        lambda s: (math.log(0.2 / s.sample_hz),),
        lambda s: (math.log(0.5 / max(s.f_dyn_hz, 1e-3)),),
        lambda z, s: {"time_constant_s": math.exp(float(z[0]))},
        lambda s: [np.array([math.log(k / s.sample_hz)]) for k in (1.0, 3.0, 10.0)],
        "the force lags the command (armature inductance L/R, current-loop bandwidth)",
    ),
    "gravity": Effect(
        "gravity",
        lambda s: (-20.0, -20.0),
        lambda s: (20.0, 20.0),
        lambda z, s: {
            "amplitude": s.force * math.hypot(float(z[0]), float(z[1])),
            "phase": math.atan2(float(z[1]), float(z[0])),
        },
        lambda s: [0.3 * np.array([math.cos(u), math.sin(u)]) for u in np.arange(4) * math.pi / 2],
        "a load periodic in the joint angle (gravity with the base tilted)",
        applies=lambda s: s.revolute and s.travel > 0.2,
    ),
}
"""The candidate effects, by name."""


_ALIASES = {
    "mass": ("mass", "mass_kg", "inertia_kg_m2", "M"),
    "coulomb_pos": ("coulomb_pos", "coulomb_pos_N", "coulomb_pos_Nm", "Fc_pos"),
    "coulomb_neg": ("coulomb_neg", "coulomb_neg_N", "coulomb_neg_Nm", "Fc_neg"),
    "viscous_pos": ("viscous_pos", "viscous_pos_N_s_per_m", "viscous_pos_Nm_s_per_rad", "Fv_pos"),
    "viscous_neg": ("viscous_neg", "viscous_neg_N_s_per_m", "viscous_neg_Nm_s_per_rad", "Fv_neg"),
    "stiction": ("stiction", "stiction_N", "stiction_Nm"),
    "offset": ("offset", "offset_N", "offset_Nm"),
}
# one value for both senses: the generic name, the prismatic and the revolute SI names
_SYMMETRIC = {
    ("coulomb", "coulomb_N", "coulomb_Nm"): ("coulomb_pos", "coulomb_neg"),
    ("viscous", "viscous_N_s_per_m", "viscous_Nm_s_per_rad"): ("viscous_pos", "viscous_neg"),
}


def params_from_mapping(doc: dict[str, object], file: str, back_emf_damping: float) -> PlantParams:
    """A :class:`PlantParams` from a mapping of joint-side SI values (names as in the module
    docstring; ``coulomb``/``viscous``, with or without their SI suffixes ``_N``/``_Nm``,
    ``_N_s_per_m``/``_Nm_s_per_rad``, set both senses; Coulomb levels are magnitudes)."""
    vals: dict[str, float] = {}

    def num(key: str, v: object) -> float:
        if isinstance(v, dict) and "value" in v:
            v = v["value"]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise DatasetError(file, f"{key} must be a finite number, got {v!r}")
        return float(v)

    for names, (a, b) in _SYMMETRIC.items():
        for k in names:
            if k in doc:
                vals[a] = vals[b] = abs(num(k, doc[k]))
    for name, keys in _ALIASES.items():
        for k in keys:
            if k in doc:
                vals[name] = num(k, doc[k])
    for k in ("coulomb_pos", "coulomb_neg"):
        if k in vals:
            vals[k] = abs(vals[k])
    missing = [
        k
        for k in ("mass", "coulomb_pos", "coulomb_neg", "viscous_pos", "viscous_neg")
        if k not in vals
    ]
    if missing:
        raise DatasetError(
            file, f"missing model values: {missing}", "see missions/joint_logs/README.md"
        )
    if vals["mass"] <= 0.0:
        raise DatasetError(file, "mass must be > 0")
    effects: dict[str, dict[str, float]] = {}
    raw = doc.get("effects")
    if isinstance(raw, dict):
        for name, pars in raw.items():
            if name not in EFFECTS or not isinstance(pars, dict):
                raise DatasetError(
                    file, f"effects.{name}: unknown effect", f"known: {sorted(EFFECTS)}"
                )
            effects[str(name)] = {str(k): num(f"effects.{name}.{k}", v) for k, v in pars.items()}
    return PlantParams(
        mass=vals["mass"],
        coulomb_pos=vals["coulomb_pos"],
        coulomb_neg=vals["coulomb_neg"],
        viscous_pos=vals["viscous_pos"],
        viscous_neg=vals["viscous_neg"],
        stiction=vals.get("stiction", 0.0),
        offset=vals.get("offset", 0.0),
        back_emf_damping=back_emf_damping,
        effects=effects,
    )


def read_model_file(path: str | Path, back_emf_damping: float) -> PlantParams:
    """Read a joint model (YAML) for ``--score-model``.

    Raises:
        DatasetError: unreadable file, missing or non-numeric values.
    """
    p = Path(path)
    if not p.is_file():
        raise DatasetError(str(p), "missing model file (--score-model)")
    try:
        doc = yaml.safe_load(p.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise DatasetError(str(p), f"not valid YAML: {exc}") from exc
    if not isinstance(doc, dict):
        raise DatasetError(str(p), "must be a mapping of model values")
    inner = doc.get("load_side") or doc.get("model") or doc
    if not isinstance(inner, dict):
        raise DatasetError(str(p), "load_side/model must be a mapping")
    merged = dict(inner)
    if "effects" in doc and "effects" not in merged:
        merged["effects"] = doc["effects"]
    return params_from_mapping(merged, str(p), back_emf_damping)


def model_document(p: PlantParams, prismatic: bool) -> dict[str, object]:
    """A model as JSON/YAML values, joint-side SI with units in the names."""
    f, d = ("N", "N_s_per_m") if prismatic else ("Nm", "Nm_s_per_rad")
    m = "mass_kg" if prismatic else "inertia_kg_m2"
    return {
        m: p.mass,
        f"coulomb_pos_{f}": p.coulomb_pos,
        f"coulomb_neg_{f}": p.coulomb_neg,
        f"viscous_pos_{d}": p.viscous_pos,
        f"viscous_neg_{d}": p.viscous_neg,
        f"stiction_{f}": p.stiction,
        f"offset_{f}": p.offset,
        "effects": {k: dict(v) for k, v in p.effects.items()},
        "effect": {k: dict(v) for k, v in p.effects.items()},
    }
