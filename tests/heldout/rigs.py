"""The test rigs the held-out cases are drawn around, with where each number comes from.

Every value is SI on the motor shaft unless its name says otherwise. ``SEED`` refers to
``shared/SEED_NOTES.md`` (tables D.3 and 7.1 of the seed dissertation), ``EMPS`` to
``shared/datasets/real/emps/README.md``. A drawn rig is a nominal value times a random factor:
another unit of the same class, not the same unit (the factors are stated per field).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["RIGS", "Rig", "RigSpec", "draw_rig"]

OZ_IN = 7.0615518e-3  # N·m per oz-in (SEED conversions)
G = 9.80665


@dataclass(frozen=True)
class RigSpec:
    """Nominal rig (before the random factors).

    Attributes:
        joint: joint name in the description.
        kind: ``revolute`` or ``prismatic``.
        transmission: the description's transmission block.
        ratio: motor rad per joint rad (or per joint m: 2π/lead).
        Km, Kb, Ra, J_rotor: motor constants (N·m/A, V·s/rad, Ω, kg·m²).
        J_load_over_rotor: range of the load inertia reflected to the motor, × J_rotor.
        coulomb_Nm, viscous_Nm_s_per_rad: total friction at the motor shaft.
        speed_max_rad_per_s: the fastest motor speed the runs ask for.
        source: where the numbers come from.
    """

    joint: str
    kind: str
    transmission: dict[str, object]
    ratio: float
    Km: float
    Kb: float
    Ra: float
    J_rotor: float
    J_load_over_rotor: tuple[float, float]
    coulomb_Nm: float
    viscous_Nm_s_per_rad: float
    speed_max_rad_per_s: float
    source: str


_EMPS_N = 2 * math.pi / 0.0025  # motor rad per m (EMPS: 2.5 mm lead)
_SHOULDER_N = 2 * math.pi / 0.00635  # SEED: 0.25 in lead

RIGS: dict[str, RigSpec] = {
    # SEED table D.3 E-0642, 100:1 harmonic drive (ch. 5), friction table 7.1 joint 3 (mean of the
    # senses); load: forearm + 22.7 kg payload at 0.3–0.6 m, 2–9 kg·m² at the joint, /100².
    "forearm": RigSpec(
        "forearm",
        "revolute",
        {"kind": "harmonic_drive", "ratio": 100.0},
        100.0,
        0.083609,
        0.083079,
        0.34,
        1.003e-4,
        (2.0, 8.0),
        73.45 * OZ_IN,
        0.418 * OZ_IN,
        180.0,
        "SEED D.3 (E-0642), 7.1 joint 3; load assumed from the 50 lb payload",
    ),
    # SEED E-0644, 100:1, friction table 7.1 joint 2; load: upper arm + forearm + payload,
    # 8–25 kg·m² at the joint (assumed: 0.5–0.9 m reach).
    "upper_arm": RigSpec(
        "upper_arm",
        "revolute",
        {"kind": "harmonic_drive", "ratio": 100.0},
        100.0,
        0.30958,
        0.30940,
        1.5,
        2.599e-4,
        (3.0, 9.0),
        36.58 * OZ_IN,
        0.0566 * OZ_IN,
        90.0,
        "SEED D.3 (E-0644), 7.1 joint 2; load assumed",
    ),
    # SEED joint 1: E-0644 on a 0.25 in lead ball screw, vertical; friction 7.1 joint 1; the
    # moving mass 122 kg from TR·G = 171.1 oz-in (SEED), reflected M/N².
    "shoulder": RigSpec(
        "shoulder",
        "prismatic",
        {"kind": "ball_screw", "lead_m_per_rev": 0.00635},
        _SHOULDER_N,
        0.30958,
        0.30940,
        1.5,
        2.599e-4,
        (122.0 / _SHOULDER_N**2 / 2.599e-4 * 0.8, 122.0 / _SHOULDER_N**2 / 2.599e-4 * 1.2),
        119.93 * OZ_IN,
        1.32 * OZ_IN,
        75.0,
        "SEED D.3 (E-0644), 7.1 joint 1, TR·G → 122 kg",
    ),
    # EMPS: force drive gtau 35.15 N/V, M 95.1 kg, Fv 203.5 N·s/m, Fc 20.4 N (README), all
    # reflected to the motor by the 2.5 mm lead; the rotor is assumed 30 % of M (M includes it).
    "emps": RigSpec(
        "carriage",
        "prismatic",
        {"kind": "ball_screw", "lead_m_per_rev": 0.0025},
        _EMPS_N,
        0.0,
        0.0,
        1.0,
        0.3 * 95.1 / _EMPS_N**2,
        (0.7 / 0.3, 0.7 / 0.3),
        20.4 / _EMPS_N,
        203.5 / _EMPS_N**2,
        0.2 * _EMPS_N,
        "EMPS README reference values (IDIM); rotor share assumed",
    ),
    # Assumed: a direct-drive torque servo on a revolute test arm (the other servo rig,
    # torque steps): 0.005–0.03 kg·m², friction a few % of a 3 N·m drive.
    "direct": RigSpec(
        "wrist_test",
        "revolute",
        {"kind": "none"},
        1.0,
        0.0,
        0.0,
        1.0,
        4e-3,
        (1.0, 6.0),
        0.12,
        0.01,
        12.0,
        "assumed: direct-drive torque servo",
    ),
}


@dataclass(frozen=True)
class Rig:
    """A drawn rig: the spec with this unit's values (SI, motor shaft)."""

    spec: RigSpec
    Km: float
    Kb: float
    Ra: float
    J_rotor: float
    J_load: float
    coulomb_Nm: float
    viscous_Nm_s_per_rad: float

    @property
    def ratio(self) -> float:
        return self.spec.ratio

    @property
    def J_total(self) -> float:
        return self.J_rotor + self.J_load


def draw_rig(name: str, rng: np.random.Generator) -> Rig:
    """One unit of rig ``name``.

    Factors (assumed: the spread between units and between a catalogue value and a rig):
    motor constants ×U(0.9, 1.1) with Kb = Km·U(0.995, 1.005) (SEED gives Km and Kb within
    0.6 %); rotor ×U(0.9, 1.1); load in the spec's range; Coulomb ×U(0.6, 1.4) and viscous
    ×U(0.5, 1.5) of SEED table 7.1 (its senses differ by up to ×9 in viscous).
    """
    s = RIGS[name]
    km = s.Km * rng.uniform(0.9, 1.1)
    kb = km * rng.uniform(0.995, 1.005) if s.Kb else 0.0
    ra = s.Ra * rng.uniform(0.9, 1.1)
    jr = s.J_rotor * rng.uniform(0.9, 1.1)
    jl = jr * rng.uniform(*s.J_load_over_rotor)
    fc = s.coulomb_Nm * rng.uniform(0.6, 1.4)
    fv = s.viscous_Nm_s_per_rad * rng.uniform(0.5, 1.5)
    return Rig(s, km, kb, ra, jr, jl, fc, fv)


def gravity_of_shoulder(rig: Rig) -> float:
    """Motor-side gravity torque of the vertical screw: M·g/N (SEED joint 1: 1.21 N·m)."""
    mass = rig.J_load * rig.ratio**2
    return mass * G / rig.ratio
