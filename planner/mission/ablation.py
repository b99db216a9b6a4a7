"""The ablation cycle of the trailer arm at one spot.

``arm_move`` stow → over the spot (IK), ``arm_move`` approach to contact, ``ablation``: hold
contact for the dwell with a bounded force (the arm simulator with the ground under the tool
tip, :mod:`planner.trajectory.contact`), ``retract``, ``arm_move`` back to stow.
"""

from __future__ import annotations

from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.dynamics.kinematics import inverse_kinematics
from planner.errors import InputError
from planner.machines import ArmModel
from planner.mission.moves import CycleResult, HoldSpec, MoveCache, MoveRequest, assemble_cycle
from planner.mission.schema import SafetySpec

__all__ = [
    "CONTACT_STIFFNESS_N_PER_M",
    "AblationGeometry",
    "ablation_cycle_requests",
    "dwell_request",
    "plan_ablation_cycle_moves",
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
    """The arm moves of the ablation cycle at one spot, in order, without the dwell
    (:func:`dwell_request`; it goes between the approach and the retract)."""
    seq = (
        ("arm_move", "stow to over the spot", geom.q_stow, geom.q_above),
        ("arm_move", "approach to contact", geom.q_above, geom.q_contact),
        ("retract", "lift off the spot", geom.q_contact, geom.q_above),
        ("arm_move", "back to stow", geom.q_above, geom.q_stow),
    )
    return [MoveRequest(k, lab, a, b, 0.0) for k, lab, a, b in seq]


CONTACT_STIFFNESS_N_PER_M = 2.0e4
"""Stiffness of the ground under the ablation cell, N/m (assumed: loose soil under a 0.1 m
cell)."""


def dwell_request(
    geom: AblationGeometry,
    dwell_s: float,
    safety: SafetySpec,
    contact_stiffness_N_per_m: float = CONTACT_STIFFNESS_N_PER_M,
) -> MoveRequest:
    """The dwell in contact at the spot as a request: a hold at ``geom.q_contact``
    approached from ``geom.q_above`` (see :func:`plan_ablation_cycle_moves`)."""
    hold = HoldSpec(
        float(dwell_s),
        float(safety.contact_force_N),
        float(safety.max_contact_force_N),
        float(contact_stiffness_N_per_m),
    )
    label = f"ablate, {dwell_s:g} s dwell"
    return MoveRequest("ablation", label, geom.q_above, geom.q_contact, 0.0, hold=hold)


def plan_ablation_cycle_moves(
    cache: MoveCache,
    geom: AblationGeometry,
    dwell_s: float,
    safety: SafetySpec,
    contact_stiffness_N_per_m: float = CONTACT_STIFFNESS_N_PER_M,
    pool: Executor | None = None,
) -> CycleResult:
    """Stow → over the spot → contact → dwell with bounded force → retract → stow.

    The dwell is simulated like every move (:func:`planner.trajectory.contact.plan_contact_hold`,
    through the cache): the same arm simulator and controller, with the ground a spring
    ``contact_stiffness_N_per_m`` and critical damper under the tool tip. The tip is pressed
    ``contact_force_N / k`` into the ground, held there for ``dwell_s`` and released, so the
    activity lasts the press, the dwell and the release. The dwell is verified when its
    simulation is (currents, voltages, tracking) and the simulated force peaks within
    ``max_contact_force_N`` and stays at least half ``contact_force_N`` over the dwell.
    """
    reqs = ablation_cycle_requests(geom)
    reqs.insert(2, dwell_request(geom, dwell_s, safety, contact_stiffness_N_per_m))
    cache.prefetch(reqs, pool)
    return assemble_cycle(cache, reqs)
