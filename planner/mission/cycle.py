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

**Ablation cycle** (trailer arm): ``arm_move`` stow → over the spot (IK), ``arm_move`` approach to
contact, ``ablation``: hold contact for the dwell with a bounded force (an impedance model of the
contact, simulated), ``retract``, ``arm_move`` back to stow.

Moves that are identical (same machine, start, goal, load, payload, method) are planned once:
:class:`MoveCache`. The spindle of the auger arm is a continuous joint at the end of the chain
whose angle does not enter the dynamics (checked numerically), so moves that differ only by a
whole offset of the spindle angle are the same move, shifted.
"""

from __future__ import annotations

import hashlib
import inspect
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.dynamics import ActuatorSet, RigidBody
from planner.errors import InfeasibleError, InputError, PlannerError
from planner.machines import ArmModel
from planner.mission.schema import AugerSpec, SafetySpec

__all__ = [
    "AblationGeometry",
    "AugerGeometry",
    "CycleResult",
    "CycleStep",
    "LoadSpec",
    "MoveCache",
    "PlannedMove",
    "auger_geometry",
    "plan_ablation_cycle_moves",
    "plan_auger_cycle_moves",
    "solve_ik",
]

FloatArray = NDArray[np.float64]
ExternalLoad = Callable[[float, FloatArray, FloatArray], FloatArray]


@dataclass(frozen=True)
class LoadSpec:
    """Soil loads during a drill move (hashable: part of the cache key).

    Attributes:
        torque_Nm: torque the soil opposes to the spindle's turning, N·m.
        thrust_N: force the soil opposes to the vertical axis moving into it, N.
        surface_q: vertical-joint position at which the tip meets the ground, m.
        vertical: index of the vertical joint; spindle: index of the spindle joint.
        down_sign: sign of the vertical joint's motion into the ground (−1: d2 decreases).
    """

    torque_Nm: float
    thrust_N: float
    surface_q: float
    vertical: int = 1
    spindle: int = 2
    down_sign: float = -1.0

    def external_load(self, n: int) -> ExternalLoad:
        """Joint-side forces the soil applies, N|N·m, positive along +q (the sim's contract)."""
        ramp_m = 0.005  # loads build up over the first 5 mm: the blade is in the soil
        v_eps, w_eps = 1e-4, 1e-2

        def load(t: float, q: FloatArray, qd: FloatArray) -> FloatArray:
            out = np.zeros(n)
            depth = self.down_sign * (q[self.vertical] - self.surface_q)
            f = min(max(depth / ramp_m, 0.0), 1.0)
            if f <= 0.0:
                return out
            v_in = self.down_sign * qd[self.vertical]
            out[self.vertical] = (
                -self.down_sign * self.thrust_N * f * max(math.tanh(v_in / v_eps), 0.0)
            )
            out[self.spindle] = -self.torque_Nm * f * math.tanh(qd[self.spindle] / w_eps)
            return out

        return load


@dataclass(frozen=True)
class PlannedMove:
    """One arm move of a plan.

    Attributes:
        kind: timeline activity kind (``arm_move``, ``thread_tool``, ``auger``, ``retract``,
            ``deposit``, ``ablation``).
        label: what it does, for people.
        result: the trajectory result (a ``MoveResult`` of ``planner.trajectory``), shifted to
            this move's start when reused.
        cache_key: key of the move in the cache (a short hex digest).
        cache_hit: the move was reused rather than planned.
        payload_kg: payload at the tool during the move.
        contact: ablation only: contact figures (peak/min force, N), else empty.
    """

    kind: str
    label: str
    result: Any
    cache_key: str
    cache_hit: bool
    payload_kg: float
    contact: dict[str, float] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        """Duration, s."""
        return float(self.result.duration_s)

    @property
    def verified(self) -> bool:
        """Verified by forward simulation."""
        return bool(self.result.verified) and not self.contact.get("violated", 0.0)


@dataclass
class MoveCache:
    """Plans arm moves once per (machine, start, goal, via, payload, load, method).

    Args:
        arm: the arm.
        method: ``"toppra"`` or ``"ocp"``.
        verify: simulate each new move.
    """

    arm: ArmModel
    method: str = "toppra"
    verify: bool = True
    headroom: float = 0.1
    hits: int = 0
    misses: int = 0
    plan_time_s: float = 0.0
    _store: dict[str, Any] = field(default_factory=dict)
    _fingerprint: str = ""
    _shiftable: list[bool] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._fingerprint = hashlib.sha1(
            self.arm.model_dump_json().encode(), usedforsecurity=False
        ).hexdigest()[:12]
        self._shiftable = _shift_invariant_joints(self.arm)

    def key(
        self,
        q_from: FloatArray,
        q_to: FloatArray,
        via: FloatArray | None,
        payload_kg: float,
        load: LoadSpec | None,
    ) -> tuple[str, FloatArray]:
        """Cache key and the offset (shape (n,)) subtracted from the shift-invariant joints."""
        offset = np.where(self._shiftable, q_from, 0.0)
        rel = [np.round(q_from - offset, 7), np.round(q_to - offset, 7)]
        if via is not None:
            rel.append(np.round(np.atleast_2d(via) - offset, 7))
        load_key = None
        if load is not None:
            load_key = replace(load, surface_q=round(load.surface_q - offset[load.vertical], 7))
        text = repr(
            (
                self._fingerprint,
                self.method,
                self.verify,
                self.headroom,
                [r.tolist() for r in rel],
                round(payload_kg, 6),
                load_key,
            )
        )
        return hashlib.sha1(text.encode(), usedforsecurity=False).hexdigest()[:16], offset

    def plan(
        self,
        kind: str,
        label: str,
        q_from: FloatArray,
        q_to: FloatArray,
        payload_kg: float,
        via: FloatArray | None = None,
        load: LoadSpec | None = None,
    ) -> PlannedMove:
        """Plan (or reuse) the move ``q_from`` → ``q_to`` (shape (n,), m|rad)."""
        q_from = np.asarray(q_from, float)
        q_to = np.asarray(q_to, float)
        key, offset = self.key(q_from, q_to, via, payload_kg, load)
        hit = key in self._store
        if hit:
            self.hits += 1
            base = self._store[key]
        else:
            self.misses += 1
            t0 = time.perf_counter()
            base = _plan_move(
                self.arm,
                q_from - offset,
                q_to - offset,
                None if via is None else np.atleast_2d(via) - offset,
                self.method,
                payload_kg,
                self.verify,
                None if load is None else replace(load, surface_q=load.surface_q - offset[1]),
                self.headroom,
            )
            self.plan_time_s += time.perf_counter() - t0
            self._store[key] = base
        result = _shifted(base, offset) if np.any(offset != 0.0) else base
        return PlannedMove(kind, label, result, key, hit, payload_kg)


def _shift_invariant_joints(arm: ArmModel) -> list[bool]:
    # A continuous joint whose angle changes neither M(q) nor g(q) (last joint, inertia
    # symmetric about its axis, tool on the axis) can be shifted by any offset.
    out = [False] * arm.dof
    body = RigidBody(arm, payload_kg=0.0)
    q0 = np.array([0.5 * (j.lower.v + j.upper.v) if not j.continuous else 0.0 for j in arm.joints])
    for i, j in enumerate(arm.joints):
        if not j.continuous:
            continue
        q1 = q0.copy()
        q1[i] += 1.2345
        same = np.allclose(body.mass_matrix(q0), body.mass_matrix(q1), atol=1e-12) and np.allclose(
            body.gravity(q0), body.gravity(q1), atol=1e-12
        )
        out[i] = bool(same)
    return out


def _shifted(result: Any, offset: FloatArray) -> Any:
    tr = result.trajectory
    return replace(result, trajectory=replace(tr, q=tr.q + offset[None, :]))


def _plan_move(
    arm: ArmModel,
    q_from: FloatArray,
    q_to: FloatArray,
    via: FloatArray | None,
    method: str,
    payload_kg: float,
    verify: bool,
    load: LoadSpec | None,
    headroom: float,
) -> Any:
    try:
        from planner.trajectory import plan_move
    except ImportError as exc:  # the trajectory stage is part of the package; say so plainly
        raise PlannerError(f"planner.trajectory.plan_move is not available: {exc}") from exc
    kwargs: dict[str, Any] = {
        "via": via,
        "method": method,
        "payload_kg": payload_kg,
        "verify": verify,
        "voltage_headroom": headroom,
        "current_headroom": headroom,
    }
    params = inspect.signature(plan_move).parameters
    if load is not None and "external_load" in params:
        kwargs["external_load"] = load.external_load(arm.dof)
    return plan_move(arm, q_from, q_to, **{k: v for k, v in kwargs.items() if k in params})


# --------------------------------------------------------------------------- auger geometry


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
    body = RigidBody(arm, payload_kg=0.0)
    j1, j2 = arm.joints[0], arm.joints[1]

    def height(q2: float) -> float:
        return mount_height_m - float(
            body.p_tool_in_base_m(np.array([auger.drill_position_m, q2, 0.0]))[1]
        )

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


def check_auger_motor(arm: ArmModel, torque_Nm: float, thrust_N: float, where: str) -> None:
    """Refuse soil loads the spindle or vertical motor cannot overcome even at stall.

    The spindle needs τ/(n·Km) + friction/Km amperes at the motor; above the peak current the
    auger stalls however slowly it turns.

    Raises:
        InfeasibleError: constraint ``auger_torque`` or ``auger_thrust``, naming the point.
    """
    act = ActuatorSet(arm)
    for idx, need, what, unit in (
        (2, torque_Nm, "auger_torque", "N·m"),
        (1, thrust_N, "auger_thrust", "N"),
    ):
        motor_torque = need / (act.n[idx] * act.efficiency[idx]) + act.coulomb_pos_Nm[idx]
        # (the weight of the vertical axis helps the thrust; left out, to be conservative)
        current = motor_torque / act.Km[idx]
        if current > act.I_peak_A[idx]:
            raise InfeasibleError(
                what,
                where,
                f"the soil needs {need:g} {unit} on joint {arm.joints[idx].name}, i.e. "
                f"{current:.1f} A at its motor, above the {act.I_peak_A[idx]:g} A peak",
                "use a stronger motor (arm_overrides) or another point",
            )


@dataclass(frozen=True)
class CycleStep:
    """One move of a cycle in order."""

    move: PlannedMove


@dataclass(frozen=True)
class CycleResult:
    """The moves of one cycle (auger sample or ablation spot), in order.

    Attributes:
        moves: the planned moves.
        duration_s: sum of their durations (plus dwell for ablation), s.
        verified: every move verified.
        q_end: joint position at the end, shape (n,).
    """

    moves: tuple[PlannedMove, ...]
    duration_s: float
    verified: bool
    q_end: FloatArray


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
) -> CycleResult:
    """The auger cycle with tool ``slot`` (0-based) at one point; see the module docstring.

    Raises:
        InputError: depth beyond the arm's reach (``depth_m`` > ``geom.max_depth_m``).
        InfeasibleError: soil beyond the auger's motors.
    """
    if slot < 0 or slot >= len(geom.slots_m):
        raise InputError(f"tool slot {slot} does not exist; the fixture has {len(geom.slots_m)}")
    if depth_m > geom.max_depth_m + 1e-9:
        raise InputError(
            f"{where}: depth_m = {depth_m} m is beyond the arm's reach of "
            f"{geom.max_depth_m:.3f} m below the ground",
            "sample shallower (seed 8.1: 140 mm at most) or change mount.origin_m",
        )
    check_auger_motor(cache.arm, torque_Nm, thrust_N, where)
    q = np.array(geom.q_stow if q_start is None else q_start, float)
    th = q[2]
    s = geom.slots_m[slot]
    soil = auger.sample_mass_kg
    feed = 2.0 * math.pi / auger.pitch_m_per_rev  # spindle rad per m of depth
    moves: list[PlannedMove] = []

    def go(
        kind: str, label: str, q_to: FloatArray, payload: float, load: LoadSpec | None = None
    ) -> None:
        nonlocal q
        moves.append(cache.plan(kind, label, q, q_to, payload, load=load))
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
    go(
        "auger",
        f"drill {depth_m * 1000:.0f} mm",
        np.array([geom.drill_m, bottom, th_bottom]),
        0.0,
        load,
    )
    go(
        "retract",
        "retract with the sample",
        np.array([geom.drill_m, geom.travel_m, th_bottom]),
        soil,
    )
    go("arm_move", f"over liner {slot + 1}", np.array([s, geom.travel_m, th_bottom]), soil)
    go("deposit", f"into liner {slot + 1}", np.array([s, geom.threaded_m, th_bottom]), soil)
    th_off = th_bottom - geom.thread_rad
    go("thread_tool", f"unthread tool {slot + 1}", np.array([s, geom.engage_m, th_off]), 0.0)
    go("arm_move", "back to stow", np.array([geom.q_stow[0], geom.travel_m, th_off]), 0.0)
    dur = sum(m.duration_s for m in moves)
    return CycleResult(tuple(moves), dur, all(m.verified for m in moves), q)


# --------------------------------------------------------------------------- ablation


def solve_ik(arm: ArmModel, p_tool_in_base_m: FloatArray, q_seed: FloatArray) -> FloatArray:
    """Joint positions (shape (n,), m|rad) putting the tool tip on ``p_tool_in_base_m`` (3,), m.

    Of the solutions within the joint limits (both elbows for the trailer arm), the one closest
    to ``q_seed`` (shape (n,)).

    Raises:
        InputError: the point is outside the workspace or reachable only outside the limits.
    """
    from planner.dynamics.kinematics import inverse_kinematics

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


def plan_ablation_cycle_moves(
    cache: MoveCache,
    geom: AblationGeometry,
    dwell_s: float,
    safety: SafetySpec,
    contact_stiffness_N_per_m: float = 2.0e4,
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


def _hold_result(result: Any, dwell_s: float) -> Any:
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
