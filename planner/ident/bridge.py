"""From a joint-side verdict back to the arm model's motor-side joint (old-format data sets).

An old-format data set (a voltage drive on a joint of the bundled arm) is diagnosed by
:mod:`planner.ident.verdict` in joint-side SI; the arm model keeps its joints at the motor shaft
(:class:`planner.sim.joint.JointParams`). With n motor rad per joint unit: inertia M/n², torques
F/n, viscous terms /n², a backlash gap ·n (motor rad), a ripple's whole cycles per motor
revolution as they are, a drive lag τ as the armature inductance τ·Ra. Effects the arm model
cannot hold (an input offset becomes TR·G; a gain error, saturation or speed-dependent viscous
friction have no arm-model field) are listed in ``not_written``.
"""

from __future__ import annotations

import dataclasses
import math

from planner.ident.discrepancy_result import DiscrepancyResult, RegimeStat
from planner.ident.logs import JointDataset
from planner.ident.plant import PlantParams
from planner.ident.verdict import Verdict
from planner.sim.joint import JointParams

__all__ = ["as_discrepancy_result", "joint_params_of"]


def joint_params_of(
    p: PlantParams, base: JointParams, n: float
) -> tuple[JointParams, tuple[str, ...]]:
    """The motor-side joint of a joint-side plant model, and the effects that were not kept."""
    effects: dict[str, dict[str, float]] = {}
    skipped: list[str] = []
    gravity = p.offset / n
    rotor = base.rotor_inertia_kg_m2
    for name, pars in p.effects.items():
        if name == "stribeck":
            effects[name] = {"excess_Nm": pars["excess"] / n, "speed_rad_per_s": pars["speed"] * n}
        elif name == "position_ripple":
            effects[name] = {
                "amplitude_Nm": pars["amplitude"] / n,
                "cycles_per_rev": float(round(pars["cycles_per_motor_rev"])),
                "phase_rad": pars["phase"],
            }
        elif name == "backlash":
            effects[name] = {"gap_rad": pars["gap"] * n}
            rotor = pars["motor_fraction"] * p.mass / n**2
        elif name == "compliance":
            effects["joint_compliance"] = {
                "stiffness_Nm_per_rad": pars["stiffness"] / n**2,
                "damping_Nm_s_per_rad": pars["damping"] / n**2,
            }
            rotor = pars["motor_fraction"] * p.mass / n**2
        elif name == "drive_lag":
            effects["armature_inductance"] = {"inductance_H": pars["time_constant_s"] * base.Ra_ohm}
        elif name == "gravity":
            effects[name] = {"amplitude_Nm": pars["amplitude"] / n, "phase_rad": pars["phase"]}
        elif name == "input_offset":
            gravity -= pars["offset"] / n
        else:
            skipped.append(name)
    jp = base.replace(
        inertia_kg_m2=p.mass / n**2,
        coulomb_pos_Nm=max(p.coulomb_pos, 0.0) / n,
        coulomb_neg_Nm=-max(p.coulomb_neg, 0.0) / n,
        viscous_pos_Nm_s_per_rad=max(p.viscous_pos, 0.0) / n**2,
        viscous_neg_Nm_s_per_rad=max(p.viscous_neg, 0.0) / n**2,
        stiction_Nm=max(p.stiction, p.coulomb_pos, p.coulomb_neg) / n,
        gravity_torque_Nm=gravity,
        rotor_inertia_kg_m2=rotor if rotor is None else min(rotor, 0.9 * p.mass / n**2),
        effects=effects,
    )
    return jp, tuple(skipped)


def as_discrepancy_result(
    v: Verdict, ds: JointDataset, base: JointParams
) -> tuple[DiscrepancyResult, tuple[str, ...]]:
    """A :class:`DiscrepancyResult` view of ``v`` (for ``load_check`` and ``--write-model``)."""
    n = ds.motor_rad_per_joint_unit or 1.0
    m = ds.motor
    base = base.replace(
        Km_Nm_per_A=m.Km_Nm_per_A,
        Kb_V_s_per_rad=m.Kb_V_s_per_rad,
        Ra_ohm=m.Ra_ohm,
        motor_rad_per_joint_unit=n,
        encoder_counts_per_rev=ds.encoder_counts_per_rev,
        rotor_inertia_kg_m2=m.J_rotor_kg_m2 or base.rotor_inertia_kg_m2,
        effects={},
    )
    nominal, _ = joint_params_of(v.nominal, base, n)
    corrected, skipped = joint_params_of(v.corrected, base, n)
    regimes = tuple(
        RegimeStat(
            regime=str(r["regime"]),
            share_of_samples=float(r["share_of_samples"]),
            share_of_residual=float(r["share_of_residual"]),
            rms_velocity_residual_rad_per_s=math.nan,
        )
        for r in v.regimes
    )
    res = DiscrepancyResult(
        dataset=v.dataset,
        joint=v.joint,
        missing_effect=v.verdict,
        gap_metric=v.gap_metric,
        gap_before=v.gap_before,
        gap_after=v.gap_after,
        nominal=nominal,
        corrected=corrected,
        candidates=(),
        ranking=tuple(c.name for c in v.candidates),
        indicators={},
        regimes=regimes,
        fit_runs=v.fit_runs,
        held_out_runs=v.test_runs,
        chapter7=None,
        elapsed_s=v.elapsed_s,
    )
    return dataclasses.replace(res), skipped
