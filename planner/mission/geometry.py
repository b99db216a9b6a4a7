"""Joint positions of the auger cycle (seed 8.2, 8.13), from the arm's kinematics and its
mounting height: what ``planner check`` verifies of an auger mission (reach, fixture positions
within the joints' travel) and what :mod:`planner.mission.cycle` plans between.

Kinematics only (:mod:`planner.dynamics.kinematics`, the seed's D-H chain in NumPy): checking
a mission loads no rigid-body or trajectory library.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.dynamics.kinematics import forward_kinematics
from planner.errors import InputError
from planner.machines import ArmModel
from planner.mission.schema import AugerSpec, SafetySpec

__all__ = ["AugerGeometry", "auger_geometry"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class AugerGeometry:
    """Joint positions of the auger cycle (m for joints 1–2, rad for the spindle).

    Attributes:
        q_stow: stowed for driving, shape (3,).
        slots_m: joint-1 positions of the tools.
        engage_m, threaded_m, travel_m: joint-2 positions: meeting a nut, threaded on, top.
        drill_m: joint-1 position over the point.
        surface_q2_m: joint-2 position with the tip at the ground.
        above_q2_m: joint-2 position with the tip ``ground_clearance_m`` above the ground.
        max_depth_m: deepest the tip can go below level ground, m.
        thread_rad: spindle turn to thread a tool on, rad.
    """

    q_stow: FloatArray
    slots_m: tuple[float, ...]
    engage_m: float
    threaded_m: float
    travel_m: float
    drill_m: float
    surface_q2_m: float
    above_q2_m: float
    max_depth_m: float
    thread_rad: float
    height_per_q2: float = 1.0

    def bottom_q2_m(self, depth_m: float) -> float:
        """Joint-2 position with the tip ``depth_m`` below the ground, m."""
        return self.surface_q2_m - depth_m / self.height_per_q2


def auger_geometry(
    arm: ArmModel, auger: AugerSpec, safety: SafetySpec, mount_height_m: float
) -> AugerGeometry:
    """Joint positions of the cycle from the arm model and its mounting height.

    The tip height above the ground is ``mount_height_m − y0_tip`` (y0 points down, 8.13); it is
    linear in the vertical joint, so two evaluations of the forward kinematics give it exactly.

    Raises:
        InputError: a fixture position outside the joint travel, or a mounting from which the
            tip cannot reach the ground.
    """
    j1, j2 = arm.joints[0], arm.joints[1]

    def height(q2: float) -> float:
        q = np.array([auger.drill_position_m, q2, 0.0])
        return mount_height_m - float(forward_kinematics(arm, q).p_tool_in_base_m[1])

    h0, h1 = height(0.0), height(1.0)
    slope = h1 - h0  # m of tip height per m of joint 2
    if slope < 1e-9:
        raise InputError(f"{arm.name}: joint 2 does not raise the tool tip (dh/dq2 = {slope:g})")
    surface = -h0 / slope
    lowest = min(height(j2.lower.v), height(j2.upper.v))
    for name, v, jn in (
        ("auger.drill_position_m", auger.drill_position_m, j1),
        ("auger.engage_vertical_m", auger.engage_vertical_m, j2),
        ("auger.travel_vertical_m", auger.travel_vertical_m, j2),
        *((f"auger.tool_slots_m[{k}]", s, j1) for k, s in enumerate(auger.tool_slots_m)),
    ):
        if not jn.lower.v - 1e-9 <= v <= jn.upper.v + 1e-9:
            raise InputError(
                f"{name} = {v} m is outside joint {jn.name}'s travel [{jn.lower.v}, {jn.upper.v}] m"
            )
    thread_drop = auger.thread_turns * auger.thread_pitch_m_per_rev
    threaded = auger.engage_vertical_m - thread_drop / slope
    if threaded < j2.lower.v:
        raise InputError(
            f"threading {auger.thread_turns} turns from auger.engage_vertical_m goes below joint "
            f"{j2.name}'s travel",
            "raise engage_vertical_m or reduce thread_turns",
        )
    above = surface + safety.ground_clearance_m / slope
    if not j2.lower.v <= surface <= j2.upper.v or above > j2.upper.v:
        raise InputError(
            f"with the arm mounted {mount_height_m} m above the ground the tool tip cannot reach "
            f"the ground (joint {j2.name} would need {surface:.3f} m)",
            "check mount.origin_m",
        )
    q_stow = np.array([auger.tool_slots_m[0], auger.travel_vertical_m, 0.0])
    return AugerGeometry(
        q_stow=q_stow,
        slots_m=tuple(auger.tool_slots_m),
        engage_m=auger.engage_vertical_m,
        threaded_m=threaded,
        travel_m=auger.travel_vertical_m,
        drill_m=auger.drill_position_m,
        surface_q2_m=surface,
        above_q2_m=above,
        max_depth_m=max(0.0, -lowest),
        thread_rad=2.0 * math.pi * auger.thread_turns,
        height_per_q2=slope,
    )
