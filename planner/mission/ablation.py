"""The ablation cycle of the trailer arm at one spot.

``arm_move`` stow → over the spot (IK), ``arm_move`` approach to contact, ``ablation``: hold
contact for the dwell with a bounded force (an impedance model of the contact, simulated),
``retract``, ``arm_move`` back to stow.
"""

from __future__ import annotations

import math
from concurrent.futures import Executor
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from planner.dynamics import RigidBody
from planner.dynamics.kinematics import inverse_kinematics
from planner.errors import InputError
from planner.machines import ArmModel
from planner.mission.moves import CycleResult, MoveCache, MoveRequest, PlannedMove
from planner.mission.schema import SafetySpec
from planner.trajectory import MoveResult

__all__ = [
    "AblationGeometry",
    "ablation_cycle_requests",
    "plan_ablation_cycle_moves",
    "simulate_contact",
    "solve_ik",
]

FloatArray = NDArray[np.float64]


def solve_ik(arm: ArmModel, p_tool_in_base_m: FloatArray, q_seed: FloatArray) -> FloatArray:
    """Joint positions (shape (n,), m|rad) putting the tool tip on ``p_tool_in_base_m`` (3,), m.

    Of the solutions within the joint limits (both elbows for the trailer arm), the one closest
    to ``q_seed`` (shape (n,)).

    Raises:
        InputError: the point is outside the workspace or reachable only outside the limits.
    """
    target = np.asarray(p_tool_in_base_m, float)
    sols = inverse_kinematics(arm, target, q_seed=np.asarray(q_seed, float))
    if not sols:
        raise InputError(
            f"{target.round(3).tolist()} m (arm frame) is outside {arm.name}'s workspace"
        )
    best = min(sols, key=lambda s: float(np.sum((np.asarray(s.q) - q_seed) ** 2)))
    return np.asarray(best.q, float)


@dataclass(frozen=True)
class AblationGeometry:
    """Joint positions of the ablation cycle at one spot (shape (n,) each, m|rad)."""

    q_stow: FloatArray
    q_above: FloatArray
    q_contact: FloatArray
    approach_height_m: float


def ablation_cycle_requests(geom: AblationGeometry) -> list[MoveRequest]:
    """The arm moves of the ablation cycle at one spot, in order (the dwell is not a move)."""
    seq = (
        ("arm_move", "stow to over the spot", geom.q_stow, geom.q_above),
        ("arm_move", "approach to contact", geom.q_above, geom.q_contact),
        ("retract", "lift off the spot", geom.q_contact, geom.q_above),
        ("arm_move", "back to stow", geom.q_above, geom.q_stow),
    )
    return [MoveRequest(k, lab, a, b, 0.0) for k, lab, a, b in seq]


def plan_ablation_cycle_moves(
    cache: MoveCache,
    geom: AblationGeometry,
    dwell_s: float,
    safety: SafetySpec,
    contact_stiffness_N_per_m: float = 2.0e4,
    pool: Executor | None = None,
) -> CycleResult:
    """Stow → over the spot → contact → dwell with bounded force → retract → stow.

    The contact is an impedance model: the ground is a spring ``contact_stiffness_N_per_m``
    (assumed: loose soil under a 0.1 m cell) with critical damping; the arm's vertical axis is
    commanded ``contact_force_N / k`` below the surface and behaves as its closed-loop impedance
    (the controller's stiffness and damping on the vertical axis' effective mass, 6.31) in series
    with the ground. The force history over approach and dwell is integrated at 1 kHz; the cycle
    is verified only if the peak stays ≤ ``max_contact_force_N`` and the force during the dwell
    stays ≥ half the target (contact kept).
    """
    cache.prefetch(ablation_cycle_requests(geom), pool)
    moves: list[PlannedMove] = []
    q = geom.q_stow
    for kind, label, q_to in (
        ("arm_move", "stow to over the spot", geom.q_above),
        ("arm_move", "approach to contact", geom.q_contact),
    ):
        moves.append(cache.plan(kind, label, q, q_to, 0.0))
        q = q_to
    contact = simulate_contact(
        cache.arm, geom.q_contact, moves[-1].duration_s, dwell_s, safety, contact_stiffness_N_per_m
    )
    # the dwell is a hold in contact; as an activity it lasts dwell_s and carries the figures
    hold = moves[-1]
    moves.append(
        PlannedMove(
            "ablation",
            f"ablate, {dwell_s:g} s dwell",
            _hold_result(hold.result, dwell_s),
            hold.cache_key + "-hold",
            hold.cache_hit,
            0.0,
            contact,
        )
    )
    for kind, label, q_to in (
        ("retract", "lift off the spot", geom.q_above),
        ("arm_move", "back to stow", geom.q_stow),
    ):
        moves.append(cache.plan(kind, label, q, q_to, 0.0))
        q = q_to
    dur = sum(m.duration_s for m in moves)
    return CycleResult(tuple(moves), dur, all(m.verified for m in moves), q)


def _hold_result(result: MoveResult, dwell_s: float) -> MoveResult:
    # A zero-motion trajectory of dwell_s at the contact pose, with the last sample's voltages.
    tr = result.trajectory
    t = np.arange(0.0, dwell_s + 1e-9, 1e-3)
    T = t.size
    q = np.repeat(tr.q[-1:], T, axis=0)
    z = np.zeros_like(q)
    V = np.repeat(tr.voltage_V[-1:], T, axis=0)
    I_ = np.repeat(tr.current_A[-1:], T, axis=0)
    new_tr = replace(tr, time_s=t, q=q, qd=z, qdd=z.copy(), voltage_V=V, current_A=I_)
    return replace(result, duration_s=float(dwell_s), trajectory=new_tr, binding=None, bindings=[])


def simulate_contact(
    arm: ArmModel,
    q_contact: FloatArray,
    approach_s: float,
    dwell_s: float,
    safety: SafetySpec,
    k_env: float,
) -> dict[str, float]:
    """Contact force history of the vertical axis in series with the ground (see above).

    Returns peak and minimum dwell force (N), the commanded penetration (m) and ``violated``
    (1.0 when the force bound or the contact was not kept).
    """
    body = RigidBody(arm, payload_kg=0.0, with_armature=True)
    m_eff = float(body.mass_matrix(q_contact)[0, 0])  # joint 1 is the vertical axis
    # closed-loop impedance of the vertical axis: a 10 Hz position loop, critically damped
    w = 2.0 * math.pi * 10.0
    K_d, B_d = m_eff * w * w, 2.0 * m_eff * w
    c_env = 2.0 * math.sqrt(k_env * m_eff)
    f_target = safety.contact_force_N
    # commanded penetration so that the series springs settle at the target force
    delta = f_target * (1.0 / k_env + 1.0 / K_d)
    dt = 1e-3
    ramp_s = max(approach_s, 0.05)
    x, v = 0.0, 0.0  # penetration (m, + into the ground), its rate
    peak, dwell_min = 0.0, math.inf
    steps = int((ramp_s + dwell_s) / dt) + 1
    for k in range(steps):
        t = k * dt
        # reference penetration: a smooth ramp during the approach's last part
        s = min(t / ramp_s, 1.0)
        x_ref = delta * (3 * s * s - 2 * s**3)
        f_env = k_env * x + c_env * v if x > 0.0 else 0.0
        f_env = max(f_env, 0.0)
        a = (K_d * (x_ref - x) - B_d * v - f_env) / m_eff
        v += a * dt
        x += v * dt
        peak = max(peak, f_env)
        if t >= ramp_s + 0.5:  # after the contact has settled
            dwell_min = min(dwell_min, f_env)
    if not math.isfinite(dwell_min):
        dwell_min = f_env
    bad = peak > safety.max_contact_force_N or dwell_min < 0.5 * f_target
    return {
        "peak_force_N": peak,
        "min_dwell_force_N": dwell_min,
        "target_force_N": f_target,
        "max_force_N": safety.max_contact_force_N,
        "penetration_cmd_m": delta,
        "violated": 1.0 if bad else 0.0,
    }
