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
controllers remove: the motion continues along its current plan (ruckig then only samples it).
Beyond that the motion is re-planned from the measured state (``OnlineOutput.resynced``). A valid
state never makes :meth:`OnlineMotion.step` raise: if ruckig cannot plan from it (a state a hair
outside the limits just re-derived, rounding on a limit), the step recovers — the state clamped
into the limits, then the previous limits, then the previous plan, then braking to rest — and
says so in ``OnlineOutput.recovery`` (and counts it in ``OnlineMotion.recoveries``).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import cast

import casadi as ca
import numpy as np
from numpy.typing import NDArray
from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig, RuckigError

from planner.dynamics import RigidBody
from planner.dynamics.actuator import ActuatorSet
from planner.dynamics.closed_form import casadi_dynamics, resolve_payload_kg
from planner.dynamics.closed_form_kernel import closed_form_packed
from planner.errors import InfeasibleError, InputError
from planner.machines.schema import ArmModel
from planner.trajectory import online_kernel as ok_
from planner.trajectory.ocp import motor_voltage_V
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


@dataclass(frozen=True)
class MotionLimits:
    """Per-joint kinematic limits for ruckig, each shape (n,), joint units (m|rad).

    Attributes:
        v_max: largest velocity in the + sense (> 0), m/s|rad/s.
        v_min: largest velocity in the − sense (< 0).
        a_max: largest acceleration in + (> 0), m/s²|rad/s².
        a_min: largest acceleration in − (< 0).
        j_max: jerk limit (> 0), m/s³|rad/s³.
        q_ref: configuration they were derived at, m|rad.
    """

    v_max: FloatArray
    v_min: FloatArray
    a_max: FloatArray
    a_min: FloatArray
    j_max: FloatArray
    q_ref: FloatArray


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


_SX_BINARY = {
    ca.OP_ADD: "{0} + {1}",
    ca.OP_SUB: "{0} - {1}",
    ca.OP_MUL: "{0} * {1}",
    ca.OP_DIV: "{0} / {1}",
    ca.OP_POW: "{0} ** {1}",
    ca.OP_CONSTPOW: "{0} ** {1}",
    ca.OP_FMIN: "min({0}, {1})",
    ca.OP_FMAX: "max({0}, {1})",
    ca.OP_ATAN2: "_m.atan2({0}, {1})",
    ca.OP_HYPOT: "_m.hypot({0}, {1})",
    ca.OP_COPYSIGN: "_m.copysign({0}, {1})",
    ca.OP_LT: "float({0} < {1})",
    ca.OP_LE: "float({0} <= {1})",
    ca.OP_EQ: "float({0} == {1})",
    ca.OP_NE: "float({0} != {1})",
    ca.OP_IF_ELSE_ZERO: "({1} if {0} else 0.0)",
}
_SX_UNARY = {
    ca.OP_ASSIGN: "{0}",
    ca.OP_NEG: "-{0}",
    ca.OP_SQ: "{0} * {0}",
    ca.OP_TWICE: "2.0 * {0}",
    ca.OP_INV: "1.0 / {0}",
    ca.OP_SQRT: "_m.sqrt({0})",
    ca.OP_SIN: "_m.sin({0})",
    ca.OP_COS: "_m.cos({0})",
    ca.OP_TAN: "_m.tan({0})",
    ca.OP_EXP: "_m.exp({0})",
    ca.OP_LOG: "_m.log({0})",
    ca.OP_TANH: "_m.tanh({0})",
    ca.OP_FABS: "abs({0})",
    ca.OP_SIGN: "(0.0 if {0} == 0.0 else _m.copysign(1.0, {0}))",
}


def _casadi_call(f: ca.Function) -> Callable[..., tuple[list[float], ...]]:
    """``f`` called through casadi, with :func:`sx_to_python`'s interface (≈ 10 µs slower)."""

    def call(*args: Sequence[float]) -> tuple[list[float], ...]:
        out = f(*[list(a) for a in args])
        outs = out if isinstance(out, tuple | list) else (out,)
        return tuple(np.asarray(o, dtype=float).ravel(order="F").tolist() for o in outs)

    return call


def sx_to_python(f: ca.Function) -> Callable[..., tuple[list[float], ...]]:
    """Straight-line Python (floats, ``math``) for a casadi SX Function of vector inputs.

    The returned function takes one sequence of floats per input and returns one list per output
    (its nonzeros, column-major). It computes what ``f`` computes, in the same order of
    operations, without casadi's call overhead (≈ 10 µs): for the few hundred operations of a
    3-joint arm's limits it runs in a few µs. Division by zero raises ``ZeroDivisionError``
    where casadi would give ±inf.

    Raises:
        NotImplementedError: an operation outside the arithmetic set translated here.
    """
    n_in = [f.nnz_in(i) for i in range(f.n_in())]
    outs = [["0.0"] * f.nnz_out(i) for i in range(f.n_out())]
    lines = [f"def _fn({', '.join(f'x{i}' for i in range(len(n_in)))}):"]
    for i, nn in enumerate(n_in):
        if nn:
            names = ", ".join(f"i{i}_{k}" for k in range(nn))
            lines.append(f"    ({names},) = x{i}")
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        ins = f.instruction_input(k)
        o = f.instruction_output(k)
        if op == ca.OP_INPUT:
            lines.append(f"    w{o[0]} = i{ins[0]}_{ins[1]}")
        elif op == ca.OP_OUTPUT:
            name = f"o{o[0]}_{o[1]}"
            lines.append(f"    {name} = w{ins[0]}")
            outs[o[0]][o[1]] = name
        elif op == ca.OP_CONST:
            c = float(f.instruction_constant(k))
            lines.append(
                f"    w{o[0]} = {c!r}" if math.isfinite(c) else f"    w{o[0]} = float('{c}')"
            )
        elif op in _SX_BINARY:
            lines.append(f"    w{o[0]} = " + _SX_BINARY[op].format(f"w{ins[0]}", f"w{ins[1]}"))
        elif op in _SX_UNARY:
            lines.append(f"    w{o[0]} = " + _SX_UNARY[op].format(f"w{ins[0]}"))
        else:
            raise NotImplementedError(f"casadi operation {op} in {f.name()}")
    lines.append("    return (" + "".join("[" + ", ".join(o) + "], " for o in outs) + ")")
    namespace: dict[str, object] = {"_m": math}
    exec(compile("\n".join(lines), f"<{f.name()}>", "exec"), namespace)
    fn = namespace["_fn"]
    assert callable(fn)  # our own generated code, not user input
    return fn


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


def _follow_test(n: int, joints: Sequence[tuple[int, float]], dt_s: float) -> Callable[..., int]:
    """``track(ql, vl, al, sp, tol, ref)``, straight-line Python for an n-joint arm: what a
    step does with the measured state lists (n,) given the last set point ``sp = (q, q̇, q̈)``
    (lists (n,)), the tolerances ``tol`` (3n,: position, velocity, acceleration) and the
    configuration ``ref`` (n,) the limits in use were derived at.

    0: the state is not within ``|x − s| ≤ t`` of the set point on every value (a NaN fails),
    re-plan from it; otherwise the plan is followed and 1: the set point is in the limits'
    region, 2: it is not (some joint of ``joints`` (index, refresh distance) has ``|q − ref| >
    distance``), 3: the next set point ``q + q̇·dt_s`` will not be. State lists of another
    length raise ``ValueError`` (the unpacking). Why generated: the indexed loops cost
    ≈ 0.4 µs more (measured), an eighth of the 1 kHz step's budget."""
    names = [[f"{p}{i}" for i in range(n)] for p in ("q", "v", "a")]
    tols = [f"t{k}" for k in range(3 * n)]
    near = [
        f"abs({names[r][i]} - {s}[{i}]) <= {tols[r * n + i]}"
        for r, s in enumerate(("sq", "sv", "sa"))
        for i in range(n)
    ]
    lines = [
        "def _track(ql, vl, al, sp, tol, ref):",
        "    sq, sv, sa = sp",
        "    if not (ql == sq and vl == sv and al == sa):",
        *(f"        {', '.join(names[r])}, = {x}" for r, x in enumerate(("ql", "vl", "al"))),
        f"        {', '.join(tols)}, = tol",
        f"        if not ({' and '.join(near)}):",
        "            return 0",
    ]
    if joints:
        now = [f"abs(sq[{i}] - ref[{i}]) > {d!r}" for i, d in joints]
        nxt = [f"abs(sq[{i}] + sv[{i}] * {dt_s!r} - ref[{i}]) > {d!r}" for i, d in joints]
        lines += [
            f"    if {' or '.join(now)}:",
            "        return 2",
            f"    if {' or '.join(nxt)}:",
            "        return 3",
        ]
    lines.append("    return 1")
    return cast(Callable[..., int], _compiled("_track", lines))


def _region_test(joints: Sequence[tuple[int, float]]) -> Callable[..., bool]:
    """``leaves(q, ref)`` for lists (n,): some joint of ``joints`` (index, refresh distance)
    has ``|q − ref| > distance`` (straight-line, the distances as literals)."""
    now = [f"abs(q[{i}] - ref[{i}]) > {d!r}" for i, d in joints] or ["False"]
    return cast(
        Callable[..., bool],
        _compiled("_leaves", ["def _leaves(q, ref):", f"    return {' or '.join(now)}"]),
    )


def _compiled(name: str, lines: list[str]) -> Callable[..., object]:
    namespace: dict[str, object] = {}
    exec(compile("\n".join(lines), f"<online {name}>", "exec"), namespace)
    fn = namespace[name]
    assert callable(fn)  # our own generated code, not user input
    return fn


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
        self.act = ActuatorSet(arm)
        self.lower = np.array([j.lower.v for j in arm.joints])
        self.upper = np.array([j.upper.v for j in arm.joints])
        self._refresh = np.array(
            [refresh_m if j.type == "prismatic" else refresh_rad for j in arm.joints]
        )
        dyn = casadi_dynamics(arm, self.payload_kg)
        self.tau_joint = dyn.tau  # casadi Function (q, qd, qdd) → τ, for the inverse model
        q = ca.SX.sym("q", n)
        qd = ca.SX.sym("qd", n)
        h = dyn.bias_expr(q, qd) - dyn.gravity_expr(q)
        # h is quadratic in q̇: h_i = q̇ᵀ C_i q̇ with C_i = ½ ∂²h_i/∂q̇², independent of q̇.
        C = ca.vertcat(*[ca.vec(0.5 * ca.hessian(h[i], qd)[0]).T for i in range(n)])
        terms = [dyn.mass_matrix_expr(q), dyn.gravity_expr(q), C]
        self._terms = ca.Function("online_terms", [q, qd], terms)
        # Only joints the terms depend on can make the limits stale (e.g. not the auger's
        # spindle, nor the trailer arm's shoulder).
        allv = ca.vertcat(*[ca.vec(t) for t in terms])
        depends = np.array([bool(ca.depends_on(allv, q[j])) for j in range(n)])
        self._refresh = np.where(depends, self._refresh, np.inf)
        # (joint, distance) of the joints whose motion can make the limits stale.
        self._refresh_joints = [(j, float(d)) for j, d in enumerate(self._refresh) if depends[j]]
        limits = self._limits_function(q, *terms)
        try:
            self._limits_fast = sx_to_python(limits)
        except NotImplementedError:  # an operation the translator lacks: casadi's own call
            self._limits_fast = _casadi_call(limits)
        # The compiled limits (online_kernel) where the closed forms apply; the translation
        # above otherwise.
        packed, _why = closed_form_packed(
            RigidBody(arm, payload_kg=self.payload_kg, with_armature=False)
        )
        self._rb_packed = packed
        self._op = self._packed_parameters()
        if packed is not None:
            # Load (or compile) the kernel here, not inside the control loop's first step.
            ok_.online_limits(
                np.where(np.isfinite(self.lower), 0.5 * (self.lower + self.upper), 0.0),
                packed,
                self._op,
                self.speed_fraction,
                self.dt_s,
                float(resync_fraction),
            )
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
    def _limits_function(self, q: ca.SX, M: ca.SX, g: ca.SX, C: ca.SX) -> ca.Function:
        """The limits of :meth:`limits_reference` as one SX Function q → (v+, v−, a+, a−, j, ok).

        ``ok`` is the smallest of the quantities the reference checks for > 0 (voltage and
        torque left after the load, in both passes, and the accelerations): when it is not
        > 0 the reference is called to raise its error.
        """
        a = self.act
        n = self.dof
        ne = a.n * a.efficiency
        k = a.Ra / a.Km
        Vb = a.V_max_V * (1.0 - self.margin)
        Tb = a.Km * a.I_peak_A * (1.0 - self.margin)
        emf = a.Kb * a.n
        v_noload = a.no_load_speed_rad_per_s / a.n
        kv_pos = emf + k * a.viscous_pos * a.n
        kv_neg = emf + k * a.viscous_neg * a.n
        J = [a.J_motor_kg_m2[i] + M[i, i] / (a.n[i] * ne[i]) for i in range(n)]
        gm = [g[i] / ne[i] for i in range(n)]
        E: list[ca.SX | float] = [0.0] * n
        checks: list[ca.SX] = []
        vp: list[ca.SX] = []
        vn: list[ca.SX] = []
        ap: list[ca.SX] = []
        an: list[ca.SX] = []
        for _pass in range(2):
            vp, vn, ap, an = [], [], [], []
            for i in range(n):
                W_pos = Vb[i] - k[i] * (gm[i] + a.coulomb_pos_Nm[i] + E[i])
                W_neg = Vb[i] + k[i] * (gm[i] + a.coulomb_neg_Nm[i] - E[i])
                T_pos = Tb[i] - (gm[i] + a.coulomb_pos_Nm[i] + E[i])
                T_neg = Tb[i] + (gm[i] + a.coulomb_neg_Nm[i] - E[i])
                checks += [W_pos, W_neg, T_pos, T_neg]
                v_pos = ca.fmin(self.speed_fraction * W_pos / kv_pos[i], v_noload[i])
                v_neg = ca.fmin(self.speed_fraction * W_neg / kv_neg[i], v_noload[i])
                vp.append(v_pos)
                vn.append(v_neg)
                ap.append(
                    ca.fmin(
                        (W_pos - kv_pos[i] * v_pos) / (k[i] * J[i] * a.n[i]),
                        (T_pos - a.viscous_pos[i] * a.n[i] * v_pos) / (J[i] * a.n[i]),
                    )
                )
                an.append(
                    ca.fmin(
                        (W_neg - kv_neg[i] * v_neg) / (k[i] * J[i] * a.n[i]),
                        (T_neg - a.viscous_neg[i] * a.n[i] * v_neg) / (J[i] * a.n[i]),
                    )
                )
            if _pass == 0:
                A = [ca.fmax(ap[j], an[j]) for j in range(n)]
                Vel = [ca.fmax(vp[j], vn[j]) for j in range(n)]
                E = []
                for i in range(n):
                    e: ca.SX | float = 0.0
                    for j in range(n):
                        if j != i:
                            e = e + ca.fabs(M[i, j]) * A[j]
                        for kk in range(n):
                            e = e + ca.fabs(C[i, j + n * kk]) * Vel[j] * Vel[kk]
                    E.append(e / ne[i])
        checks += ap + an
        ok = checks[0]
        for c in checks[1:]:
            ok = ca.fmin(ok, c)
        tau_elec = np.where(a.Ra > 0.0, a.La / np.where(a.Ra > 0.0, a.Ra, 1.0), 0.0)
        jerk = []
        for i in range(n):
            tau_mech = J[i] * a.Ra[i] / (a.Km[i] * a.Kb[i])
            t_ramp = ca.fmax(ca.fmax(tau_mech, tau_elec[i]), 4.0 * self.dt_s)
            jerk.append(ca.fmax(ap[i], an[i]) / t_ramp)
        return ca.Function(
            "online_limits",
            [q],
            [ca.vertcat(*x) for x in (vp, vn, ap, an, jerk)] + [ok],
        )

    def limits_at(self, q: FloatArray) -> MotionLimits:
        """The motor-derived limits at configuration ``q`` ((n,), m|rad); see the module doc.

        Raises:
            InfeasibleError: a joint whose motor cannot move its load in some sense at all
                (gravity and friction take the whole V_max or I_peak).
        """
        ql = _as_floats(q, self.dof, "q")
        lists = self._limit_lists(ql)
        return MotionLimits(
            v_max=np.array(lists[0]),
            v_min=np.array(lists[1]),
            a_max=np.array(lists[2]),
            a_min=np.array(lists[3]),
            j_max=np.array(lists[4]),
            q_ref=np.array(ql),
        )

    def _packed_parameters(self) -> FloatArray:
        """The per-joint parameters of :func:`planner.trajectory.online_kernel.online_limits`."""
        a = self.act
        op = np.zeros((ok_.OP_SIZE, self.dof))
        op[ok_.OP_N], op[ok_.OP_NE] = a.n, a.n * a.efficiency
        op[ok_.OP_K] = a.Ra / a.Km
        op[ok_.OP_VB] = a.V_max_V * (1.0 - self.margin)
        op[ok_.OP_TB] = a.Km * a.I_peak_A * (1.0 - self.margin)
        op[ok_.OP_JM] = a.J_motor_kg_m2
        op[ok_.OP_CP], op[ok_.OP_CN] = a.coulomb_pos_Nm, a.coulomb_neg_Nm
        op[ok_.OP_BP], op[ok_.OP_BN] = a.viscous_pos, a.viscous_neg
        op[ok_.OP_EMF] = a.Kb * a.n
        op[ok_.OP_VNL] = a.no_load_speed_rad_per_s / a.n
        op[ok_.OP_RA], op[ok_.OP_KM], op[ok_.OP_KB] = a.Ra, a.Km, a.Kb
        op[ok_.OP_TAU_E] = np.where(a.Ra > 0.0, a.La / np.where(a.Ra > 0.0, a.Ra, 1.0), 0.0)
        return op

    def _limit_lists(self, ql: list[float]) -> tuple[list[float], ...]:
        """(v_max, v_min, a_max, a_min, j_max) lists at ``ql``, fast; the reference raises."""
        return self._limit_rows(ql)[0]

    def limits_reference(self, q: FloatArray) -> MotionLimits:
        """:meth:`limits_at` in numpy, step by step (the reference; slower, ≈ 200 µs).

        Raises:
            InfeasibleError: as :meth:`limits_at`, naming the joint and the sense.
        """
        a = self.act
        qv = np.asarray(q, dtype=float).reshape(-1)
        M_raw, g_raw, C_raw = self._terms(qv, np.zeros(self.dof))
        M = np.asarray(M_raw, dtype=float)
        g = np.asarray(g_raw, dtype=float).reshape(-1)
        C = np.abs(np.asarray(C_raw, dtype=float)).reshape(self.dof, self.dof, self.dof)
        ne = a.n * a.efficiency
        k = a.Ra / a.Km
        Vb = a.V_max_V * (1.0 - self.margin)
        Tb = a.Km * a.I_peak_A * (1.0 - self.margin)  # torque at the current limit, N·m
        J = a.J_motor_kg_m2 + np.diag(M) / (a.n * ne)  # motor-side, kg·m²
        gm = g / ne
        Moff = np.abs(M) - np.diag(np.abs(np.diag(M)))
        emf = a.Kb * a.n  # V per joint unit/s
        v_noload = a.no_load_speed_rad_per_s / a.n
        E = np.zeros(self.dof)
        for _pass in range(2):
            W_pos = Vb - k * (gm + a.coulomb_pos_Nm + E)
            W_neg = Vb + k * (gm + a.coulomb_neg_Nm - E)
            T_pos = Tb - (gm + a.coulomb_pos_Nm + E)
            T_neg = Tb + (gm + a.coulomb_neg_Nm - E)
            for name, W, T in (("+", W_pos, T_pos), ("−", W_neg, T_neg)):
                bad = np.flatnonzero((W <= 0.0) | (T <= 0.0))
                if bad.size:
                    j = int(bad[0])
                    raise InfeasibleError(
                        "voltage" if W[j] <= 0.0 else "current",
                        f"joint {j + 1} ({self.arm.joints[j].name})",
                        f"the motor cannot move the joint in the {name} sense: gravity, friction "
                        f"and coupling take all of V_max/I_peak at q = {qv.tolist()}",
                        "reduce the payload or use a stronger motor",
                    )
            kv_pos = emf + k * a.viscous_pos * a.n
            kv_neg = emf + k * a.viscous_neg * a.n
            v_pos = np.minimum(self.speed_fraction * W_pos / kv_pos, v_noload)
            v_neg = np.minimum(self.speed_fraction * W_neg / kv_neg, v_noload)
            a_pos = np.minimum(
                (W_pos - kv_pos * v_pos) / (k * J * a.n),
                (T_pos - a.viscous_pos * a.n * v_pos) / (J * a.n),
            )
            a_neg = np.minimum(
                (W_neg - kv_neg * v_neg) / (k * J * a.n),
                (T_neg - a.viscous_neg * a.n * v_neg) / (J * a.n),
            )
            if _pass == 0:
                A = np.maximum(a_pos, a_neg)
                Vel = np.maximum(v_pos, v_neg)
                E = (Moff @ A + np.einsum("ijk,j,k->i", C, Vel, Vel)) / ne
        if np.any(a_pos <= 0.0) or np.any(a_neg <= 0.0):
            j = int(np.flatnonzero((a_pos <= 0.0) | (a_neg <= 0.0))[0])
            raise InfeasibleError(
                "current",
                f"joint {j + 1} ({self.arm.joints[j].name})",
                "no acceleration is left at the derived speed limit",
                "reduce the payload or use a stronger motor",
            )
        tau_mech = J * a.Ra / (a.Km * a.Kb)
        tau_elec = np.where(a.Ra > 0.0, a.La / a.Ra, 0.0)
        t_ramp = np.maximum(np.maximum(tau_mech, tau_elec), 4.0 * self.dt_s)
        return MotionLimits(
            v_max=v_pos,
            v_min=-v_neg,
            a_max=a_pos,
            a_min=-a_neg,
            j_max=np.maximum(a_pos, a_neg) / t_ramp,
            q_ref=qv.copy(),
        )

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

    def _reference_lists(self, ql: list[float]) -> tuple[list[float], ...]:
        """The limit lists from :meth:`limits_reference` (where a fast form gives NaN)."""
        ref = self.limits_reference(np.array(ql))
        return tuple(x.tolist() for x in (ref.v_max, ref.v_min, ref.a_max, ref.a_min, ref.j_max))

    def _limit_rows(
        self, ql: list[float]
    ) -> tuple[tuple[list[float], ...], tuple[list[float], list[float]] | None]:
        """The limit lists at ``ql`` and, from the compiled kernel, the velocity and
        acceleration tolerances (None: :meth:`_apply_lists` computes them)."""
        if self._rb_packed is not None:
            res, ok_c = ok_.online_limits(
                np.array(ql),
                self._rb_packed,
                self._op,
                self.speed_fraction,
                self.dt_s,
                self._resync_fraction,
            )
            if ok_c > 0.0:  # not NaN
                rows = res.tolist()
                return tuple(rows[:5]), (rows[5], rows[6])
            return self._reference_lists(ql), None
        try:
            vp, vn, ap, an, jerk, ok = self._limits_fast(ql)
        except ArithmeticError:
            ok = [-1.0]
        if not ok[0] > 0.0:  # also NaN
            return self._reference_lists(ql), None
        return (vp, [-v for v in vn], ap, [-x for x in an], jerk), None

    def _refresh_limits(self, ql: list[float]) -> None:
        self.refreshes += 1
        self._pending = None
        lists, tols = self._limit_rows(ql)
        self._apply_lists(lists, ql, tols)

    def _apply_lists(
        self,
        lists: tuple[list[float], ...],
        q_ref: list[float],
        tolerances: tuple[list[float], list[float]] | None = None,
    ) -> None:
        inp = self._inp
        v_max, v_min, a_max, a_min, j_max = lists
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
            try:
                ql, vl, al = q.tolist(), qd.tolist(), qdd.tolist()
                where = (
                    self._track(ql, vl, al, sp, self._tol, self._q_ref)
                    if qdd_target is _AT_REST and q_target.tolist() == self._rest_target
                    else 0
                )
            except (AttributeError, TypeError, ValueError):
                where = 0
            if where == 1:
                inp, out = self._inp, self._out
                out.pass_to_input(inp)
                try:
                    res = self._ruckig.update(inp, out)
                except _RUCKIG_FAILED:
                    res = Result.Error
                recovery = ""
                if res != _WORKING and res != _FINISHED:
                    res, recovery = self._recover(sp[0], vl, al)
                # (as _emit, inline: a call costs ≈ 60 ns of the 1 kHz budget)
                pos, vel, acc = out.new_position, out.new_velocity, out.new_acceleration
                self._sp = (pos, vel, acc)
                self._pack(self._fill, 0, *pos, *vel, *acc)
                o = self._output
                if out.new_calculation:
                    self._duration_s = out.trajectory.duration
                if res == _FINISHED:
                    o.duration_s = 0.0
                    o.finished = True
                else:
                    left = self._duration_s - out.time
                    o.duration_s = left if left > 0.0 else 0.0
                    o.finished = False
                o.resynced = False
                o.recovery = recovery
                return o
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
        inp = self._inp
        out = self._out
        sp = self._sp
        where = 0  # re-plan from the state given
        recovery = ""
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
            if where == 0 and not _finite(ql, vl, al):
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
            out.pass_to_input(inp)
            ql = sp[0]
            if pending is None and where != 1:
                # Will the next set point (≈ q + q̇·T) leave the region? Derive the limits
                # here (at the set point, the centre of their region) and apply them at the
                # next step: the same switch as deriving them there, in two halves.
                if where == 2:
                    self._refresh_limits(ql)
                else:
                    self.refreshes += 1
                    lists, tols = self._limit_rows(ql)
                    self._pending = (lists, ql, tols)
        else:
            if not (_is_flat(q) and _is_flat(qd) and _is_flat(qdd)):
                ql, vl, al = (
                    _as_floats(q, n, "q"),
                    _as_floats(qd, n, "qd"),
                    _as_floats(qdd, n, "qdd"),
                )
            if len(ql) != n or len(vl) != n or len(al) != n:
                raise InputError(f"q, qd and qdd must have {n} values each")
            if not _finite(ql, vl, al):  # (the first step: no plan to continue)
                raise InputError(f"the state must be finite, got q={ql}, qd={vl}, qdd={al}")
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
        try:
            res = self._ruckig.update(inp, out)
        except _RUCKIG_FAILED:
            res = Result.Error
        if res != _WORKING and res != _FINISHED:  # an error (no enum .value: faster)
            res, again = self._recover(ql, vl, al)
            recovery = again if not recovery else f"{recovery}, {again}"
        pos, vel, acc = out.new_position, out.new_velocity, out.new_acceleration
        self._sp = (pos, vel, acc)
        self._pack(self._fill, 0, *pos, *vel, *acc)
        o = self._output
        if out.new_calculation:
            self._duration_s = out.trajectory.duration
        if res == _FINISHED:
            o.duration_s = 0.0
            o.finished = True
        else:
            left = self._duration_s - out.time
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
