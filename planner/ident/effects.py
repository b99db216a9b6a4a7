"""Candidate effects the discrepancy workflow can add to the nominal joint model.

Each candidate is a small model term with its own parameters and a physical meaning (the terms
themselves are simulated by :mod:`planner.sim.joint`). Here each gets what the fitter needs: a
normalised parameter vector z (O(1) values, bounded), the map z → SI parameters, and a few
starting points built from the diagnosis (:class:`Hints`). ``none`` is the nominal model (6.31 with
7.11) with no extra term.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.sim.joint import EFFECT_PARAMETERS

__all__ = ["CANDIDATES", "EFFECT_NAMES", "Candidate", "Hints"]

FloatArray = NDArray[np.float64]

EFFECT_NAMES: tuple[str, ...] = (
    "none",
    "stribeck",
    "position_ripple",
    "backlash",
    "armature_inductance",
    "gravity",
    "joint_compliance",
)
"""Every answer ``planner discrepancy`` can give, ``none`` first."""


@dataclass(frozen=True)
class Hints:
    """What the fitter knows about the joint and what the diagnosis found (SI).

    Attributes:
        friction_Nm: typical friction level (mean Coulomb magnitude of the nominal fit, at
            least the chapter-7 one), sets the effects' torque scales and bounds.
        inertia_kg_m2: I_eq of the nominal fit.
        motor_inertia_kg_m2: motor-side inertia of the two-body effects.
        Ra_ohm: armature resistance (sets the inductance scale via L/Ra).
        ripple_cycles_per_rev: best periods of the torque residual against motor angle, best
            first.
        ripple_ab_Nm: (a, b) of a·sin(nθ) + b·cos(nθ) for each of those periods.
        gravity_ab_Nm: (a, b) of a·sin(q) + b·cos(q) against joint angle q (load torque).
        gravity_more_ab_Nm: further (a, b) starting points of ``gravity`` (e.g. from the
            linear screen of the angle residual).
        oscillation_hz: frequency of the strongest oscillation in post-step residuals, Hz.
        speed_scale_rad_per_s: median motor speed while moving in the logs, rad/s (sets the
            range of Stribeck speeds tried).
    """

    friction_Nm: float
    inertia_kg_m2: float
    motor_inertia_kg_m2: float
    Ra_ohm: float
    ripple_cycles_per_rev: tuple[int, ...] = (2,)
    ripple_ab_Nm: tuple[tuple[float, float], ...] = ((0.0, 0.0),)
    gravity_ab_Nm: tuple[float, float] = (0.0, 0.0)
    gravity_more_ab_Nm: tuple[tuple[float, float], ...] = ()
    oscillation_hz: float | None = None
    speed_scale_rad_per_s: float = 20.0

    @property
    def reduced_inertia_kg_m2(self) -> float:
        """J_m·J_L/(J_m + J_L) of the two-body effects, kg·m²."""
        jm = self.motor_inertia_kg_m2
        return jm * (self.inertia_kg_m2 - jm) / self.inertia_kg_m2


@dataclass(frozen=True)
class Candidate:
    """One candidate effect as the fitter sees it.

    Attributes:
        name: effect name (a key of :data:`planner.sim.joint.EFFECT_PARAMETERS`).
        n_params: parameters it adds (its complexity; a period found from the data counts).
        lower, upper: bounds of the normalised vector z, shape (k,).
        to_si: z (and the hints) → the effect's SI parameters.
        starts: starting points of z to try before the least-squares refit.
        meaning: one line on the physics.
    """

    name: str
    n_params: int
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    to_si: Callable[[FloatArray, Hints, int], dict[str, float]]
    starts: Callable[[Hints], list[tuple[FloatArray, int]]]
    meaning: str


def _stribeck_si(z: FloatArray, h: Hints, _: int) -> dict[str, float]:
    return {"excess_Nm": float(z[0]) * h.friction_Nm, "speed_rad_per_s": float(math.exp(z[1]))}


def _stribeck_starts(h: Hints) -> list[tuple[FloatArray, int]]:
    # Stribeck speeds from 0.3 rad/s (about the speed resolution of the encoder) to half the
    # typical speed of the logs (above it the term is a Coulomb/viscous change), ×2 apart;
    # the excess as a fraction of the Coulomb level. Each start is scored with the nominal
    # part re-optimised (the nominal fit has absorbed part of the effect).
    top = max(0.5 * h.speed_scale_rad_per_s, 1.0)
    n = max(2, math.ceil(math.log(top / 0.3) / math.log(2.0)) + 1)
    speeds = np.exp(np.linspace(math.log(0.3), math.log(top), n))
    return [(np.array([x, math.log(v)]), 0) for x in (0.3, 0.7) for v in speeds]


def _ripple_si(z: FloatArray, h: Hints, n: int) -> dict[str, float]:
    a, b = float(z[0]) * h.friction_Nm, float(z[1]) * h.friction_Nm
    return {
        "amplitude_Nm": math.hypot(a, b),
        "cycles_per_rev": float(n),
        "phase_rad": math.atan2(b, a),
    }


def _ripple_starts(h: Hints) -> list[tuple[FloatArray, int]]:
    # The screened (a, b) of each period, then larger amplitudes (×1.3 apart at first: past a
    # threshold a ripple sticks the joint and the cost jumps) and two more phases: the
    # screen is a first-order estimate and underestimates a ripple strong enough to stick the
    # joint in its valleys, where the cost is far from quadratic (there the amplitude matters
    # more than the phase).
    out = []
    for n, (a, b) in zip(h.ripple_cycles_per_rev, h.ripple_ab_Nm, strict=True):
        z = np.array([a, b]) / h.friction_Nm
        r = max(float(np.hypot(z[0], z[1])), 0.1)
        u0 = math.atan2(z[1], z[0])
        out.append((z, n))
        for scale, du in (
            (1.3, 0.0),
            (1.7, 0.0),
            (2.5, 0.0),
            (1.3, 2.0 * math.pi / 3),
            (1.3, -2.0 * math.pi / 3),
        ):
            out.append((scale * r * np.array([math.cos(u0 + du), math.sin(u0 + du)]), n))
    return out


def _backlash_si(z: FloatArray, h: Hints, _: int) -> dict[str, float]:
    return {"gap_rad": float(z[0])}


def _backlash_starts(h: Hints) -> list[tuple[FloatArray, int]]:
    return [(np.array([g]), 0) for g in (0.05, 0.1, 0.2, 0.4, 0.8, 1.5, 3.0)]


def _inductance_si(z: FloatArray, h: Hints, _: int) -> dict[str, float]:
    return {"inductance_H": h.Ra_ohm * 1e-3 * math.exp(float(z[0]))}


def _inductance_starts(h: Hints) -> list[tuple[FloatArray, int]]:
    return [(np.array([math.log(ms)]), 0) for ms in (0.5, 1.0, 2.0, 4.0, 8.0, 16.0)]


def _gravity_si(z: FloatArray, h: Hints, _: int) -> dict[str, float]:
    a, b = float(z[0]) * h.friction_Nm, float(z[1]) * h.friction_Nm
    return {"amplitude_Nm": math.hypot(a, b), "phase_rad": math.atan2(b, a)}


def _gravity_starts(h: Hints) -> list[tuple[FloatArray, int]]:
    out = []
    for a, b in (h.gravity_ab_Nm, *h.gravity_more_ab_Nm):
        base = np.array([a, b]) / h.friction_Nm
        out += [(base, 0), (0.5 * base, 0)]
    # and four phases at a tenth of the friction level: the amplitude-phase cost is not convex
    out += [(0.1 * np.array([math.cos(u), math.sin(u)]), 0) for u in np.arange(4) * math.pi / 2]
    return out


def _compliance_si(z: FloatArray, h: Hints, _: int) -> dict[str, float]:
    w_n = 2.0 * math.pi * math.exp(float(z[0]))
    zeta = math.exp(float(z[1]))
    j_red = h.reduced_inertia_kg_m2
    return {"stiffness_Nm_per_rad": j_red * w_n**2, "damping_Nm_s_per_rad": 2 * zeta * j_red * w_n}


def _compliance_starts(h: Hints) -> list[tuple[FloatArray, int]]:
    # resonances from 2 Hz to half the upper bound, ×1.7 apart (a stiff screw and column, or a
    # stiff harmonic drive, rings at 50–150 Hz and shows only in the transients)
    freqs = [2.0 * 1.7**k for k in range(9)]
    if h.oscillation_hz is not None and 1.0 < h.oscillation_hz < 200.0:
        freqs.insert(0, h.oscillation_hz)
    return [(np.array([math.log(f), math.log(z)]), 0) for f in freqs for z in (0.05, 0.2)]


CANDIDATES: dict[str, Candidate] = {
    "stribeck": Candidate(
        "stribeck",
        2,
        (0.0, math.log(0.02)),
        (5.0, math.log(200.0)),
        _stribeck_si,
        _stribeck_starts,
        "friction falls from a break-away level to the Coulomb level as speed rises",
    ),
    "position_ripple": Candidate(
        "position_ripple",
        3,
        (-3.0, -3.0),
        (3.0, 3.0),
        _ripple_si,
        _ripple_starts,
        "torque periodic in motor angle (harmonic-drive ripple, cogging)",
    ),
    "backlash": Candidate(
        "backlash",
        1,
        (0.0,),
        (20.0,),
        _backlash_si,
        _backlash_starts,
        "a dead zone between motor and load: the motor crosses it alone at each reversal",
    ),
    "armature_inductance": Candidate(
        "armature_inductance",
        1,
        (math.log(0.01),),
        (math.log(200.0),),
        _inductance_si,
        _inductance_starts,
        "electrical lag La·di/dt: torque follows a voltage step with time constant La/Ra",
    ),
    "gravity": Candidate(
        "gravity",
        2,
        (-10.0, -10.0),
        (10.0, 10.0),
        _gravity_si,
        _gravity_starts,
        "load torque periodic in joint angle (gravity with the base tilted, e.g. on a slope)",
    ),
    "joint_compliance": Candidate(
        "joint_compliance",
        2,
        (math.log(0.5), math.log(0.005)),
        (math.log(300.0), math.log(3.0)),
        _compliance_si,
        _compliance_starts,
        "a flexible transmission: motor and load inertias joined by a spring-damper",
    ),
}
"""The candidate effects, by name (every name but ``none`` of :data:`EFFECT_NAMES`)."""

if set(CANDIDATES) != set(EFFECT_PARAMETERS):  # pragma: no cover - a programming error
    raise RuntimeError("planner.ident.effects and planner.sim.joint disagree on effect names")
