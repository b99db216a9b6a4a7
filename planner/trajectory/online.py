"""Online jerk-limited motion with ruckig, with limits derived from the motor model.

:class:`OnlineMotion` is the library call a 1 kHz controller makes: from the current state (q,
q̇, q̈) to a target state it returns the next set point of a time-optimal jerk-limited motion
(ruckig), whose per-joint velocity, acceleration and jerk limits come from the DC-motor model at
the current configuration rather than from a data sheet.

Limits (per joint i, at the motor, k = Ra/Km, V_b = (1 − margin)·V_max, I_b likewise).
The terminal voltage is ``V = k·(Jᵢ·n·q̈ + g_m + η_f(θ̇m) + E) + Kb·n·q̇`` with Jᵢ = Jm + Mᵢᵢ(q)/(n²η),
g_m the gravity torque at the motor, and E the torque of the other joints' motion through the
mass matrix and the Coriolis/centrifugal terms, bounded by
``(Σ_{j≠i}|Mᵢⱼ|·a_j + Σ_jk|Cᵢⱼₖ|·v_j·v_k)/(n·η)`` over the limit box. Over the whole box
``|q̇| ≤ v, |q̈| ≤ a`` V is largest when the joint accelerates at its top speed, so for each sense
of motion (gravity makes them differ) we require that corner to be within V_b and I_b:

- the voltage left after gravity, Coulomb friction and E, ``W = V_b − k·(g_m + c + E)``, is
  split: a fraction ``speed_fraction`` pays the back-EMF and viscous drop at the speed limit
  (capped at the no-load speed), the rest the acceleration ``k·Jᵢ·n·a``; the acceleration is
  also capped by the peak current. So the acceleration limit is the torque the motor still has
  at the speed limit under V_max and I_peak after gravity and friction — valid at any speed the
  plan reaches, not only at the current one;
- E depends on the other joints' limits: one pass with E = 0, then one with E from the first
  pass's (larger) limits, which bounds it for the second pass's (smaller) ones.
- jerk: ``a / t_ramp`` with ``t_ramp = max(τ_mech, La/Ra, 4/rate_hz)``, τ_mech = Jᵢ·Ra/(Km·Kb)
  the motor's mechanical time constant: the acceleration ramps in about the time the motor
  takes to respond, and over several control periods (a documented choice: with La = 0 the
  model itself does not limit jerk).

M(q), g(q) and the Coriolis coefficients come from the seed's closed forms and are recomputed
only when the arm has moved more than ``refresh_rad`` / ``refresh_m`` on some joint since the
last time (the margin covers the change of M and g within that distance). The whole derivation
(closed forms and the limit formulas above) is one casadi SX graph, translated once per
:class:`OnlineMotion` into straight-line Python on floats: a refresh costs a few µs instead of a
casadi call and some forty numpy operations (≈ 200 µs), so it does not make the control loop's
tail. Where the closed forms are the seed's two structures the limits come from a compiled
kernel on them instead (:mod:`planner.trajectory.online_kernel`, 2–5 µs with the call). When a
followed plan's next set point (≈ q + q̇·T) would leave the region of the limits in use, the new
limits are derived at the current set point and applied at the next step, where ruckig
re-plans: the switch happens at the same step as deriving them there would make it, but the
derivation and the re-plan fall on two steps, so neither makes the loop's tail. The numpy form
(:meth:`OnlineMotion.limits_reference`) stays as the reference the tests compare with, and
gives the error message when a motor cannot move its load.

Feedback. A controller passes back either the returned set point (exact feedback) or the measured
state. A measured state within ``resync_counts`` encoder counts (position) and ``resync_fraction``
of the limits (velocity, acceleration) of the last set point is tracking error, which the joint
controllers remove: the motion continues along its current plan (its next sample, taken from
ruckig's trajectory as ruckig's update would take it, without the update call).
Beyond that the motion is re-planned from the measured state (``OnlineOutput.resynced``). A valid
state never makes :meth:`OnlineMotion.step` raise: if ruckig cannot plan from it (a state a hair
outside the limits just re-derived, rounding on a limit), the step recovers — the state clamped
into the limits, then the previous limits, then the previous plan, then braking to rest — and
says so in ``OnlineOutput.recovery`` (and counts it in ``OnlineMotion.recoveries``). A state
that is not finite (a sensor dropout) continues the plan from the last set point
(``"held_plan"``); only at the first step, with no plan to continue, is it an ``InputError``.

Output. :meth:`OnlineMotion.step` returns the motion's one :class:`OnlineOutput`, overwritten in
place at every step, its arrays read-only views of one buffer (as ruckig's own
``OutputParameter``): a controller reads the set point within the tick; ``.copy()`` keeps
one. An ``OnlineMotion`` is one control loop's state: not for several threads at once.

Modules: the limits are derived in :mod:`planner.trajectory.online_limits` (and its compiled
kernel :mod:`planner.trajectory.online_kernel`); the straight-line Python generated for the
limits and for the step's tests in :mod:`planner.trajectory.online_codegen`.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig, RuckigError

from planner.dynamics.closed_form import resolve_payload_kg
from planner.errors import InfeasibleError, InputError
from planner.machines.schema import ArmModel
from planner.trajectory.ocp import motor_voltage_V
from planner.trajectory.online_codegen import _follow_test, _region_test
from planner.trajectory.online_codegen import sx_to_python as sx_to_python  # (re-exported)
from planner.trajectory.online_limits import MotionLimits, MotorLimits
from planner.trajectory.result import JointTrajectory

__all__ = [
    "MotionLimits",
    "OnlineMotion",
    "OnlineOutput",
    "plan_online",
    "plan_online_move",
]

FloatArray = NDArray[np.float64]
_AT_REST = 0.0  # the default target velocity/acceleration, recognised by identity (fast)
_WORKING, _FINISHED = Result.Working, Result.Finished
_ND = np.ndarray  # a module-level name: the 1 kHz step looks it up each call
# What Ruckig.update raises when it cannot plan: RuckigError, or ValueError for the result
# codes the binding's Result enum lacks (ruckig 0.19: -101 ErrorTrajectoryDuration, -104
# ErrorZeroLimits; e.g. a finite state of 1e300), which it cannot convert.
_RUCKIG_FAILED = (RuckigError, ValueError)


@dataclass(slots=True)
class OnlineOutput:
    """The next set point, each (n,) in joint units, and what is left of the motion.

    Reused: :meth:`OnlineMotion.step` returns the same record every step, its arrays read-only
    views of one buffer of the motion, overwritten in place by the next step (as ruckig's own
    ``OutputParameter``). Read it in the tick it is returned, or keep :meth:`copy`. Why:
    three new arrays and a record per step cost ≈ 1 µs (measured), a third of the 1 kHz step's
    budget, and a controller reads the set point once per tick.

    Attributes:
        q: position, m|rad. qd: velocity, m/s|rad/s. qdd: acceleration, m/s²|rad/s².
        duration_s: time left until the target is reached (0 when there), s.
        finished: the target state is reached.
        resynced: this step re-planned from the state passed in (it was farther from the last
            set point than the tracking tolerance, or there was no last set point).
        recovery: empty when ruckig planned from the state as given; otherwise what the step
            did instead (``"clamped"``: the state clamped into the limits; ``"previous_limits"``;
            ``"previous_plan"``: continued the last plan; ``"brake"``: braking to rest;
            ``"held_plan"``: the state was not finite, the plan went on from the last set point;
            ``"held_plan, <another>"`` when that plan then had to recover too).
    """

    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    duration_s: float
    finished: bool
    resynced: bool = False
    recovery: str = ""

    def copy(self) -> OnlineOutput:
        """An independent record (new writable arrays) that later steps do not change."""
        return OnlineOutput(
            self.q.copy(),
            self.qd.copy(),
            self.qdd.copy(),
            self.duration_s,
            self.finished,
            self.resynced,
            self.recovery,
        )


def _as_floats(x: FloatArray | Sequence[float], n: int, name: str) -> list[float]:
    """``x`` as a list of ``n`` floats (fast for 1-D float arrays), or InputError."""
    if type(x) is np.ndarray and x.ndim == 1 and x.dtype == np.float64:
        out: list[float] = x.tolist()
    else:
        try:
            out = np.asarray(x, dtype=float).reshape(-1).tolist()
        except (TypeError, ValueError) as exc:
            raise InputError(f"{name} must be {n} numbers, got {x!r}") from exc
    if len(out) != n:
        raise InputError(f"{name} must have {n} values, got {len(out)}")
    return out


def _finite(ql: list[float], vl: list[float], al: list[float]) -> bool:
    """All values finite (the sum first, fast; finite values whose sum overflows checked one
    by one)."""
    return math.isfinite(sum(ql) + sum(vl) + sum(al)) or all(map(math.isfinite, ql + vl + al))


def _is_flat(x: object) -> bool:
    """Not an array of another dimension than 1 (whose ``tolist`` is not a list of numbers)."""
    return type(x) is not _ND or x.ndim == 1


class OnlineMotion:
    """Jerk-limited, motor-aware online motion for a control loop (ruckig underneath).

    Args:
        arm: the arm (a structure the seed's closed forms cover).
        payload_kg: point mass at the tool tip, kg (default: the arm's default).
        rate_hz: control rate, Hz; one :meth:`step` advances 1/rate_hz.
        margin: fraction of V_max and I_peak kept in reserve (covers the change of M(q), g(q)
            within the refresh distance).
        speed_fraction: share of the voltage left after the load that pays for speed (the rest
            for acceleration), in (0, 1).
        refresh_rad, refresh_m: re-derive the limits when a revolute / prismatic joint has moved
            this far since they were derived.
        resync_counts: a measured position within this many encoder counts (at the joint) of
            the last set point is tracking error (see the module doc); 0 re-plans from every
            state that differs from the last set point.
        resync_fraction: the same for velocity and acceleration, as a fraction of the joint's
            larger velocity / acceleration limit.

    Attributes:
        recoveries: steps that had to recover (``OnlineOutput.recovery`` non-empty).
        resyncs: steps that re-planned from the state passed in.
        refreshes: steps that re-derived the limits (the arm had moved ``refresh_*``).

    Raises:
        InputError: bad arguments or payload; an arm the closed forms do not cover.
    """

    def __init__(
        self,
        arm: ArmModel,
        payload_kg: float | None = None,
        rate_hz: float = 1000.0,
        margin: float = 0.03,
        speed_fraction: float = 0.8,
        refresh_rad: float = 0.02,
        refresh_m: float = 0.005,
        resync_counts: float = 4.0,
        resync_fraction: float = 0.02,
    ) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise InputError(f"rate_hz must be > 0, got {rate_hz}")
        if not 0.0 <= margin < 0.5:
            raise InputError(f"margin must be in [0, 0.5), got {margin}")
        if not 0.0 < speed_fraction < 1.0:
            raise InputError(f"speed_fraction must be in (0, 1), got {speed_fraction}")
        if not (refresh_rad > 0.0 and refresh_m > 0.0):
            raise InputError("refresh_rad and refresh_m must be > 0")
        if not (0.0 <= resync_counts < 1e6 and 0.0 <= resync_fraction < 1.0):
            raise InputError("resync_counts must be in [0, 1e6) and resync_fraction in [0, 1)")
        self.arm = arm
        self.payload_kg = resolve_payload_kg(arm, payload_kg)
        self.rate_hz = float(rate_hz)
        self.dt_s = 1.0 / self.rate_hz
        self.margin = float(margin)
        self.speed_fraction = float(speed_fraction)
        self.dof = n = arm.dof
        self.lower = np.array([j.lower.v for j in arm.joints])
        self.upper = np.array([j.upper.v for j in arm.joints])
        self._refresh = np.array(
            [refresh_m if j.type == "prismatic" else refresh_rad for j in arm.joints]
        )
        self._motor = MotorLimits(
            arm, self.payload_kg, self.dt_s, self.margin, self.speed_fraction, resync_fraction
        )
        self.act = self._motor.act
        self.tau_joint = self._motor.tau_joint  # casadi Function (q, qd, qdd) → τ
        depends = self._motor.depends
        # Only joints the limits depend on can make them stale.
        self._refresh = np.where(depends, self._refresh, np.inf)
        # (joint, distance) of the joints whose motion can make the limits stale.
        self._refresh_joints = [(j, float(d)) for j, d in enumerate(self._refresh) if depends[j]]
        # Tracking tolerances: position in encoder counts at the joint, the rest relative.
        count = 2.0 * math.pi / (self.act.counts_per_rev * self.act.n)
        self._tol_q: list[float] = (resync_counts * count).tolist()
        self._resync_fraction = float(resync_fraction)
        self._tol: list[float] = []  # (3n,): position, velocity, acceleration tolerances
        self._track = _follow_test(n, self._refresh_joints, self.dt_s)
        self._leaves = _region_test(self._refresh_joints)
        self._ruckig = Ruckig(n, self.dt_s)
        self._inp = InputParameter(n)
        self._out = OutputParameter(n)
        self._inp.min_position = self.lower.tolist()
        self._inp.max_position = self.upper.tolist()
        self._lower_list: list[float] = self.lower.tolist()
        self._upper_list: list[float] = self.upper.tolist()
        self._zeros: list[float] = [0.0] * n
        self._limits: MotionLimits | None = None
        self._previous: tuple[tuple[list[float], ...], list[float]] | None = None
        # Limits derived one step ahead of leaving their predecessors' region: (lists, the
        # configuration they were derived at, tolerances), applied at the next step.
        self._pending: (
            tuple[tuple[list[float], ...], list[float], tuple[list[float], list[float]] | None]
            | None
        ) = None
        self._lim_lists: tuple[list[float], ...] = ()
        self._q_ref: list[float] = []
        self._target: tuple[list[float], list[float], list[float]] | None = None
        self._rest_target: list[float] | None = None
        # The last set point (position, velocity, acceleration lists, each (n,)) and its plan's
        # duration.
        self._sp: tuple[list[float], list[float], list[float]] | None = None
        self._duration_s = 0.0
        # ruckig's plan, its clock (``OutputParameter.time``), and whether ruckig's last input
        # is the one it would see now with the set point passed back (then a follow step
        # samples the plan in Python instead of calling update: the same values)
        self._traj = self._out.trajectory
        self._t = 0.0
        self._in_sync = False
        # The output record step returns, reused: its arrays are read-only row views of one
        # (3, n) buffer, written through a flat memoryview in one ``pack_into`` (≈ 0.3 µs
        # against ≈ 0.9 µs for three new arrays, measured).
        buf = np.zeros((3, n))
        self._fill = buf.reshape(-1).data
        self._pack = struct.Struct(f"={3 * n}d").pack_into
        rows = [buf[0], buf[1], buf[2]]
        for r in rows:
            r.flags.writeable = False
        self._output = OnlineOutput(rows[0], rows[1], rows[2], 0.0, False)
        self.recoveries = 0
        self.resyncs = 0
        self.refreshes = 0

    # -- limits ----------------------------------------------------------------------------
    def limits_at(self, q: FloatArray) -> MotionLimits:
        """The motor-derived limits at configuration ``q`` ((n,), m|rad); see the module doc.

        Raises:
            InfeasibleError: a joint whose motor cannot move its load in some sense at all
                (gravity and friction take the whole V_max or I_peak).
        """
        return self._motor.at(_as_floats(q, self.dof, "q"))

    def limits_reference(self, q: FloatArray) -> MotionLimits:
        """:meth:`limits_at` in numpy, step by step (the reference; slower, ≈ 200 µs).

        Raises:
            InfeasibleError: as :meth:`limits_at`, naming the joint and the sense.
        """
        return self._motor.reference(q)

    @property
    def limits(self) -> MotionLimits | None:
        """The limits in use (None before the first :meth:`step`)."""
        if self._limits is None and self._lim_lists:
            v_max, v_min, a_max, a_min, j_max = self._lim_lists
            self._limits = MotionLimits(
                v_max=np.array(v_max),
                v_min=np.array(v_min),
                a_max=np.array(a_max),
                a_min=np.array(a_min),
                j_max=np.array(j_max),
                q_ref=np.array(self._q_ref),
            )
        return self._limits

    def _refresh_limits(self, ql: list[float]) -> None:
        self.refreshes += 1
        self._pending = None
        lists, tols = self._motor.rows(ql)
        self._apply_lists(lists, ql, tols)

    def _apply_lists(
        self,
        lists: tuple[list[float], ...],
        q_ref: list[float],
        tolerances: tuple[list[float], list[float]] | None = None,
    ) -> None:
        inp = self._inp
        v_max, v_min, a_max, a_min, j_max = lists
        if lists != self._lim_lists:  # (ruckig re-plans at its next update)
            self._in_sync = False
        inp.max_velocity = v_max
        inp.min_velocity = v_min
        inp.max_acceleration = a_max
        inp.min_acceleration = a_min
        inp.max_jerk = j_max
        if self._lim_lists:
            self._previous = (self._lim_lists, self._q_ref)
        self._lim_lists = lists
        self._q_ref = q_ref
        self._limits = None  # built on demand by the property
        if tolerances is None:
            f = self._resync_fraction
            tol_v = [f * max(hi, -lo) for hi, lo in zip(v_max, v_min, strict=True)]
            tol_a = [f * max(hi, -lo) for hi, lo in zip(a_max, a_min, strict=True)]
            tolerances = (tol_v, tol_a)
        self._tol = self._tol_q + tolerances[0] + tolerances[1]

    def _apply(self, lim: MotionLimits) -> None:
        lists = (lim.v_max, lim.v_min, lim.a_max, lim.a_min, lim.j_max)
        self._apply_lists(tuple(x.tolist() for x in lists), lim.q_ref.tolist())

    # -- the loop --------------------------------------------------------------------------
    def step(
        self,
        q: FloatArray,
        qd: FloatArray,
        qdd: FloatArray,
        q_target: FloatArray,
        qd_target: FloatArray | float = _AT_REST,
        qdd_target: FloatArray | float = _AT_REST,
    ) -> OnlineOutput:
        """Advance one control period from the state (q, q̇, q̈) towards the target.

        All arguments (n,) in joint units (m|rad, /s, /s²); targets default to rest. Pass back
        the returned state or the measured one at the next call: a measured state within the
        tracking tolerance of the last set point continues the current plan, one beyond it is
        re-planned from (see the module doc). A state of n numbers never makes it raise once
        a step has been made: when ruckig cannot plan from it the step recovers, and a state
        that is not finite (a sensor dropout) continues the plan from the last set point; each
        says how in ``recovery``.

        Returns:
            The motion's one :class:`OnlineOutput`, overwritten in place by the next step (its
            arrays are read-only views of one buffer): use it within the tick, or keep
            ``.copy()``.

        Raises:
            InputError: a state that is not n numbers, or not finite at the first step (there
                is no plan to continue); a target outside the joint limits, not finite, or a
                target velocity/acceleration beyond the derived limits.
            InfeasibleError: the motors cannot move the load at all (see :meth:`limits_at`).
        """
        # The common case first: a plan is being followed towards the same target at rest,
        # no limits are waiting to be applied, and the state is within the tracking tolerance
        # of the last set point with it inside the limits' region (the generated test says
        # 1). Everything else (and anything that is not an array of n floats, which raises
        # there) takes the general step, which converts and checks the arguments.
        sp = self._sp
        if sp is not None and self._pending is None and qd_target is _AT_REST:
            where = -1  # (not decided here)
            try:
                ql, vl, al = q.tolist(), qd.tolist(), qdd.tolist()
                if qdd_target is _AT_REST and q_target.tolist() == self._rest_target:
                    where = self._track(ql, vl, al, sp, self._tol, self._q_ref)
            except (AttributeError, TypeError, ValueError):
                pass
            if where == 1 and self._in_sync:
                # Follow: the next sample of ruckig's trajectory, taken here as ruckig's update
                # would take it when its input is unchanged (its clock advanced by the period,
                # ``at_time``, finished past the duration): the same values, without the
                # update call, its input copies and the three output lists (≈ 0.3 µs).
                t = self._t + self.dt_s
                self._t = t
                pos, vel, acc = self._traj.at_time(t)
                self._sp = (pos, vel, acc)
                self._pack(self._fill, 0, *pos, *vel, *acc)
                o = self._output
                d = self._duration_s
                if t > d:
                    o.duration_s = 0.0
                    o.finished = True
                else:
                    left = d - t
                    o.duration_s = left if left > 0.0 else 0.0
                    o.finished = False
                o.resynced = False
                o.recovery = ""
                return o
            if where >= 0:  # decided: not converted or tested again
                return self._advance(q, qd, qdd, ql, vl, al, where)
        return self._step(q, qd, qdd, q_target, qd_target, qdd_target)

    def _step(
        self,
        q: FloatArray,
        qd: FloatArray,
        qdd: FloatArray,
        q_target: FloatArray,
        qd_target: FloatArray | float,
        qdd_target: FloatArray | float,
    ) -> OnlineOutput:
        """:meth:`step` in general: any target, re-plans, limits derived or applied, the first
        step, arguments to convert and check, states that are not finite."""
        n = self.dof
        # Arrays taken as 1-D (a list of lists otherwise, which the target comparison and the
        # tracking test reject, and the paths below convert with _as_floats, the checks
        # included).
        ql = q.tolist() if type(q) is _ND else _as_floats(q, n, "q")
        vl = qd.tolist() if type(qd) is _ND else _as_floats(qd, n, "qd")
        al = qdd.tolist() if type(qdd) is _ND else _as_floats(qdd, n, "qdd")
        qt = q_target.tolist() if type(q_target) is _ND else _as_floats(q_target, n, "q_target")
        if qd_target is _AT_REST and qdd_target is _AT_REST:
            vt = at = self._zeros
        else:
            vt = self._zeros if qd_target is _AT_REST else self._as_target(qd_target, "qd_target")
            at = (
                self._zeros if qdd_target is _AT_REST else self._as_target(qdd_target, "qdd_target")
            )
        target = (qt, vt, at)
        if target != self._target:  # (None before the first step)
            target = (_as_floats(q_target, n, "q_target"), vt, at)
            if target != self._target:
                self._set_target(target)
        sp = self._sp
        where = 0  # re-plan from the state given
        if sp is not None:  # (then limits are in use)
            # Exact feedback, or within the tracking tolerance of the last set point: follow
            # the plan (and where its set point is against the limits' region). A state not
            # of n numbers raises ValueError or TypeError there: converted and checked, and
            # tested again.
            try:
                where = self._track(ql, vl, al, sp, self._tol, self._q_ref)
            except (ValueError, TypeError):
                ql, vl, al = (
                    _as_floats(q, n, "q"),
                    _as_floats(qd, n, "qd"),
                    _as_floats(qdd, n, "qdd"),
                )
                where = self._track(ql, vl, al, sp, self._tol, self._q_ref)
        return self._advance(q, qd, qdd, ql, vl, al, where)

    def _advance(
        self,
        q: FloatArray,
        qd: FloatArray,
        qdd: FloatArray,
        ql: list[float],
        vl: list[float],
        al: list[float],
        where: int,
    ) -> OnlineOutput:
        """The step once the target is set and the tracking test has said ``where`` (see
        :func:`~planner.trajectory.online_codegen._follow_test`; 0 before the first set point)
        for the state lists ``ql, vl, al`` of the arguments ``q, qd, qdd``."""
        n = self.dof
        inp = self._inp
        out = self._out
        sp = self._sp
        recovery = ""
        if where == 0:
            # A re-plan from the state: n finite numbers (converted and checked here, rarely)
            if not (_is_flat(q) and _is_flat(qd) and _is_flat(qdd)):
                ql, vl, al = (
                    _as_floats(q, n, "q"),
                    _as_floats(qd, n, "qd"),
                    _as_floats(qdd, n, "qdd"),
                )
            if len(ql) != n or len(vl) != n or len(al) != n:
                raise InputError(f"q, qd and qdd must have {n} values each")
            try:
                finite = _finite(ql, vl, al)
            except TypeError:  # not numbers (an object array, say): converted and checked
                ql, vl, al = (
                    _as_floats(q, n, "q"),
                    _as_floats(qd, n, "qd"),
                    _as_floats(qdd, n, "qdd"),
                )
                finite = _finite(ql, vl, al)
            if not finite:
                if sp is None:  # the first step: no plan to continue
                    raise InputError(f"the state must be finite, got q={ql}, qd={vl}, qdd={al}")
                # A state that is not finite (a NaN or inf, e.g. a sensor dropout) says
                # nothing to re-plan from: the plan goes on from its set point, and the
                # step says so. (Its region test: the set point as exact feedback.)
                self.recoveries += 1
                recovery = "held_plan"
                vl, al = sp[1], sp[2]
                where = self._track(sp[0], vl, al, sp, self._tol, self._q_ref)
        follow = where != 0
        pending = self._pending
        if follow:
            assert sp is not None  # follow
            ql = sp[0]
            if pending is None and where != 1:
                # Will the next set point (≈ q + q̇·T) leave the region? Derive the limits
                # here (at the set point, the centre of their region) and apply them at the
                # next step: the same switch as deriving them there, in two halves.
                if where == 2:
                    self._refresh_limits(ql)
                else:
                    self.refreshes += 1
                    lists, tols = self._motor.rows(ql)
                    self._pending = (lists, ql, tols)
        else:
            self.resyncs += 1
            inp.current_position = ql
            inp.current_velocity = vl
            inp.current_acceleration = al
        if pending is not None or not follow:
            if pending is not None:
                # derived at the last step, where the plan was about to leave the region of
                # the limits in use: applied now (ruckig re-plans), so no step does both
                self._pending = None
                self._apply_lists(*pending)
            if not self._lim_lists or self._leaves(ql, self._q_ref):
                self._refresh_limits(ql)
        if follow and self._in_sync:  # nothing ruckig sees changed: sample its plan
            t = self._t + self.dt_s
            self._t = t
            pos, vel, acc = self._traj.at_time(t)
            res = _FINISHED if t > self._duration_s else _WORKING
        else:
            if follow:  # from the set point (ruckig's own pass_to_input, from our copy)
                assert sp is not None  # follow
                inp.current_position, inp.current_velocity, inp.current_acceleration = sp
            else:  # re-planned from the state given, always (ruckig compares its last input)
                self._ruckig.reset()
            self._in_sync = False
            try:
                res = self._ruckig.update(inp, out)
            except _RUCKIG_FAILED:
                res = Result.Error
            if res != _WORKING and res != _FINISHED:  # an error (no enum .value: faster)
                res, again = self._recover(ql, vl, al)
                recovery = again if not recovery else f"{recovery}, {again}"
            pos, vel, acc = out.new_position, out.new_velocity, out.new_acceleration
            self._t = out.time
            if out.new_calculation:
                self._traj = out.trajectory  # (a reference into out, the same object)
                self._duration_s = self._traj.duration
            # ruckig's last input is ours now, but for a brake (its input was then restored)
            self._in_sync = not recovery.endswith("brake")
        self._sp = (pos, vel, acc)
        self._pack(self._fill, 0, *pos, *vel, *acc)
        o = self._output
        if res == _FINISHED:
            o.duration_s = 0.0
            o.finished = True
        else:
            left = self._duration_s - self._t
            o.duration_s = left if left > 0.0 else 0.0
            o.finished = False
        o.resynced = not follow
        o.recovery = recovery
        return o

    def _as_target(self, x: FloatArray | float, name: str) -> list[float]:
        if type(x) is float or type(x) is int:
            return self._zeros if x == 0 else [float(x)] * self.dof
        arr = np.asarray(x, dtype=float)
        if arr.ndim == 0:
            return [float(arr)] * self.dof
        return _as_floats(arr, self.dof, name)

    def _recover(self, ql: list[float], vl: list[float], al: list[float]) -> tuple[Result, str]:
        """Plan the step when ruckig could not from the state as given; see the module doc.

        Raises:
            InputError: the target itself is out of reach of the limits (not the state's fault).
        """
        self.recoveries += 1
        inp, out, rk = self._inp, self._out, self._ruckig

        def attempt() -> Result | None:
            try:
                r = rk.update(inp, out)
            except _RUCKIG_FAILED:
                return None
            return r if r in (Result.Working, Result.Finished) else None

        lists = self._lim_lists
        v_max, v_min, a_max, a_min, _ = lists
        shrink = 1.0 - 1e-9
        lo, hi = self._lower_list, self._upper_list
        inp.current_position = [min(max(x, lo[i]), hi[i]) for i, x in enumerate(ql)]
        inp.current_velocity = [
            min(max(x, shrink * v_min[i]), shrink * v_max[i]) for i, x in enumerate(vl)
        ]
        inp.current_acceleration = [
            min(max(x, shrink * a_min[i]), shrink * a_max[i]) for i, x in enumerate(al)
        ]
        r = attempt()
        if r is not None:
            return r, "clamped"
        prev = self._previous
        if prev is not None:
            current = (lists, self._q_ref)
            self._apply_lists(*prev)
            r = attempt()
            if r is not None:
                return r, "previous_limits"
            sp = self._sp
            if sp is not None:
                inp.current_position, inp.current_velocity, inp.current_acceleration = sp
                r = attempt()
                if r is not None:
                    return r, "previous_plan"
            self._apply_lists(*current)
        tgt = self._target
        assert tgt is not None
        vt, at_ = tgt[1], tgt[2]
        if any(
            not (v_min[i] <= vt[i] <= v_max[i] and a_min[i] <= at_[i] <= a_max[i])
            for i in range(self.dof)
        ):
            raise InputError(
                f"the target velocity {vt} / acceleration {at_} is beyond the derived limits "
                f"at q = {ql}",
                "keep the target within OnlineMotion.limits",
            )
        # Braking to rest (velocity interface) from the clamped state; ruckig can always do it.
        inp.control_interface = ControlInterface.Velocity
        inp.target_velocity = self._zeros
        inp.target_acceleration = self._zeros
        try:
            r = attempt()
        finally:
            inp.control_interface = ControlInterface.Position
            inp.target_velocity = vt
            inp.target_acceleration = at_
        if r is not None:
            return Result.Working, "brake"
        raise InfeasibleError(
            "ruckig",
            self.arm.name,
            f"no motion could be planned from q = {ql}, qd = {vl}, qdd = {al}",
            "report this state: every recovery failed",
        )

    def _set_target(self, target: tuple[list[float], list[float], list[float]]) -> None:
        qt = np.asarray(target[0])
        if qt.shape != (self.dof,) or not np.all(np.isfinite(qt)):
            raise InputError(f"q_target must be {self.dof} finite values, got {target[0]}")
        if not all(math.isfinite(x) for x in target[1] + target[2]):
            raise InputError("qd_target and qdd_target must be finite")
        bad = np.flatnonzero((qt < self.lower - 1e-12) | (qt > self.upper + 1e-12))
        if bad.size:
            j = int(bad[0])
            raise InputError(
                f"q_target: joint {j + 1} ({self.arm.joints[j].name}) = {qt[j]:g} is outside "
                f"its limits [{self.lower[j]:g}, {self.upper[j]:g}]",
                "give a target within the joint's travel",
            )
        self._inp.target_position = target[0]
        self._inp.target_velocity = target[1]
        self._inp.target_acceleration = target[2]
        self._target = target
        self._in_sync = False  # (ruckig re-plans at its next update)
        # the target position when the target is at rest (the step's common case), else None
        self._rest_target = target[0] if target[1] == target[2] == self._zeros else None


def plan_online_move(
    arm: ArmModel,
    q_from: FloatArray,
    q_to: FloatArray,
    payload_kg: float | None = None,
    rate_hz: float = 1000.0,
    max_duration_s: float = 600.0,
    motion: OnlineMotion | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """A whole rest-to-rest motion made by running :class:`OnlineMotion` offline.

    Args:
        arm: the arm.
        q_from, q_to: start and goal, (n,), m|rad.
        payload_kg: point mass at the tool tip, kg.
        rate_hz: sample (control) rate, Hz.
        max_duration_s: give up beyond this (a safeguard; the motion is then infeasible).
        motion: an :class:`OnlineMotion` to reuse (its arm, payload and rate are used).

    Returns:
        ``(time_s (T,), q, qd, qdd (T, n))``, from t = 0 (the start, at rest) to the first
        sample at the target; a zero-length move gives one sample.

    Raises:
        InputError: endpoints of the wrong length, non-finite or outside the joint limits.
        InfeasibleError: the motors cannot make the move.
    """
    om = motion if motion is not None else OnlineMotion(arm, payload_kg, rate_hz=rate_hz)
    n = om.dof
    q0 = np.asarray(q_from, dtype=float).reshape(-1)
    q1 = np.asarray(q_to, dtype=float).reshape(-1)
    for name, v in (("q_from", q0), ("q_to", q1)):
        if v.shape != (n,) or not np.all(np.isfinite(v)):
            raise InputError(f"{name} must have {n} finite values, got {v.tolist()}")
        bad = np.flatnonzero((v < om.lower - 1e-12) | (v > om.upper + 1e-12))
        if bad.size:
            j = int(bad[0])
            raise InputError(
                f"{name}: joint {j + 1} ({arm.joints[j].name}) = {v[j]:g} is outside its limits "
                f"[{om.lower[j]:g}, {om.upper[j]:g}]",
                "give a value within the joint's travel",
            )
    zero = np.zeros(n)
    qs, vs, accs = [q0.copy()], [zero.copy()], [zero.copy()]
    if not np.array_equal(q0, q1):
        q, v, acc = q0, zero, zero
        for _ in range(math.ceil(max_duration_s * om.rate_hz)):
            o = om.step(q, v, acc, q1)
            q, v, acc = o.q, o.qd, o.qdd
            qs.append(q.copy())  # (the output's arrays are overwritten by the next step)
            vs.append(v.copy())
            accs.append(acc.copy())
            if o.finished:
                break
        else:
            raise InfeasibleError(
                "duration",
                arm.name,
                f"the online motion did not reach the target within {max_duration_s:g} s",
                "check the limits (OnlineMotion.limits_at) or raise max_duration_s",
            )
    Q = np.array(qs, dtype=float)
    t = np.arange(Q.shape[0], dtype=float) * om.dt_s
    return t, Q, np.array(vs, dtype=float), np.array(accs, dtype=float)


def plan_online(
    arm: ArmModel,
    q_from: FloatArray,
    q_to: FloatArray,
    payload_kg: float | None = None,
    rate_hz: float = 1000.0,
    max_duration_s: float = 600.0,
    motion: OnlineMotion | None = None,
) -> JointTrajectory:
    """:func:`plan_online_move` as a :class:`JointTrajectory`, with the voltage and current
    (each (T, n), V and A) the exact inverse model needs (closed-form dynamics, 7.11 friction
    by the sense of motion)."""
    om = motion if motion is not None else OnlineMotion(arm, payload_kg, rate_hz=rate_hz)
    t, q, qd, qdd = plan_online_move(arm, q_from, q_to, max_duration_s=max_duration_s, motion=om)
    tau = np.asarray(om.tau_joint(q.T, qd.T, qdd.T), dtype=float).T.reshape(q.shape)
    volt, cur = motor_voltage_V(om.act, qd, qdd, tau, np.sign(q[-1] - q[0]))
    return JointTrajectory(time_s=t, q=q, qd=qd, qdd=qdd, voltage_V=volt, current_A=cur)


def step_time_us(
    arm: ArmModel, q_from: FloatArray, q_to: FloatArray, payload_kg: float | None = None
) -> FloatArray:
    """Wall time of every :meth:`OnlineMotion.step` of one move, µs, shape (steps,).

    For benchmarks: the median is the figure to compare with a 1 kHz loop's budget (limits are
    re-derived on the steps where the arm has moved far enough, which shows in the tail).
    """
    import time

    om = OnlineMotion(arm, payload_kg)
    q = np.asarray(q_from, dtype=float)
    v = np.zeros(om.dof)
    acc = np.zeros(om.dof)
    goal = np.asarray(q_to, dtype=float)
    times: list[float] = []
    clock = time.perf_counter
    for _ in range(math.ceil(600.0 * om.rate_hz)):
        t0 = clock()
        o = om.step(q, v, acc, goal)
        times.append(clock() - t0)
        q, v, acc = o.q, o.qd, o.qdd
        if o.finished:
            break
    return np.asarray(times, dtype=float) * 1e6
