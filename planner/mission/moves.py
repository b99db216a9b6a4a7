"""Arm moves of a mission, each planned once: requests, the move cache, planned moves.

A cycle (:mod:`planner.mission.cycle`, :mod:`planner.mission.ablation`) is first listed as
:class:`MoveRequest` s; the distinct new moves can then be planned in worker processes
(:meth:`MoveCache.submit`), each alone, so the plan does not depend on how.

Moves that are identical (same machine, start, goal, load, payload, method) are planned once.
The spindle of the auger arm is a continuous joint at the end of the chain whose angle does not
enter the dynamics (checked numerically), so moves that differ only by a whole offset of the
spindle angle are the same move, shifted; so are the vertical moves at the three tool slots
(the horizontal axis stands still and the dynamics do not depend on it).
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable
from concurrent.futures import Executor, Future
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import NDArray

from planner.dynamics import ActuatorSet, RigidBody
from planner.errors import PlannerError
from planner.machines import ArmModel
from planner.mission.drilling import DrillSteady, LoadSpec
from planner.trajectory.result import MoveResult

if TYPE_CHECKING:  # at run time the planner and simulator load when a move is planned
    from planner.trajectory.verify import SimResult

__all__ = [
    "TRACE_BLOCK_S",
    "CycleResult",
    "HoldSpec",
    "KeptEntry",
    "MoveCache",
    "MoveKeeper",
    "MoveRequest",
    "MoveStore",
    "PendingMoves",
    "PlannedMove",
    "SimTrace",
    "assemble_cycle",
    "trace_of",
]

FloatArray = NDArray[np.float64]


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


def trace_of(
    sim: SimResult, result: MoveResult, arm: ArmModel, block_s: float = TRACE_BLOCK_S
) -> SimTrace:
    """The downsampled trace of the simulated run ``sim`` of the move ``result``."""
    t = np.asarray(sim.time_s, float)
    V = np.asarray(sim.voltage_V, float)
    i_abs = np.asarray(sim.current_abs_max_A, float)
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
class HoldSpec:
    """A hold in contact with the ground (the ablation dwell; hashable: part of the cache key).

    Attributes:
        dwell_s: time in contact at the target force, s.
        target_force_N, max_force_N: force aimed for and its bound, N.
        stiffness_N_per_m: the ground's stiffness, N/m.
    """

    dwell_s: float
    target_force_N: float
    max_force_N: float
    stiffness_N_per_m: float


@dataclass(frozen=True)
class MoveRequest:
    """One arm move a cycle needs (before it is planned).

    Attributes:
        kind: timeline activity kind; label: what it does.
        q_from, q_to: joint positions, shape (n,), m|rad. For a hold: q_to the contact pose
            and q_from the pose the approach came from (it gives the ground's normal).
        payload_kg: payload at the tool, kg.
        load: soil loads (drilling only).
        hold: a hold in contact at q_to (:func:`planner.trajectory.contact.plan_contact_hold`)
            instead of a move.
    """

    kind: str
    label: str
    q_from: FloatArray
    q_to: FloatArray
    payload_kg: float
    load: LoadSpec | None = None
    hold: HoldSpec | None = None


@dataclass(frozen=True)
class PlannedMove:
    """One arm move of a plan.

    Attributes:
        kind: timeline activity kind (``arm_move``, ``thread_tool``, ``auger``, ``retract``,
            ``deposit``, ``ablation``).
        label: what it does, for people.
        result: the trajectory result, shifted to this move's start when reused.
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
    state: dict[str, object]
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

    result: MoveResult | None
    simulation: SimTrace | None
    error: _ErrorInfo | None
    plan_time_s: float
    cpu_time_s: float = 0.0
    contact: dict[str, float] = field(default_factory=dict)


MoveStore = dict[str, _Entry]
"""A move cache's content (keep one across plans to reuse moves: ``plan_mission(move_store=)``)."""

KeptEntry = _Entry
"""What a :class:`MoveKeeper` keeps of a move: its result or error, as the cache stores it."""


class MoveKeeper(Protocol):
    """Moves kept between processes (:class:`~planner.mission.kept_moves.KeptMoves`): a move
    the cache does not hold is looked for there before it is planned, and a planned one is
    given to it."""

    def load(self, key: str) -> KeptEntry | None:
        """The kept move ``key``, or None."""
        ...

    def save(self, key: str, entry: KeptEntry) -> bool:
        """Keep the move ``key``; returns whether it was kept."""
        ...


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
    hold: HoldSpec | None = None

    @property
    def cost_s(self) -> float:
        """A rough cost for ordering the jobs, longest first (longest spindle turn / stroke;
        a hold: its dwell, simulated with the Python engine)."""
        if self.hold is not None:
            return 100.0 * self.hold.dwell_s
        return float(np.max(np.abs(self.q_to - self.q_from)))


def _run_job(job: _MoveJob) -> _Entry:
    """Plan one distinct move (in this process or a worker): the result, its simulated traces,
    or the planner error it raised."""
    t0, c0 = time.perf_counter(), time.process_time()
    contact: dict[str, float] = {}
    try:
        if job.hold is not None:
            h = job.hold
            from planner.trajectory.contact import plan_contact_hold

            held = plan_contact_hold(
                job.arm,
                job.q_to,
                job.q_from,
                h.dwell_s,
                h.target_force_N,
                h.max_force_N,
                h.stiffness_N_per_m,
                payload_kg=job.payload_kg,
                verify=job.verify,
                headroom=job.headroom,
            )
            res, contact = held.result, held.to_json()
        else:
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
    sim = res.simulation
    trace = trace_of(sim, res, job.arm) if sim is not None else None
    if sim is not None:
        res = replace(res, simulation=None)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return _Entry(res, trace, None, wall, cpu, contact)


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
        drilling: the steady drilling of ``arm`` already computed, by its inputs (auger
            pitch, headroom, drill and surface positions, soil torque and thrust), so a plan
            computes it once per soil (:func:`~planner.mission.jobs.cycle_job`).
        store: the cache's content; pass the same dict to several caches (plans) to reuse
            moves across them (keys include the arm model and the settings).
        keeper: moves kept on disk (None: none): a move not in ``store`` is loaded from it
            rather than planned, and every move planned is given to it. A loaded move counts
            as planned by this cache (a miss, with no planning time).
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
    drilling: dict[tuple[float, ...], DrillSteady] = field(default_factory=dict)
    keeper: MoveKeeper | None = None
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
        hold: HoldSpec | None = None,
    ) -> tuple[str, FloatArray]:
        """Cache key and the offset (shape (n,)) subtracted from the shift-invariant joints."""
        a, b, v, offset = self._canonical(np.asarray(q_from, float), np.asarray(q_to, float), via)
        rel = [np.round(a, 7), np.round(b, 7)]
        if v is not None:
            rel.append(np.round(v, 7))
        load_key = None
        if load is not None:
            load_key = replace(load, surface_q=round(load.surface_q - offset[load.vertical], 7))
        parts: tuple[object, ...] = (
            self._fingerprint,
            self.method,
            self.verify,
            self.headroom,
            [r.tolist() for r in rel],
            round(payload_kg, 6),
            load_key,
        )
        text = repr(parts if hold is None else (*parts, hold))
        return hashlib.sha1(text.encode(), usedforsecurity=False).hexdigest()[:16], offset

    def _jobs(self, requests: list[MoveRequest]) -> list[_MoveJob]:
        """The distinct moves of ``requests`` not in the cache yet, longest first."""
        jobs: dict[str, _MoveJob] = {}
        for r in requests:
            q_from, q_to = np.asarray(r.q_from, float), np.asarray(r.q_to, float)
            key, offset = self.key(q_from, q_to, None, r.payload_kg, r.load, r.hold)
            if key in self.store or key in jobs or self._kept(key):
                continue
            a, b, _, _ = self._canonical(q_from, q_to, None)
            load = None
            if r.load is not None:
                load = replace(r.load, surface_q=r.load.surface_q - offset[r.load.vertical])
            jobs[key] = _MoveJob(
                key, self.arm, a, b, None, r.payload_kg, load, self.method, self.verify,
                self.headroom, r.hold,
            )  # fmt: skip
        return sorted(jobs.values(), key=lambda j: (-j.cost_s, j.key))

    def new_keys(self, requests: list[MoveRequest]) -> set[str]:
        """Keys of the distinct moves of ``requests`` that the cache does not hold yet."""
        return {job.key for job in self._jobs(requests)}

    def _kept(self, key: str) -> bool:
        """Load the move ``key`` from the keeper into the cache; whether it was there."""
        entry = None if self.keeper is None else self.keeper.load(key)
        if entry is None:
            return False
        self.store[key] = entry
        self._fresh.add(key)
        return True

    def _put(self, key: str, entry: _Entry) -> None:
        if self.keeper is not None:
            self.keeper.save(key, entry)
        self.store[key] = entry
        self._fresh.add(key)
        self.plan_time_s += entry.plan_time_s
        self.cpu_time_s += entry.cpu_time_s

    def prefetch(self, requests: list[MoveRequest], pool: Executor | None = None) -> None:
        """Plan every distinct move of ``requests`` not yet in the cache (in ``pool``'s
        workers when given: each move is planned alone, so the results do not depend on
        which worker planned it or in what order)."""
        self.collect(self.submit(requests, pool))

    def submit(
        self,
        requests: list[MoveRequest],
        pool: Executor | None = None,
        progress: Callable[[int, int], None] | None = None,
        pending: PendingMoves | None = None,
    ) -> PendingMoves:
        """Start planning the distinct new moves of ``requests`` in ``pool`` and return at
        once (without a pool: plan them now, calling ``progress(done, total)`` as each one is
        planned); :meth:`collect` waits for them.

        ``pending``: moves submitted earlier and not collected yet; the new ones are added to
        it (those it holds already are not submitted again) and it is returned.
        """
        out = PendingMoves({}, {}) if pending is None else pending
        jobs = [job for job in self._jobs(requests) if job.key not in out.jobs]
        if pool is None or (len(jobs) < 2 and not out.futures):
            for k, job in enumerate(jobs):
                self._put(job.key, _run_job(job))
                if progress is not None:
                    progress(k + 1, len(jobs))
            return out
        for job in jobs:
            out.futures[job.key] = pool.submit(_run_job, job)
            out.jobs[job.key] = job
        return out

    def collect(
        self, pending: PendingMoves, progress: Callable[[int, int], None] | None = None
    ) -> None:
        """Wait for the moves of :meth:`submit` and store them, calling ``progress(done,
        total)`` as each one is stored (moves already finished first).

        This process works too: the moves no worker has started yet are taken back from the
        pool's queue (the shortest first: the pool took the longest first) and planned here.
        """
        total = len(pending.futures)
        done = 0

        def stored(key: str, entry: _Entry) -> None:
            nonlocal done
            self._put(key, entry)
            done += 1
            if progress is not None:
                progress(done, total)

        for key, fut in list(pending.futures.items()):
            if fut.done() and not fut.cancelled():
                stored(key, fut.result())
                del pending.futures[key]
        for key, fut in reversed(pending.futures.items()):
            if fut.cancel():
                stored(key, _run_job(pending.jobs[key]))
        for key, fut in pending.futures.items():
            if not fut.cancelled():
                stored(key, fut.result())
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
        hold: HoldSpec | None = None,
    ) -> PlannedMove:
        """Plan (or reuse) the move ``q_from`` → ``q_to`` (shape (n,), m|rad), or with ``hold``
        the hold in contact at ``q_to`` (approached from ``q_from``).

        Raises:
            PlannerError: the one ``plan_move`` raised for this move (e.g. InfeasibleError).
        """
        q_from = np.asarray(q_from, float)
        q_to = np.asarray(q_to, float)
        key, offset = self.key(q_from, q_to, via, payload_kg, load, hold)
        if key not in self.store and not self._kept(key):
            a, b, v, _ = self._canonical(q_from, q_to, via)
            lo = None if load is None else replace(
                load, surface_q=load.surface_q - offset[load.vertical]
            )  # fmt: skip
            job = _MoveJob(
                key, self.arm, a, b, v, payload_kg, lo, self.method, self.verify, self.headroom,
                hold,
            )  # fmt: skip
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
        assert base is not None  # an entry holds a result or an error
        result = _shifted(base, offset) if np.any(offset != 0.0) else base
        return PlannedMove(
            kind, label, result, key, hit, payload_kg, dict(entry.contact), entry.simulation
        )

    def plan_request(self, request: MoveRequest) -> PlannedMove:
        """:meth:`plan` of a :class:`MoveRequest`."""
        r = request
        return self.plan(r.kind, r.label, r.q_from, r.q_to, r.payload_kg, load=r.load, hold=r.hold)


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


def _shifted(result: MoveResult, offset: FloatArray) -> MoveResult:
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
) -> MoveResult:
    from planner.trajectory.api import plan_move

    return plan_move(
        arm,
        q_from,
        q_to,
        via=via,
        method=method,
        payload_kg=payload_kg,
        verify=verify,
        external_load=None if load is None else load.external_load(arm.dof),
        voltage_headroom=headroom,
        current_headroom=headroom,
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


def assemble_cycle(
    cache: MoveCache, requests: list[MoveRequest], drill: DrillSteady | None = None
) -> CycleResult:
    """The cycle of ``requests`` from the cache (planning any move it does not hold yet)."""
    moves = [cache.plan_request(r) for r in requests]
    dur = sum(m.duration_s for m in moves)
    q_end = np.asarray(requests[-1].q_to, float)
    return CycleResult(tuple(moves), dur, all(m.verified for m in moves), q_end, drill)
