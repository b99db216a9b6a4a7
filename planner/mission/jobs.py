"""The arm cycle of each point as a job: the moves it needs (planned later, all cycles together,
by :class:`~planner.mission.cycle.MoveCache`), then the cycle assembled from the planned moves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.errors import Violation
from planner.mission.cycle import (
    AblationGeometry,
    CycleResult,
    DrillSteady,
    MoveCache,
    MoveRequest,
    PlannedMove,
    ablation_cycle_requests,
    assemble_cycle,
    auger_cycle_requests,
    check_auger_motor,
    check_auger_point,
    dwell_request,
    plan_ablation_cycle_moves,
    solve_ik,
)
from planner.mission.poses import StopPose, carrier_offset_m
from planner.mission.prepare import Prepared
from planner.mission.results import DrillRecord
from planner.mission.schema import Mission

__all__ = [
    "CycleJob",
    "ablation_geometry",
    "assemble_job",
    "cycle_job",
    "drill_record",
    "move_violations",
]

# The ablation head starts its approach this far above the spot, m (assumed: clears the ground
# and loose material with margin; the seed gives no figure).
_APPROACH_M = 0.10


@dataclass(frozen=True)
class CycleJob:
    """The moves one point's cycle needs (planned later, together with every other cycle's).

    Attributes:
        requests: the arm moves, in order.
        drill: auger cycles: the steady drilling in the point's soil.
        ablation: ablation cycles: the joint positions of the cycle.
    """

    requests: list[MoveRequest]
    drill: DrillSteady | None = None
    ablation: AblationGeometry | None = None


def cycle_job(prep: Prepared, cache: MoveCache, i: int, slot: int, stop: StopPose) -> CycleJob:
    """The job of point ``i`` (mission order) served with tool ``slot`` from ``stop``.

    Raises:
        InputError: the point is beyond the arm's reach.
        InfeasibleError: the soil is beyond the auger's motors.
    """
    m = prep.mission
    pt = m.points[i]
    if prep.auger is not None:
        torque, thrust = pt.soil_loads()
        where = f"point {pt.id}"
        check_auger_point(prep.auger, slot, pt.depth_m, where)
        geo = prep.auger
        key: tuple[float, ...] = (m.auger.pitch_m_per_rev, cache.headroom, geo.drill_m)
        key += (geo.surface_q2_m, geo.height_per_q2, torque, thrust)
        drill = cache.drilling.get(key) if prep.arm is cache.arm else None
        if drill is None:  # (a soil the motors cannot drill raises here, for every point)
            drill = check_auger_motor(prep.arm, geo, m.auger, torque, thrust, cache.headroom, where)
            if prep.arm is cache.arm:
                cache.drilling[key] = drill
        reqs = auger_cycle_requests(prep.auger, slot, pt.depth_m, torque, thrust, m.auger)
        return CycleJob(reqs, drill=drill)
    geom = ablation_geometry(prep, i, stop)
    reqs = ablation_cycle_requests(geom)
    # the dwell too, so the pool plans it beside the other moves (assemble_job finds it cached)
    reqs.insert(2, dwell_request(geom, m.service.ablation_dwell_s, m.safety))
    return CycleJob(reqs, ablation=geom)


def assemble_job(prep: Prepared, cache: MoveCache, job: CycleJob) -> CycleResult:
    """The cycle of ``job`` from the planned moves in ``cache`` (the ablation dwell is planned
    here).

    Raises:
        InfeasibleError, InputError: as the cycle planners raise them.
    """
    if job.ablation is None:
        return assemble_cycle(cache, job.requests, drill=job.drill)
    m = prep.mission
    return plan_ablation_cycle_moves(cache, job.ablation, m.service.ablation_dwell_s, m.safety)


def ablation_geometry(prep: Prepared, i: int, stop: StopPose) -> AblationGeometry:
    """Stow, above-the-spot and contact joint positions for point ``i`` served from ``stop``
    (the trailer straight behind the vehicle)."""
    arm = prep.arm
    px, py = prep.points_xy_m[i]
    c, s = math.cos(stop.yaw_rad), math.sin(stop.yaw_rad)
    dx, dy = px - stop.x_m, py - stop.y_m
    p_vehicle = np.array([c * dx + s * dy, -s * dx + c * dy, 0.0])
    p_carrier = p_vehicle - np.array([carrier_offset_m(prep.mission, prep.vehicle), 0.0, 0.0])
    p_arm = prep.mount.to_arm(p_carrier)
    lo = np.array([j.lower.v for j in arm.joints])
    hi = np.array([j.upper.v for j in arm.joints])
    q_mid = 0.5 * (lo + hi)
    q_contact = solve_ik(arm, p_arm, q_mid)
    q_above = solve_ik(arm, p_arm + np.array([0.0, 0.0, _APPROACH_M]), q_contact)
    q_stow = np.array([min(hi[0], q_above[0] + 0.15), 0.0, 0.0])
    q_stow = np.clip(q_stow, lo, hi)
    return AblationGeometry(q_stow, q_above, q_contact, _APPROACH_M)


def drill_record(mission: Mission, i: int, cycle: CycleResult, drill: DrillSteady) -> DrillRecord:
    """The drilling figures of point ``i``'s sample: soil loads, steady speed in the soil and
    what limits it (closed form), the drill move's planned duration."""
    torque, thrust = mission.points[i].soil_loads()
    move = next((mv for mv in cycle.moves if mv.kind == "auger"), None)
    return DrillRecord(
        torque_Nm=torque,
        thrust_N=thrust,
        spindle_speed_rad_per_s=drill.spindle_speed_rad_per_s,
        feed_m_per_s=drill.feed_m_per_s,
        binding=drill.binding,
        binding_joint=drill.binding_joint,
        spindle_current_A=drill.spindle_current_A,
        max_torque_Nm=drill.max_torque_Nm,
        duration_s=None if move is None else move.duration_s,
    )


def move_violations(mv: PlannedMove, pid: str) -> list[Violation]:
    """What a planned move of point ``pid`` failed: its simulated limits, the contact force,
    or (with nothing more specific) that it is not verified."""
    out = []
    for v in mv.result.violations:
        out.append(
            Violation(
                v.constraint if v.constraint == "tracking" else f"arm:{v.constraint}",
                f"point {pid}, move '{mv.label}' ({mv.cache_key}), joint {v.joint or '-'}",
                v.message,
            )
        )
    if mv.contact.get("violated"):
        out.append(
            Violation(
                "contact_force",
                f"point {pid}, {mv.label}",
                f"contact force peak {mv.contact['peak_force_N']:.1f} N (bound "
                f"{mv.contact['max_force_N']:g} N), lowest in dwell "
                f"{mv.contact['min_dwell_force_N']:.1f} N",
            )
        )
    if not out and not mv.verified:
        out.append(Violation("arm:unverified", f"point {pid}, move '{mv.label}'", "not verified"))
    return out
