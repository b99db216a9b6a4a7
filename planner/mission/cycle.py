"""The arm's work at one point, as a sequence of time-optimal, verified moves.

**Auger cycle** (onboard auger arm, seed 8.2; one tool slot k of the fixture per sample):

1. ``arm_move`` stow → over tool k (top of the stroke), 2. ``arm_move`` down onto its nut,
3. ``thread_tool``: turn the end effector ``thread_turns`` times while descending one thread pitch
   per turn (the tool is held by its shaft in the fixture, 8.2.2), 4. ``arm_move`` lift and move
   over the point (the tip ``ground_clearance_m`` above the ground), 5. ``auger``: drill to depth,
   spindle and vertical axis coupled by the auger's pitch (feed = pitch/(2π) m per rad), with the
   soil's torque on the spindle and its thrust on the vertical axis as loads in the simulation,
6. ``retract`` to above the ground with the soil as payload, 7. ``arm_move`` over tool k's liner,
8. ``deposit``: lower the tool into its soil-recovery liner, 9. ``thread_tool``: unthread
   (turn back while rising), 10. ``arm_move`` back to stow.

**Ablation cycle** (trailer arm, :mod:`planner.mission.ablation`): ``arm_move`` stow → over the
spot (IK), ``arm_move`` approach to contact, ``ablation``: hold contact for the dwell with a
bounded force (simulated with the ground under the tool tip), ``retract``, ``arm_move`` back to
stow.

Moves that are identical (same machine, start, goal, load, payload, method) are planned once:
:class:`MoveCache`. The spindle of the auger arm is a continuous joint at the end of the chain
whose angle does not enter the dynamics (checked numerically), so moves that differ only by a
whole offset of the spindle angle are the same move, shifted; so are the vertical moves at the
three tool slots (the horizontal axis stands still and the dynamics do not depend on it). A
cycle is first listed as :class:`MoveRequest` s; the distinct new moves can then be planned in
worker processes (:meth:`MoveCache.submit`), each alone, so the plan does not depend on how.

**Soil loads and drilling time.** The drill move is planned (toppra) and simulated with the
soil's torque and thrust as joint loads, so its duration follows the motors: where the
spindle's voltage limit binds, the speed under load ω = (V_lim − Ra·i(τ))/(Kb·n) falls as the
soil torque grows; where its rated (no-load) speed binds — the bundled auger arm's 60 V supply
above the E-0642's 4800 rpm rating — the torque changes the current, not the time.
:func:`steady_drilling` gives the steady figures in closed form; a torque beyond the spindle's
current limit is infeasible (``auger_torque``).
"""

from __future__ import annotations

import math
from concurrent.futures import Executor

import numpy as np
from numpy.typing import NDArray

from planner.errors import InfeasibleError, InputError
from planner.machines import ArmModel
from planner.mission.ablation import (
    AblationGeometry,
    ablation_cycle_requests,
    dwell_request,
    plan_ablation_cycle_moves,
    solve_ik,
)
from planner.mission.drilling import DrillSteady, LoadSpec, auger_drilling, steady_drilling
from planner.mission.geometry import AugerGeometry, auger_geometry
from planner.mission.moves import (
    TRACE_BLOCK_S,
    CycleResult,
    MoveCache,
    MoveRequest,
    MoveStore,
    PendingMoves,
    PlannedMove,
    SimTrace,
    assemble_cycle,
)
from planner.mission.schema import AugerSpec

# The cycle's building blocks live in planner.mission.moves (requests, cache, planned moves),
# planner.mission.drilling (soil loads, steady drilling) and planner.mission.ablation; they are
# re-exported here for the mission planner.
__all__ = [
    "TRACE_BLOCK_S",
    "AblationGeometry",
    "AugerGeometry",
    "CycleResult",
    "DrillSteady",
    "LoadSpec",
    "MoveCache",
    "MoveRequest",
    "MoveStore",
    "PendingMoves",
    "PlannedMove",
    "SimTrace",
    "ablation_cycle_requests",
    "assemble_cycle",
    "auger_cycle_requests",
    "auger_geometry",
    "check_auger_motor",
    "check_auger_point",
    "dwell_request",
    "plan_ablation_cycle_moves",
    "plan_auger_cycle_moves",
    "solve_ik",
    "steady_drilling",
]

FloatArray = NDArray[np.float64]


def check_auger_motor(
    arm: ArmModel,
    geom: AugerGeometry,
    auger: AugerSpec,
    torque_Nm: float,
    thrust_N: float,
    headroom: float,
    where: str,
) -> DrillSteady:
    """The steady drilling of this soil (:func:`planner.mission.drilling.auger_drilling`),
    refusing soil the motors cannot drill within the limits the planner plans to.

    Raises:
        InfeasibleError: constraint ``auger_torque`` or ``auger_thrust`` at ``where``.
    """
    try:
        return auger_drilling(
            arm,
            torque_Nm,
            thrust_N,
            auger.pitch_m_per_rev,
            headroom,
            drill_position_m=geom.drill_m,
            surface_q2_m=geom.surface_q2_m,
            height_per_q2=geom.height_per_q2,
        )
    except InfeasibleError as exc:
        raise InfeasibleError(
            exc.constraint, where, exc.message.split(": ", 2)[-1], exc.hint
        ) from exc


def auger_cycle_requests(
    geom: AugerGeometry,
    slot: int,
    depth_m: float,
    torque_Nm: float,
    thrust_N: float,
    auger: AugerSpec,
    q_start: FloatArray | None = None,
) -> list[MoveRequest]:
    """The moves of the auger cycle with tool ``slot`` (0-based), in order (module docstring)."""
    q = np.array(geom.q_stow if q_start is None else q_start, float)
    th = q[2]
    s = geom.slots_m[slot]
    soil = auger.sample_mass_kg
    feed = 2.0 * math.pi / auger.pitch_m_per_rev  # spindle rad per m of depth
    out: list[MoveRequest] = []

    def go(
        kind: str, label: str, q_to: FloatArray, payload: float, load: LoadSpec | None = None
    ) -> None:
        nonlocal q
        out.append(MoveRequest(kind, label, q, np.asarray(q_to, float), payload, load))
        q = np.asarray(q_to, float)

    bottom = geom.bottom_q2_m(depth_m)
    go("arm_move", f"stow to over tool {slot + 1}", np.array([s, geom.travel_m, th]), 0.0)
    go("arm_move", f"down onto tool {slot + 1}", np.array([s, geom.engage_m, th]), 0.0)
    th_on = th + geom.thread_rad
    go("thread_tool", f"thread tool {slot + 1} on", np.array([s, geom.threaded_m, th_on]), 0.0)
    go("arm_move", f"lift tool {slot + 1}", np.array([s, geom.travel_m, th_on]), 0.0)
    go("arm_move", "over the point", np.array([geom.drill_m, geom.above_q2_m, th_on]), 0.0)
    # drill: vertical and spindle coupled by the pitch, from the surface; the approach of
    # ground_clearance_m is part of the same straight joint-space line
    th_bottom = th_on + feed * (geom.above_q2_m - bottom) * geom.height_per_q2
    load = LoadSpec(torque_Nm, thrust_N, geom.surface_q2_m)
    go("auger", f"drill {depth_m * 1000:.0f} mm", np.array([geom.drill_m, bottom, th_bottom]),
       0.0, load)  # fmt: skip
    go("retract", "retract with the sample", np.array([geom.drill_m, geom.travel_m, th_bottom]),
       soil)  # fmt: skip
    go("arm_move", f"over liner {slot + 1}", np.array([s, geom.travel_m, th_bottom]), soil)
    go("deposit", f"into liner {slot + 1}", np.array([s, geom.threaded_m, th_bottom]), soil)
    th_off = th_bottom - geom.thread_rad
    go("thread_tool", f"unthread tool {slot + 1}", np.array([s, geom.engage_m, th_off]), 0.0)
    go("arm_move", "back to stow", np.array([geom.q_stow[0], geom.travel_m, th_off]), 0.0)
    return out


def check_auger_point(geom: AugerGeometry, slot: int, depth_m: float, where: str = "point") -> None:
    """Refuse a tool slot the fixture lacks or a depth beyond the arm.

    Raises:
        InputError: naming ``where``.
    """
    if slot < 0 or slot >= len(geom.slots_m):
        raise InputError(f"tool slot {slot} does not exist; the fixture has {len(geom.slots_m)}")
    if depth_m > geom.max_depth_m + 1e-9:
        raise InputError(
            f"{where}: depth_m = {depth_m} m is beyond the arm's reach of "
            f"{geom.max_depth_m:.3f} m below the ground",
            "sample shallower (seed 8.1: 140 mm at most) or change mount.origin_m",
        )


def plan_auger_cycle_moves(
    cache: MoveCache,
    geom: AugerGeometry,
    slot: int,
    depth_m: float,
    torque_Nm: float,
    thrust_N: float,
    auger: AugerSpec,
    q_start: FloatArray | None = None,
    where: str = "point",
    pool: Executor | None = None,
) -> CycleResult:
    """The auger cycle with tool ``slot`` (0-based) at one point; see the module docstring.

    Args:
        pool: plan the cycle's distinct new moves in these worker processes (None: here).

    Raises:
        InputError: depth beyond the arm's reach (``depth_m`` > ``geom.max_depth_m``).
        InfeasibleError: soil beyond the auger's motors (``auger_torque``, ``auger_thrust``).
    """
    check_auger_point(geom, slot, depth_m, where)
    drill = check_auger_motor(cache.arm, geom, auger, torque_Nm, thrust_N, cache.headroom, where)
    reqs = auger_cycle_requests(geom, slot, depth_m, torque_Nm, thrust_N, auger, q_start)
    cache.prefetch(reqs, pool)
    return assemble_cycle(cache, reqs, drill=drill)
