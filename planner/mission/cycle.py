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

import hashlib
import inspect
import math
import time
from collections.abc import Callable
from concurrent.futures import Executor, Future
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from planner.dynamics import ActuatorSet, RigidBody
from planner.errors import InfeasibleError, InputError, PlannerError
from planner.machines import ArmModel
from planner.mission.schema import AugerSpec, SafetySpec

if TYPE_CHECKING:  # at run time the trajectory stage is imported when a move is planned
    from planner.trajectory.result import MoveResult

__all__ = [
    "TRACE_BLOCK_S",
    "AblationGeometry",
    "AugerGeometry",
    "CycleResult",
    "DrillSteady",
    "LoadSpec",
    "MoveCache",
    "MoveRequest",
    "PendingMoves",
    "PlannedMove",
    "SimTrace",
    "ablation_cycle_requests",
    "assemble_cycle",
    "auger_cycle_requests",
    "auger_geometry",
    "check_auger_motor",
    "check_auger_point",
    "plan_ablation_cycle_moves",
    "plan_auger_cycle_moves",
    "solve_ik",
    "steady_drilling",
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
        """Joint-side forces the soil applies, N|N·m, positive along +q (the sim's contract).

        Both loads build up over the first 5 mm in the soil (the blade enters it) and oppose
        the motion: the torque the spindle's turning (smoothed over ±0.01 rad/s), the thrust
        only the vertical axis moving into the ground (the soil does not pull the tool down).
        """
        from planner.sim.arm import LoadTerm, TabulatedLoad

        ramp_m = 0.005
        v_eps, w_eps = 1e-4, 1e-2
        iv, isp, sign = self.vertical, self.spindle, self.down_sign
        # depth factor 0 at the surface → 1 at 5 mm in: piecewise linear in q[vertical]
        knots = (self.surface_q, self.surface_q + sign * ramp_m)
        values = (0.0, 1.0)
        if sign < 0.0:
            knots, values = (knots[1], knots[0]), (1.0, 0.0)
        # a TabulatedLoad (not a closure): the compiled simulator evaluates it itself
        thrust = LoadTerm(
            iv, -self.thrust_N, iv, knots, values, iv, v_eps, velocity_sense=float(sign)
        )
        spin = LoadTerm(isp, -self.torque_Nm, iv, knots, values, isp, w_eps)
        return TabulatedLoad(n, (thrust, spin))


@dataclass(frozen=True)
class SimTrace:
    """The simulated (verification) motor voltage and current of one move, downsampled.

    Each sample stands for a block of ``block_s`` of the 1 kHz simulation and holds the block's
    extreme: the voltage of largest magnitude (signed) and the largest |current| inside any
    control interval of the block (the quantity the verification checks against I_peak), so
    no peak is lost to the downsampling.

    Attributes:
        time_s: block start times from the move's start, shape (K,), s.
        voltage_V: terminal voltage the controller applied, shape (K, n), V.
        current_abs_A: largest |armature current|, shape (K, n), A.
        voltage_max_V, current_max_A: the motors' V_max and I_peak, shape (n,).
        voltage_plan_V, current_plan_A: the limits the plan was made to (less the headroom
            kept for the feedback), shape (n,).
        block_s: block length, s.
    """

    time_s: FloatArray
    voltage_V: FloatArray
    current_abs_A: FloatArray
    voltage_max_V: FloatArray
    current_max_A: FloatArray
    voltage_plan_V: FloatArray
    current_plan_A: FloatArray
    block_s: float


TRACE_BLOCK_S = 0.02
"""Block of the downsampled simulation traces, s (20 control ticks)."""


def _trace_of(sim: Any, result: Any, arm: ArmModel, block_s: float = TRACE_BLOCK_S) -> SimTrace:
    t = np.asarray(sim.time_s, float)
    V = np.asarray(sim.voltage_V, float)
    i_abs = np.asarray(
        getattr(sim, "current_abs_max_A", None)
        if getattr(sim, "current_abs_max_A", None) is not None
        else np.abs(sim.current_A),
        float,
    )
    dt = float(t[1] - t[0]) if t.size > 1 else block_s
    k = max(1, round(block_s / dt))
    starts = np.arange(0, t.size, k)
    idx = np.minimum(starts[:, None] + np.arange(k)[None, :], t.size - 1)  # (K, k)
    Vb = V[idx]  # (K, k, n)
    pick = np.argmax(np.abs(Vb), axis=1)  # (K, n)
    v_ext = np.take_along_axis(Vb, pick[:, None, :], axis=1)[:, 0, :]
    i_ext = np.max(i_abs[idx], axis=1)
    act = ActuatorSet(arm)
    return SimTrace(
        time_s=t[starts] - t[0],
        voltage_V=v_ext,
        current_abs_A=i_ext,
        voltage_max_V=act.V_max_V.copy(),
        current_max_A=act.I_peak_A.copy(),
        voltage_plan_V=np.asarray(result.voltage_limit_V, float),
        current_plan_A=np.asarray(result.current_limit_A, float),
        block_s=k * dt,
    )


@dataclass(frozen=True)
class MoveRequest:
    """One arm move a cycle needs (before it is planned).

    Attributes:
        kind: timeline activity kind; label: what it does.
        q_from, q_to: joint positions, shape (n,), m|rad.
        payload_kg: payload at the tool, kg.
        load: soil loads (drilling only).
    """

    kind: str
    label: str
    q_from: FloatArray
    q_to: FloatArray
    payload_kg: float
    load: LoadSpec | None = None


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
        simulation: the verification's simulated voltages and currents (None when not
            simulated).
    """

    kind: str
    label: str
    result: MoveResult
    cache_key: str
    cache_hit: bool
    payload_kg: float
    contact: dict[str, float] = field(default_factory=dict)
    simulation: SimTrace | None = None

    @property
    def duration_s(self) -> float:
        """Duration, s."""
        return float(self.result.duration_s)

    @property
    def verified(self) -> bool:
        """Verified by forward simulation."""
        return bool(self.result.verified) and not self.contact.get("violated", 0.0)


@dataclass(frozen=True)
class _ErrorInfo:
    """A planner error carried back from a worker process (its class, attributes, text)."""

    cls: type[PlannerError]
    state: dict[str, Any]
    text: str

    @classmethod
    def of(cls, exc: PlannerError) -> _ErrorInfo:
        return cls(type(exc), dict(exc.__dict__), str(exc))

    def rebuild(self) -> PlannerError:
        exc = self.cls.__new__(self.cls)
        Exception.__init__(exc, self.text)
        exc.__dict__.update(self.state)
        return exc


@dataclass(frozen=True)
class _Entry:
    """A planned move in the cache: the result at the canonical start, or the error; the wall
    and CPU time planning it took (in whichever process planned it), s."""

    result: Any
    simulation: SimTrace | None
    error: _ErrorInfo | None
    plan_time_s: float
    cpu_time_s: float = 0.0


MoveStore = dict[str, _Entry]
"""A move cache's content (keep one across plans to reuse moves: ``plan_mission(move_store=)``)."""


@dataclass(frozen=True)
class _MoveJob:
    """Everything ``plan_move`` needs for one distinct move (picklable: runs in workers)."""

    key: str
    arm: ArmModel
    q_from: FloatArray
    q_to: FloatArray
    via: FloatArray | None
    payload_kg: float
    load: LoadSpec | None
    method: str
    verify: bool
    headroom: float

    @property
    def cost_s(self) -> float:
        """A rough cost for ordering the jobs, longest first (longest spindle turn / stroke)."""
        return float(np.max(np.abs(self.q_to - self.q_from)))


def _run_job(job: _MoveJob) -> _Entry:
    """Plan one distinct move (in this process or a worker): the result, its simulated traces,
    or the planner error it raised."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        res = _plan_move(
            job.arm,
            job.q_from,
            job.q_to,
            job.via,
            job.method,
            job.payload_kg,
            job.verify,
            job.load,
            job.headroom,
        )
    except PlannerError as exc:
        err = _ErrorInfo.of(exc)
        return _Entry(None, None, err, time.perf_counter() - t0, time.process_time() - c0)
    # the verification's run of the plan itself (MoveResult.simulation), downsampled; the full
    # run is dropped from the cached result (it would travel back from the worker processes)
    sim = getattr(res, "simulation", None)
    trace = _trace_of(sim, res, job.arm) if sim is not None else None
    if sim is not None:
        res = replace(res, simulation=None)
    return _Entry(res, trace, None, time.perf_counter() - t0, time.process_time() - c0)


@dataclass
class PendingMoves:
    """Moves being planned in worker processes (:meth:`MoveCache.submit`), by key."""

    futures: dict[str, Future[_Entry]]
    jobs: dict[str, _MoveJob]


@dataclass
class MoveCache:
    """Plans arm moves once per (machine, start, goal, via, payload, load, method).

    Moves that differ only by an offset of a joint the dynamics do not depend on are the same
    move, shifted: the spindle's angle (continuous, symmetric about its axis: any offset), and
    a prismatic joint that neither the mass matrix nor gravity depends on (the auger arm's
    horizontal axis) while it stands still during the move (so the same vertical move at
    every tool slot of the fixture is planned once, at the joint's lower limit, the most
    demanding place for its end-stop check). Both are found numerically from the model.

    Args:
        arm: the arm.
        method: ``"toppra"`` or ``"ocp"``.
        verify: simulate each new move.
        headroom: fraction of V_max and I_peak kept free for the feedback controller.
        store: the cache's content; pass the same dict to several caches (plans) to reuse
            moves across them (keys include the arm model and the settings).
    """

    arm: ArmModel
    method: str = "toppra"
    verify: bool = True
    headroom: float = 0.1
    hits: int = 0
    misses: int = 0
    plan_time_s: float = 0.0
    cpu_time_s: float = 0.0
    store: MoveStore = field(default_factory=dict)
    _fingerprint: str = ""
    _free: list[str] = field(default_factory=list)
    _lower: FloatArray = field(default_factory=lambda: np.zeros(0))
    _fresh: set[str] = field(default_factory=set)

    def __post_init__(self) -> None:
        self._fingerprint = hashlib.sha1(
            self.arm.model_dump_json().encode(), usedforsecurity=False
        ).hexdigest()[:12]
        self._free = _shift_invariant_joints(self.arm)
        self._lower = np.array([j.lower.v for j in self.arm.joints], float)

    def _canonical(
        self, q_from: FloatArray, q_to: FloatArray, via: FloatArray | None
    ) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray]:
        """(q_from, q_to, via) moved to the canonical place, and the offset (n,) to add back."""
        off = np.zeros(q_from.size)
        a, b = q_from.copy(), q_to.copy()
        v = None if via is None else np.atleast_2d(via).astype(float)
        for j, kind in enumerate(self._free):
            if kind == "any":
                off[j] = q_from[j]
            elif kind == "stationary" and abs(q_to[j] - q_from[j]) <= 1e-12:
                if v is not None and np.any(np.abs(v[:, j] - q_from[j]) > 1e-12):
                    continue
                off[j] = q_from[j] - self._lower[j]
            else:
                continue
            a[j] -= off[j]
            b[j] -= off[j]
            if v is not None:
                v[:, j] -= off[j]
            if kind == "stationary":  # exactly at the limit, not an ulp outside it
                a[j] = b[j] = self._lower[j]
                if v is not None:
                    v[:, j] = self._lower[j]
        return a, b, v, off

    def key(
        self,
        q_from: FloatArray,
        q_to: FloatArray,
        via: FloatArray | None,
        payload_kg: float,
        load: LoadSpec | None,
    ) -> tuple[str, FloatArray]:
        """Cache key and the offset (shape (n,)) subtracted from the shift-invariant joints."""
        a, b, v, offset = self._canonical(np.asarray(q_from, float), np.asarray(q_to, float), via)
        rel = [np.round(a, 7), np.round(b, 7)]
        if v is not None:
            rel.append(np.round(v, 7))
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

    def _jobs(self, requests: list[MoveRequest]) -> list[_MoveJob]:
        """The distinct moves of ``requests`` not in the cache yet, longest first."""
        jobs: dict[str, _MoveJob] = {}
        for r in requests:
            q_from, q_to = np.asarray(r.q_from, float), np.asarray(r.q_to, float)
            key, offset = self.key(q_from, q_to, None, r.payload_kg, r.load)
            if key in self.store or key in jobs:
                continue
            a, b, _, _ = self._canonical(q_from, q_to, None)
            load = None
            if r.load is not None:
                load = replace(r.load, surface_q=r.load.surface_q - offset[r.load.vertical])
            jobs[key] = _MoveJob(
                key, self.arm, a, b, None, r.payload_kg, load, self.method, self.verify,
                self.headroom,
            )  # fmt: skip
        return sorted(jobs.values(), key=lambda j: (-j.cost_s, j.key))

    def new_keys(self, requests: list[MoveRequest]) -> set[str]:
        """Keys of the distinct moves of ``requests`` that the cache does not hold yet."""
        return {job.key for job in self._jobs(requests)}

    def _put(self, key: str, entry: _Entry) -> None:
        self.store[key] = entry
        self._fresh.add(key)
        self.plan_time_s += entry.plan_time_s
        self.cpu_time_s += entry.cpu_time_s

    def prefetch(self, requests: list[MoveRequest], pool: Executor | None = None) -> None:
        """Plan every distinct move of ``requests`` not yet in the cache (in ``pool``'s
        workers when given: each move is planned alone, so the results do not depend on
        which worker planned it or in what order)."""
        self.collect(self.submit(requests, pool))

    def submit(self, requests: list[MoveRequest], pool: Executor | None = None) -> PendingMoves:
        """Start planning the distinct new moves of ``requests`` in ``pool`` and return at
        once (without a pool: plan them now); :meth:`collect` waits for them."""
        jobs = self._jobs(requests)
        if pool is None or len(jobs) < 2:
            for job in jobs:
                self._put(job.key, _run_job(job))
            return PendingMoves({}, {})
        return PendingMoves(
            {job.key: pool.submit(_run_job, job) for job in jobs}, {job.key: job for job in jobs}
        )

    def collect(self, pending: PendingMoves) -> None:
        """Wait for the moves of :meth:`submit` and store them.

        This process works too: the moves no worker has started yet are taken back from the
        pool's queue (the shortest first: the pool took the longest first) and planned here.
        """
        for key, fut in reversed(pending.futures.items()):
            if fut.cancel():
                self._put(key, _run_job(pending.jobs[key]))
        for key, fut in pending.futures.items():
            if not fut.cancelled():
                self._put(key, fut.result())
        pending.futures.clear()
        pending.jobs.clear()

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
        """Plan (or reuse) the move ``q_from`` → ``q_to`` (shape (n,), m|rad).

        Raises:
            PlannerError: the one ``plan_move`` raised for this move (e.g. InfeasibleError).
        """
        q_from = np.asarray(q_from, float)
        q_to = np.asarray(q_to, float)
        key, offset = self.key(q_from, q_to, via, payload_kg, load)
        if key not in self.store:
            a, b, v, _ = self._canonical(q_from, q_to, via)
            lo = None if load is None else replace(
                load, surface_q=load.surface_q - offset[load.vertical]
            )  # fmt: skip
            job = _MoveJob(
                key, self.arm, a, b, v, payload_kg, lo, self.method, self.verify, self.headroom
            )
            self._put(key, _run_job(job))
        entry = self.store[key]
        hit = key not in self._fresh
        self._fresh.discard(key)
        if hit:
            self.hits += 1
        else:
            self.misses += 1
        if entry.error is not None:
            raise entry.error.rebuild()
        base = entry.result
        result = _shifted(base, offset) if np.any(offset != 0.0) else base
        return PlannedMove(kind, label, result, key, hit, payload_kg, simulation=entry.simulation)

    def plan_request(self, request: MoveRequest) -> PlannedMove:
        """:meth:`plan` of a :class:`MoveRequest`."""
        r = request
        return self.plan(r.kind, r.label, r.q_from, r.q_to, r.payload_kg, load=r.load)


def _shift_invariant_joints(arm: ArmModel) -> list[str]:
    """Per joint: ``"any"`` (continuous, M and g independent of it: any offset), ``"stationary"``
    (M and g independent of it and no gravity along it: shiftable while it stands still) or
    ``""`` (the dynamics depend on it)."""
    out = [""] * arm.dof
    body = RigidBody(arm, payload_kg=0.0)
    lo = np.array([j.lower.v for j in arm.joints])
    hi = np.array([j.upper.v for j in arm.joints])
    cont = np.array([j.continuous for j in arm.joints])
    bases = [np.where(cont, 0.0, lo + f * (hi - lo)) + np.where(cont, f, 0.0) for f in (0.3, 0.6)]
    for i, j in enumerate(arm.joints):
        same = True
        zero_gravity = True
        for q0 in bases:
            q1 = q0.copy()
            q1[i] += 1.2345 if j.continuous else 0.37 * (hi[i] - lo[i])
            same = same and bool(
                np.allclose(body.mass_matrix(q0), body.mass_matrix(q1), atol=1e-12)
                and np.allclose(body.gravity(q0), body.gravity(q1), atol=1e-12)
            )
            zero_gravity = zero_gravity and abs(float(body.gravity(q0)[i])) < 1e-12
        if same and j.continuous:
            out[i] = "any"
        elif same and zero_gravity:
            out[i] = "stationary"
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


@dataclass(frozen=True)
class DrillSteady:
    """Steady drilling in the soil from the DC-motor equations (closed form, no simulation).

    With the spindle turning at ω and the vertical axis feeding pitch/(2π) m per rad, each
    motor needs i = (τ_joint/(n·η) + friction(n·q̇))/Km and V = Ra·i + Kb·n·q̇ (the inverse
    actuator model at constant speed, τ_joint from the rigid body with the soil's loads). The
    fastest steady drilling is the largest ω at which every joint stays within its planning
    limits: the no-load (rated) speed, or the voltage limit — then the speed falls as the soil
    torque grows (speed under load, ω = (V_lim − Ra·i(τ)) / (Kb·n)).

    Attributes:
        spindle_speed_rad_per_s: steady spindle speed in the soil, rad/s (joint side).
        feed_m_per_s: the vertical axis' speed into the soil, m/s.
        binding: ``"speed"`` or ``"voltage"``, and ``binding_joint`` the joint.
        spindle_current_A: the spindle motor's current in the soil, A.
        current_A, voltage_V: motor current and voltage per joint at that speed, shape (n,).
        current_limit_A, voltage_limit_V: the planning limits (headroom and feedback reserve
            taken off), shape (n,).
        max_torque_Nm: the largest soil torque the spindle can drill against at all (its
            current limit, with the thrust as given), N·m.
    """

    spindle_speed_rad_per_s: float
    feed_m_per_s: float
    binding: str
    binding_joint: str
    spindle_current_A: float
    current_A: FloatArray
    voltage_V: FloatArray
    current_limit_A: FloatArray
    voltage_limit_V: FloatArray
    max_torque_Nm: float


def steady_drilling(
    arm: ArmModel,
    load: LoadSpec,
    q_in_soil: FloatArray,
    dq_per_spindle_rad: FloatArray,
    headroom: float,
    payload_kg: float = 0.0,
) -> DrillSteady:
    """The steady drilling speed under ``load`` (see :class:`DrillSteady`).

    Args:
        q_in_soil: a configuration with the tip deeper than the loads' 5 mm ramp, (n,), m|rad.
        dq_per_spindle_rad: direction of the drill move per spindle radian, (n,) (the
            spindle's entry is 1; the vertical axis' −pitch/(2π)).
        headroom: fraction of V_max and I_peak kept free for the feedback (as the planner).

    Raises:
        InfeasibleError: ``auger_torque`` / ``auger_thrust`` when the spindle / vertical motor
            cannot turn / feed against the soil within its planning current or voltage limit.
    """
    from planner.trajectory import PlanningLimits
    from planner.trajectory.verify import feedback_reserve_A

    act = ActuatorSet(arm)
    body = RigidBody(arm, payload_kg=payload_kg)
    q = np.asarray(q_in_soil, float)
    d = np.asarray(dq_per_spindle_rad, float)
    reserve = feedback_reserve_A(arm, None, q[None, :], payload_kg)
    lim = PlanningLimits.from_actuators(act, headroom, headroom, feedback_current_A=reserve)
    ext = load.external_load(arm.dof)
    isp, ivt = load.spindle, load.vertical

    def state(w: float) -> tuple[FloatArray, FloatArray]:
        qd = d * w
        tau = body.rnea(q, qd, np.zeros_like(q)) - ext(0.0, q, qd)
        st = act.voltage_for(qd[None, :], np.zeros((1, q.size)), tau[None, :])
        return st.voltage_V[0], st.current_A[0]

    moving = np.abs(d) > 0.0
    w_speed = float(np.min(lim.speed[moving] / np.abs(d[moving])))

    def fits(w: float) -> bool:
        v, _ = state(w)
        return bool(np.all(np.abs(v[moving]) <= lim.voltage_V[moving] + 1e-12))

    # current at a crawl (5 % of the rated speed, where the loads' smoothing of the sense of
    # motion has saturated): the soil's share of it does not depend on the speed
    v0, i0 = state(0.05 * w_speed)
    names = [j.name for j in arm.joints]
    # max torque: i is affine in the soil torque (τ/(n·η·Km) per N·m)
    per_Nm = 1.0 / (act.n[isp] * act.efficiency[isp] * act.Km[isp])
    max_torque = load.torque_Nm + (lim.current_A[isp] - abs(i0[isp])) / per_Nm
    for idx, what, need, unit in (
        (isp, "auger_torque", load.torque_Nm, "N·m"),
        (ivt, "auger_thrust", load.thrust_N, "N"),
    ):
        over_i = abs(i0[idx]) > lim.current_A[idx]
        over_v = abs(v0[idx]) > lim.voltage_V[idx]
        if over_i or over_v:
            lack = (
                f"{abs(i0[idx]):.1f} A at its motor, above the planning limit "
                f"{lim.current_A[idx]:.1f} A (I_peak {act.I_peak_A[idx]:g} A less headroom "
                "and feedback reserve)"
                if over_i
                else f"{abs(v0[idx]):.1f} V even at a crawl, above the {lim.voltage_V[idx]:.1f} V "
                "limit"
            )
            extra = f"; the spindle drills at most {max_torque:.1f} N·m" if idx == isp else ""
            raise InfeasibleError(
                what,
                "",
                f"the soil needs {need:g} {unit} on joint {names[idx]}, i.e. {lack}{extra}",
                "use a stronger motor or gear (machines.arm_overrides), or another point",
            )
    if fits(w_speed):
        w, binding, bj = w_speed, "speed", names[int(np.argmin(
            np.where(moving, lim.speed / np.maximum(np.abs(d), 1e-300), np.inf)
        ))]  # fmt: skip
    else:
        lo_w, hi_w = 0.0, w_speed
        for _ in range(60):  # V is affine in ω piecewise: bisection to 1e-18 of the range
            mid = 0.5 * (lo_w + hi_w)
            lo_w, hi_w = (mid, hi_w) if fits(mid) else (lo_w, mid)
        w = lo_w
        v, _ = state(w)
        ratio = np.where(moving, np.abs(v) / lim.voltage_V, -np.inf)
        binding, bj = "voltage", names[int(np.argmax(ratio))]
    v, i = state(w)
    return DrillSteady(
        spindle_speed_rad_per_s=float(w),
        feed_m_per_s=float(abs(d[ivt]) * w),
        binding=binding,
        binding_joint=bj,
        spindle_current_A=float(abs(i[isp])),
        current_A=i,
        voltage_V=v,
        current_limit_A=np.asarray(lim.current_A, float),
        voltage_limit_V=np.asarray(lim.voltage_V, float),
        max_torque_Nm=float(max_torque),
    )


@dataclass(frozen=True)
class CycleResult:
    """The moves of one cycle (auger sample or ablation spot), in order.

    Attributes:
        moves: the planned moves.
        duration_s: sum of their durations (plus dwell for ablation), s.
        verified: every move verified.
        q_end: joint position at the end, shape (n,).
        drill: auger cycles: the steady drilling in the point's soil (closed form).
    """

    moves: tuple[PlannedMove, ...]
    duration_s: float
    verified: bool
    q_end: FloatArray
    drill: DrillSteady | None = None


def check_auger_motor(
    arm: ArmModel,
    geom: AugerGeometry,
    auger: AugerSpec,
    torque_Nm: float,
    thrust_N: float,
    headroom: float,
    where: str,
) -> DrillSteady:
    """The steady drilling of this soil (:func:`steady_drilling`), refusing soil the motors
    cannot drill within the limits the planner plans to.

    Raises:
        InfeasibleError: constraint ``auger_torque`` or ``auger_thrust`` at ``where``.
    """
    load = LoadSpec(torque_Nm, thrust_N, geom.surface_q2_m)
    below = 0.01 / geom.height_per_q2  # 10 mm deep: past the loads' 5 mm ramp
    q_soil = np.array([geom.drill_m, geom.surface_q2_m - below, 0.0])
    per_rad = auger.pitch_m_per_rev / (2.0 * math.pi) / geom.height_per_q2
    try:
        return steady_drilling(arm, load, q_soil, np.array([0.0, -per_rad, 1.0]), headroom)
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


def assemble_cycle(
    cache: MoveCache, requests: list[MoveRequest], drill: DrillSteady | None = None
) -> CycleResult:
    """The cycle of ``requests`` from the cache (planning any move it does not hold yet)."""
    moves = [cache.plan_request(r) for r in requests]
    dur = sum(m.duration_s for m in moves)
    q_end = np.asarray(requests[-1].q_to, float)
    return CycleResult(tuple(moves), dur, all(m.verified for m in moves), q_end, drill)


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
