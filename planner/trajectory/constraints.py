"""DC-motor limits along a path as toppra constraints: terminal voltage with back-EMF, friction
and gravity; peak current; no-load speed.

Along a path q(s) with u = s̈ and x = ṡ² (toppra's variables), q̇ = q'·√x and q̈ = q'·u + q''·x.
Per joint (motor rad per joint unit n, efficiency η, motor inertia Jm, the rigid body without
armature giving M, C, g) the motor current is

    i = [ (M q')/(nη) + Jm n q' ] u / Km            (α_i · u)
      + [ (M q'' + C(q, q')q')/(nη) + Jm n q'' ] x / Km   (β_i · x)
      + [ (g − τ_ext)/(nη) + f_c ] / Km              (γ_i)
      + [ f_v n q' ] √x / Km                         (δ_i · √x)

with f_c the Coulomb friction of the sense of motion (sign of q'; stiction at the first grid
point, where the move starts from rest: the larger of stiction and that sense's Coulomb
value) and f_v the viscous coefficient of that sense. The
terminal voltage is V = Ra·i + Kb·n·q'·√x, i.e. (α, β, γ, δ)_V = Ra·(α, β, γ, δ)_i + (0, 0, 0,
Kb·n·q'). The limits are |V| ≤ V_lim, |i| ≤ I_lim and |q'|·√x ≤ q̇_lim (the no-load speed: an
upper bound on x, toppra's ``xbound``).

**Convexification of the √x terms.** Each limit gives two rows σ·(α u + β x + γ + δ√x) ≤ L,
σ = ±1. The term σδ√x is not linear in (u, x); it is replaced by a linear function of x that is
never smaller, so every point the linear rows allow is allowed by the exact model (the rows are
conservative):

- σδ ≥ 0 (√x makes the row harder, e.g. back-EMF while driving): √x is concave, so its tangent
  at a reference x_r, √x ≤ √x_r/2 + x/(2√x_r), is an upper bound for *every* x ≥ 0. One row.
- σδ < 0 (√x helps, e.g. back-EMF while braking): a lower bound of √x is needed. Chords of the
  concave √x lie below it on their interval, and the piecewise-linear interpolant through the
  breakpoints {0, x_r, X_max} equals the *minimum* of the two chord lines on [0, X_max]; with
  σδ < 0 the row "for every chord line" (two rows) is therefore exactly the interpolant's row,
  valid for all 0 ≤ x ≤ X_max, and X_max (the no-load-speed bound) is imposed as ``xbound``.

Both bounds are exact at x = x_r. The iteration (:mod:`planner.trajectory.toppra_backend`)
starts from a cruise-speed guess x_r (the steady speed at which each joint's voltage reaches its
limit), solves, sets x_r to the solution x at every grid point (floored at 1e-6·X_max so the
tangent stays finite where the move is at rest) and solves again, until the duration changes by
less than ``tol``, or until at every row that binds the bound is within ``tol`` of the limit of
the exact √x (:meth:`MotorLimitConstraint.linearisation_gap`; one solve fewer, typically).
Since both bounds are exact at the previous solution, the previous solution stays feasible
for the next problem, so the duration never grows (a convex–concave procedure); it converges in
a few iterations. The discretisation is toppra's "interpolation" scheme: the rows
hold at both ends of each segment with that segment's u, and the backend then checks the exact
model at every segment midpoint and tightens the limits locally where it is exceeded.

**Effects** (``Joint.effects`` of a model written by ``planner discrepancy --write-model``; the
equations of :mod:`planner.sim.joint`, read by :class:`planner.dynamics.effects.ArmEffects`).
The rows stay conservative:

- ``gravity`` (load A·sin(q + φ) at the motor, periodic in the joint angle) is a known function
  of q(s): it is added to the gravity part of γ exactly, like the rigid body's g(q).
- ``stribeck`` (friction falling from |c_s| + excess at rest to |c_s| with speed): breaking away
  at the start needs max(stiction, |c_s| + excess); while moving the friction lies between
  |c_s| and |c_s| + excess, so each row takes the end of that interval that makes it harder
  (the excess where friction opposes the drive, none where it helps the braking). This ignores
  how fast the excess decays with speed, so it costs a little voltage at cruise.
- ``position_ripple`` (A·sin(k·θm + φ), several cycles per motor revolution: far faster than the
  grid resolves) is bounded: every row takes |A| on its own side (:meth:`PathDynamics.spread_A`),
  at the start as well (the breakaway must beat the ripple wherever the joint rests).
- ``armature_inductance``: the voltage also needs La·di/dt, which depends on the jerk of the
  profile, not on (u, x); it is not in the rows. The verification simulates it (the controller's
  feedforward includes La·di/dt) and a plan that the lag spoils fails verification.
- ``backlash`` and ``joint_compliance``: the rows treat the joint as rigid — the steady torques
  and the total inertia are the same; the dead zone and the spring only add transients (the
  rotor crossing the gap, the resonance), which the verification's two-body simulation checks.

The midpoint check (:meth:`PathDynamics.exact`) takes the worst case of the bounded effects.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from planner.dynamics import ActuatorSet, RigidBody
from planner.dynamics.closed_form_kernel import bias_batch, closed_form_packed, mass_batch
from planner.dynamics.effects import ArmEffects
from planner.dynamics.loads import ExternalLoad, ToolForce
from planner.errors import InputError
from planner.trajectory import rows_kernel as rk
from planner.trajectory.path import JointPath

__all__ = [
    "MotorLimitConstraint",
    "PathDynamics",
    "PlanningLimits",
    "packed_joint_rows",
    "sqrt_bound_line",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PlanningLimits:
    """The limits a plan is made to, each shape (n,).

    Attributes:
        voltage_V: terminal-voltage limit, V (V_max less the feedback headroom).
        current_A: current limit, A (I_peak less the headroom and the feedback reserve).
        speed: joint speed limit, m/s|rad/s (the no-load speed at the joint).
        voltage_max_V: the motors' V_max, V.
        current_max_A: the motors' I_peak, A.
        control_period_s: the controller's zero-order-hold period, s (see :class:`PathDynamics`).
    """

    voltage_V: FloatArray
    current_A: FloatArray
    speed: FloatArray
    voltage_max_V: FloatArray
    current_max_A: FloatArray
    control_period_s: float = 1e-3

    @classmethod
    def from_actuators(
        cls,
        act: ActuatorSet,
        voltage_headroom: float = 0.0,
        current_headroom: float = 0.0,
        control_period_s: float = 1e-3,
        feedback_current_A: FloatArray | None = None,
    ) -> PlanningLimits:
        """Limits with a fraction of V_max and I_peak kept for the feedback controller.

        Args:
            feedback_current_A: current (n,), A, kept free on top of the headroom for the
                controller's answer to encoder quantisation
                (:func:`planner.trajectory.verify.feedback_reserve_A`); default none.

        Raises:
            InputError: a headroom outside [0, 0.5), or a reserve that leaves under half of
                I_peak.
        """
        for name, h in (
            ("voltage_headroom", voltage_headroom),
            ("current_headroom", current_headroom),
        ):
            if not 0.0 <= h < 0.5:
                raise InputError(f"{name} must be in [0, 0.5), got {h}")
        current = act.I_peak_A * (1.0 - current_headroom)
        if feedback_current_A is not None:
            current = current - np.asarray(feedback_current_A, dtype=float)
            bad = np.nonzero(current < 0.5 * act.I_peak_A)[0]
            if bad.size:
                j = int(bad[0])
                raise InputError(
                    f"joint {act.names[j]}: the controller's feedback reserve "
                    f"{float(feedback_current_A[j]):.3g} A leaves less than half of I_peak "
                    f"{act.I_peak_A[j]:.3g} A for the plan",
                    "lower the controller gains (bandwidth_hz, damping_ratio) or the headroom",
                )
        return cls(
            voltage_V=act.V_max_V * (1.0 - voltage_headroom),
            current_A=current,
            speed=act.joint_speed_limit(),
            voltage_max_V=act.V_max_V.copy(),
            current_max_A=act.I_peak_A.copy(),
            control_period_s=float(control_period_s),
        )


def sqrt_bound_line(b_lo: FloatArray, b_hi: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Line p + r·x through (b_lo, √b_lo) and (b_hi, √b_hi) (a chord; the tangent if equal).

    r = 1/(√b_lo + √b_hi) (stable for b_lo = b_hi), p = √b_lo − r·b_lo. A chord is ≤ √x on
    [b_lo, b_hi] and ≥ √x outside; the tangent is ≥ √x everywhere. Shapes broadcast.
    """
    r = 1.0 / (np.sqrt(b_lo) + np.sqrt(b_hi))
    return np.sqrt(b_lo) - r * b_lo, r


def _path_terms(
    rigid: RigidBody, q: FloatArray, dq: FloatArray, ddq: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """M(q)·q', M(q)·q'' + C(q, q')·q' and g(q) along a path, each (P, n), for path points
    q, q', q'' (each (P, n)): the seed's closed forms, compiled and vectorised, where they are
    this rigid body (checked against pinocchio,
    :func:`planner.dynamics.closed_form_kernel.closed_form_packed`); pinocchio's RNEA point by
    point otherwise."""
    rb, _why = closed_form_packed(rigid)
    if rb is not None:
        qc = np.ascontiguousarray(q, dtype=float)
        M = mass_batch(rb, qc)
        g = bias_batch(rb, qc, np.zeros_like(qc))
        h = bias_batch(rb, qc, np.ascontiguousarray(dq, dtype=float)) - g
        h += np.einsum("kij,kj->ki", M, ddq)
        return np.einsum("kij,kj->ki", M, dq), h, g
    model = rigid.pinocchio_model
    data = model.createData()
    P, n = q.shape
    Mdq = np.empty((P, n))
    h = np.empty((P, n))
    g = np.empty((P, n))
    zero = np.zeros(n)
    for k in range(P):
        gk = np.array(pin.rnea(model, data, q[k], zero, zero))
        g[k] = gk
        h[k] = np.array(pin.rnea(model, data, q[k], dq[k], ddq[k])) - gk
        Mdq[k] = np.array(pin.rnea(model, data, q[k], zero, dq[k])) - gk
    return Mdq, h, g


class PathDynamics:
    """Motor current and voltage along a path, affine in (u, x, √x), at path points ``s``.

    Args:
        rigid: the arm's rigid body (links, tool, payload; without armature).
        act: its actuators.
        path: the joint path.
        s: path points, shape (P,).
        stiction_at_start: use stiction instead of Coulomb friction at ``s == 0`` (the move
            starts from rest there).

    Attributes (shape (P, n) unless said): ``q``, ``dq`` (q'), ``ddq`` (q''); ``Ia``, ``Ib``,
    ``Ig`` the α, β and gravity part of γ of the current (A per unit); ``emf`` = Kb·n·q'
    (V per unit √x); ``visc`` = n·q'/Km (A per N·m·s/rad per unit √x); ``x_max`` (P,) the
    no-load-speed bound on x; ``ripple_a``, ``ripple_b`` the zero-order-hold current ripple
    per unit u and x (A).
    """

    def __init__(
        self,
        rigid: RigidBody,
        act: ActuatorSet,
        path: JointPath,
        s: FloatArray,
        speed_limit: FloatArray,
        stiction_at_start: bool = True,
        control_period_s: float = 1e-3,
    ) -> None:
        self.act = act
        self.rigid = rigid
        self.s = np.asarray(s, dtype=float)
        self.q = path(self.s, 0)
        self.dq = path(self.s, 1)
        self.ddq = path(self.s, 2)
        P = self.q.shape[0]
        Mdq, h, g = _path_terms(rigid, self.q, self.dq, self.ddq)
        ne = act.n * act.efficiency
        self.Ia = (Mdq / ne + act.J_motor_kg_m2 * act.n * self.dq) / act.Km
        self.Ib = (h / ne + act.J_motor_kg_m2 * act.n * self.ddq) / act.Km
        # Joint.effects (see "Effects" in the module docstring): the joint-angle load is a
        # known function of q(s), like gravity; Stribeck and ripple are bounded.
        self.effects = ArmEffects.from_arm(rigid.arm)
        eff = self.effects
        self.Ig = (g / ne + eff.gravity_Nm(self.q) / act.efficiency) / act.Km
        self.stribeck_A = eff.stribeck_excess_Nm / act.Km
        self.ripple_bound_A = np.abs(eff.ripple_amplitude_Nm) / act.Km
        self.emf = act.Kb * act.n * self.dq
        self.visc = act.n * self.dq / act.Km
        # The controller holds V over a period T while the back-EMF follows the motor speed, so
        # inside the period the current strays from its mid-period value by up to
        # Kb·n·|q̈|·T/(2·Ra), and q̈ = q'·u + q''·x is linear in (u, x).
        rip = act.Kb * act.n * 0.5 * control_period_s / act.Ra
        self.ripple_a = rip * self.dq
        self.ripple_b = rip * self.ddq
        self.direction = np.sign(self.dq)
        self.at_rest = np.isclose(self.s, 0.0) if stiction_at_start else np.zeros(P, dtype=bool)
        with np.errstate(divide="ignore"):
            bound = np.where(np.abs(self.dq) > 0.0, speed_limit / np.abs(self.dq), np.inf)
        self.x_max = np.minimum(np.min(bound, axis=1) ** 2, 1e8)
        # C order for the compiled rows (one specialisation of the kernels, the one the
        # warmup compiles), whatever layout the path's arrays come in
        c_order = np.ascontiguousarray
        self.Ia, self.Ib, self.Ig = c_order(self.Ia), c_order(self.Ib), c_order(self.Ig)
        self.emf, self.visc = c_order(self.emf), c_order(self.visc)
        self.ripple_a, self.ripple_b = c_order(self.ripple_a), c_order(self.ripple_b)
        self.direction, self.x_max = c_order(self.direction, dtype=float), c_order(self.x_max)

    def load_current_A(
        self,
        x_ref: FloatArray,
        t_ref: FloatArray,
        external_load: ExternalLoad | None,
        tool_force: ToolForce | None,
    ) -> FloatArray:
        """Current (P, n), A, the motors need for the environment's loads, evaluated at the
        reference speed ṡ = √x_ref and time t_ref (both shape (P,))."""
        P, n = self.q.shape
        tau = np.zeros((P, n))
        if external_load is None and tool_force is None:
            return tau
        sd = np.sqrt(np.maximum(x_ref, 0.0))
        for k in range(P):
            qd = self.dq[k] * sd[k]
            if external_load is not None:
                tau[k] -= np.asarray(external_load(float(t_ref[k]), self.q[k], qd), dtype=float)
            if tool_force is not None:
                J = self.rigid.tool_jacobian(self.q[k])
                p = self.rigid.p_tool_in_base_m(self.q[k])
                f = np.asarray(tool_force(float(t_ref[k]), p, J @ qd), dtype=float)
                tau[k] -= J.T @ f
        return tau / (self.act.n * self.act.efficiency) / self.act.Km

    def coefficients(
        self, direction: FloatArray, load_A: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """(α, β, γ, δ) of the current with friction of sense ``direction`` (P, n) ∈ {−1, 0, 1},
        plus γ and δ of the voltage (α, β of the voltage are Ra·α, Ra·β). Each (P, n).

        Viscous friction is counted only where ``direction`` is the sense of q' at that point
        (elsewhere the joint is reversing and its speed is near zero).
        """
        a = self.act
        d = np.asarray(direction)
        stick = self.at_rest[:, None]
        # Breaking away from rest needs the larger of stiction and the sliding friction of that
        # sense (table 7.1 has senses where stiction is the smaller one).
        # Stribeck: the friction at zero speed is |c_s| + excess.
        sx = self.effects.stribeck_excess_Nm
        brk_pos = np.maximum(a.stiction_Nm, a.coulomb_pos_Nm + sx)
        brk_neg = -np.maximum(a.stiction_Nm, -a.coulomb_neg_Nm + sx)
        coul = np.where(
            d > 0,
            np.where(stick, brk_pos, a.coulomb_pos_Nm),
            np.where(d < 0, np.where(stick, brk_neg, a.coulomb_neg_Nm), 0.0),
        )
        vcoef = np.where(d > 0, a.viscous_pos, np.where(d < 0, a.viscous_neg, 0.0))
        vcoef = np.where(d == self.direction, vcoef, 0.0)
        gam_i = self.Ig + load_A + coul / a.Km
        del_i = vcoef * self.visc
        return self.Ia, self.Ib, gam_i, del_i, a.Ra * gam_i, a.Ra * del_i + self.emf

    def spread_A(self, direction: FloatArray) -> tuple[FloatArray, FloatArray]:
        """How far the effects can move the current above (``up``) and below (``down``) the
        γ of :meth:`coefficients` with friction of sense ``direction`` (P, n), A, each (P, n)
        ≥ 0: the ripple amplitude both ways, and the Stribeck excess (0 … excess above the
        Coulomb level as the speed falls) in the sense of the friction while moving (at the
        start from rest it is already in the breakaway torque)."""
        d = np.asarray(direction)
        moving = ~self.at_rest[:, None]
        up = self.ripple_bound_A + np.where((d > 0) & moving, self.stribeck_A, 0.0)
        down = self.ripple_bound_A + np.where((d < 0) & moving, self.stribeck_A, 0.0)
        return up, down

    def exact(
        self, u: FloatArray, x: FloatArray, load_A: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Current and voltage (each (P, n), A and V) for u, x (each (P,)), with friction of the
        sense of motion at each point: exact for the nominal model, and with effects the worst
        case over the bounded ones (:meth:`spread_A`: the larger magnitude of γ + up, γ − down)."""
        al, be, gi, di, gv, dv = self.coefficients(self.direction, load_A)
        u2, x2 = u[:, None], np.maximum(x, 0.0)[:, None]
        i = al * u2 + be * x2 + gi + di * np.sqrt(x2)
        v = self.act.Ra * (al * u2 + be * x2) + gv + dv * np.sqrt(x2)
        up, down = self.spread_A(self.direction)
        if np.any(up > 0.0) or np.any(down > 0.0):
            shift = np.where(np.abs(i + up) >= np.abs(i - down), up, -down)
            i = i + shift
            v = v + self.act.Ra * shift
        return i, v

    def ripple_A(self, u: FloatArray, x: FloatArray) -> FloatArray:
        """Zero-order-hold current ripple |Kb·n·q̈|·T/(2Ra), (P, n), A, for u, x (each (P,))."""
        return np.abs(self.ripple_a * u[:, None] + self.ripple_b * x[:, None])


def packed_joint_rows(act: ActuatorSet, effects: ArmEffects, limits: PlanningLimits) -> FloatArray:
    """The per-joint parameters of the compiled rows (:mod:`planner.trajectory.rows_kernel`,
    rows ``JP_*``), (JP_SIZE, n): as :meth:`PathDynamics.coefficients` and
    :meth:`PathDynamics.spread_A` read them."""
    jp = np.zeros((rk.JP_SIZE, len(act.names)))
    sx = effects.stribeck_excess_Nm
    jp[rk.JP_RA], jp[rk.JP_KM] = act.Ra, act.Km
    jp[rk.JP_CP], jp[rk.JP_CN] = act.coulomb_pos_Nm, act.coulomb_neg_Nm
    jp[rk.JP_BRKP] = np.maximum(act.stiction_Nm, act.coulomb_pos_Nm + sx)
    jp[rk.JP_BRKN] = -np.maximum(act.stiction_Nm, -act.coulomb_neg_Nm + sx)
    jp[rk.JP_BP], jp[rk.JP_BN] = act.viscous_pos, act.viscous_neg
    jp[rk.JP_SX_A] = sx / act.Km
    jp[rk.JP_RIP_A] = np.abs(effects.ripple_amplitude_Nm) / act.Km
    jp[rk.JP_I], jp[rk.JP_V] = limits.current_A, limits.voltage_V
    return jp


class MotorLimitConstraint:
    """Voltage, current and no-load-speed limits of every joint as the rows of one toppra
    constraint (:func:`planner.trajectory.toppra_backend.toppra_constraint` hands it to toppra's
    own classes; the default, compiled engine reads :meth:`packed_rows` and needs no toppra).

    The rows are linear in (u, x) after the √x convexification described in the module
    docstring, around the reference ``x_ref`` set with :meth:`set_reference`. Rows have the form
    a·u + b·x + c ≤ 0 (toppra's v = a u + b x + c with F = I, g = 0), with the interpolation
    discretisation.

    The current rows are |i ± ripple| ≤ I_lim (the zero-order-hold ripple of
    :class:`PathDynamics`), i.e. four rows per joint.

    Args:
        dyn: the path dynamics at the grid points.
        limits: the limits.
        voltage_rows: False drops the voltage limit — a constant peak-torque (current) limit
            with the no-load speed as a velocity limit, as planners without a motor model do;
            only for comparisons.
    """

    def __init__(
        self, dyn: PathDynamics, limits: PlanningLimits, voltage_rows: bool = True
    ) -> None:
        self.dyn = dyn
        self.limits = limits
        self.voltage_rows = voltage_rows
        P, n = dyn.q.shape
        # Friction senses to cover at each grid point: the senses of q' here and at the
        # neighbours (a joint that reverses between grid points meets both).
        d = dyn.direction
        prev = np.vstack([d[:1], d[:-1]])
        nxt = np.vstack([d[1:], d[-1:]])
        stack = np.stack([prev, d, nxt])
        self.d_lo = np.min(stack, axis=0)
        self.d_hi = np.max(stack, axis=0)
        self.x_ref = np.full(P, 1.0)
        self.load_A = np.zeros((P, n))
        self.scale_V = np.ones((P, n))
        self.scale_I = np.ones((P, n))
        self._rows_cache: (
            tuple[FloatArray, FloatArray, FloatArray, list[tuple[FloatArray, FloatArray, int]]]
            | None
        ) = None
        self._packed: tuple[FloatArray, ...] | None = None
        # The compiled rows (rows_kernel): the per-joint parameters and the friction senses.
        self._jp = packed_joint_rows(dyn.act, dyn.effects, limits)
        two = bool(np.any(self.d_lo != self.d_hi))
        self._senses = np.ascontiguousarray(
            np.stack([self.d_lo, self.d_hi]) if two else self.d_lo[None], dtype=float
        )
        self._at_rest = dyn.at_rest.astype(float)
        self._format_string = "    Kind: DC motor voltage/current/speed limits\n"

    def set_reference(
        self,
        x_ref: FloatArray,
        load_A: FloatArray | None = None,
        scale_V: FloatArray | None = None,
        scale_I: FloatArray | None = None,
    ) -> None:
        """Linearise around ``x_ref`` (P,); set the load current (P, n) and local limit scales
        (P, n) in (0, 1] (the midpoint tightening)."""
        floor = np.maximum(1e-6 * np.minimum(self.dyn.x_max, 1e4), 1e-12)
        self.x_ref = np.clip(np.asarray(x_ref, dtype=float), floor, self.dyn.x_max)
        if load_A is not None:
            self.load_A = load_A
        if scale_V is not None:
            self.scale_V = scale_V
        if scale_I is not None:
            self.scale_I = scale_I
        self._rows_cache = None
        self._packed = None

    def packed_rows(self) -> tuple[FloatArray, ...]:
        """The rows of :meth:`rows` from the compiled kernel
        (:func:`planner.trajectory.rows_kernel.motor_rows`: the same numbers): a, b, c, |δ|, L
        (each (P, M)) and the √x bound of each column (M,). Computed once per reference."""
        if self._packed is None:
            d = self.dyn
            self._packed = rk.motor_rows(
                d.Ia,
                d.Ib,
                d.Ig,
                np.ascontiguousarray(self.load_A, dtype=float),
                d.emf,
                d.visc,
                d.ripple_a,
                d.ripple_b,
                d.direction,
                self._at_rest,
                self._senses,
                self.x_ref,
                d.x_max,
                np.ascontiguousarray(self.scale_V, dtype=float),
                np.ascontiguousarray(self.scale_I, dtype=float),
                self._jp,
                self.voltage_rows,
            )
        return self._packed

    def packed_gap(self, u: FloatArray, x: FloatArray, active_tol: float = 1e-3) -> float:
        """:meth:`linearisation_gap` on :meth:`packed_rows` (compiled; the same number)."""
        a, b, c, dabs, lim, kind = self.packed_rows()
        return float(
            rk.linearisation_gap(
                a,
                b,
                c,
                dabs,
                lim,
                kind,
                self.x_ref,
                self.dyn.x_max,
                np.ascontiguousarray(u, dtype=float),
                np.ascontiguousarray(x, dtype=float),
                active_tol,
            )
        )

    def rows(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """a, b, c of the rows a·u + b·x + c ≤ 0 at the grid points, each shape (P, m)."""
        a, b, c, _ = self._rows()
        return a, b, c

    def _rows(
        self,
    ) -> tuple[FloatArray, FloatArray, FloatArray, list[tuple[FloatArray, FloatArray, int]]]:
        """:meth:`rows`, and per block of n columns: (|δ| (P, n), the limit L (P, n), which
        √x bound it takes: 0 tangent, 1 the chord on [0, x_r], 2 the chord on [x_r, X_max]).
        Computed once per reference."""
        if self._rows_cache is None:
            self._rows_cache = self._build_rows()
        return self._rows_cache

    def _build_rows(
        self,
    ) -> tuple[FloatArray, FloatArray, FloatArray, list[tuple[FloatArray, FloatArray, int]]]:
        dyn, lim = self.dyn, self.limits
        xr = self.x_ref
        xm = np.maximum(dyn.x_max, xr)
        lines = [sqrt_bound_line(xr, xr), sqrt_bound_line(0.0 * xr, xr), sqrt_bound_line(xr, xm)]
        a_out, b_out, c_out = [], [], []
        meta: list[tuple[FloatArray, FloatArray, int]] = []
        # A second friction sense only where a joint reverses (never on a straight line).
        senses = (self.d_lo, self.d_hi) if np.any(self.d_lo != self.d_hi) else (self.d_lo,)
        Ra = dyn.act.Ra
        for d in senses:
            al, be, gi, di, gv, dv = dyn.coefficients(d, self.load_A)
            up, down = dyn.spread_A(d)
            ra, rb = dyn.ripple_a, dyn.ripple_b
            one = np.ones_like(Ra)
            rows = [
                (al + ra, be + rb, gi, di, lim.current_A * self.scale_I, one),
                (al - ra, be - rb, gi, di, lim.current_A * self.scale_I, one),
            ]
            if self.voltage_rows:
                rows.append((Ra * al, Ra * be, gv, dv, lim.voltage_V * self.scale_V, Ra))
            for A, B, G, D, L, k_e in rows:
                # The row with σ = sign(δ) (σδ ≥ 0) takes the tangent, the other the two chords.
                # Each row takes the effects' spread on its own side (σ·γ at its largest).
                sg = np.where(D >= 0.0, 1.0, -1.0)
                worst = k_e * np.where(sg > 0.0, up, down)
                worst_neg = k_e * np.where(sg > 0.0, down, up)
                p, r = lines[0][0][:, None], lines[0][1][:, None]
                a_out.append(sg * A)
                b_out.append(sg * (B + D * r))
                c_out.append(sg * (G + D * p) + worst - L)
                meta.append((np.abs(D), L, 0))
                for k in (1, 2):
                    p, r = lines[k][0][:, None], lines[k][1][:, None]
                    a_out.append(-sg * A)
                    b_out.append(-sg * (B + D * r))
                    c_out.append(-sg * (G + D * p) + worst_neg - L)
                    meta.append((np.abs(D), L, k))
        a = np.concatenate(a_out, axis=1)
        b = np.concatenate(b_out, axis=1)
        c = np.concatenate(c_out, axis=1)
        return a, b, c, meta

    def linearisation_gap(self, u: FloatArray, x: FloatArray, active_tol: float = 1e-3) -> float:
        """How much the √x bounds around the current reference cost at a solution (u (P−1,),
        x (P,)): the largest |δ|·|bound − √x| / L over the rows that bind there (linear slack
        ≤ ``active_tol``·L, with the u of the segment before and after each point). Rows that
        do not bind cost nothing; 0 when x = x_ref. Once it is below the convexification's
        ``tol``, no new reference can free more than that fraction of a binding limit."""
        a, b, c, meta = self._rows()
        xx = np.clip(np.asarray(x, dtype=float), 0.0, self.dyn.x_max)
        sq = np.sqrt(xx)
        xr = self.x_ref
        xm = np.maximum(self.dyn.x_max, xr)
        err = []
        for k, (lo, hi) in enumerate(((xr, xr), (0.0 * xr, xr), (xr, xm))):
            p, r = sqrt_bound_line(lo, hi)
            err.append((p + r * xx - sq) if k == 0 else (sq - p - r * xx))
        uu = np.asarray(u, dtype=float)
        gap = 0.0
        for u_pt in (np.concatenate([uu, uu[-1:]]), np.concatenate([uu[:1], uu])):
            val = a * u_pt[:, None] + b * xx[:, None] + c
            col = 0
            for dabs, L, line in meta:
                w = dabs.shape[1]
                binding = -val[:, col : col + w] <= active_tol * L
                cost = dabs * err[line][:, None] / L
                if np.any(binding):
                    gap = max(gap, float(np.max(np.where(binding, cost, 0.0))))
                col += w
        return gap

    def compute_constraint_params(
        self, path: JointPath, gridpoints: FloatArray, *args: object, **kwargs: object
    ) -> tuple[object, ...]:
        """toppra's hook: the rows at the grid points (interpolation scheme) and the speed bound."""
        from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate

        a, b, c = self.rows()
        m = a.shape[1]
        F = np.eye(m)
        g = np.zeros(m)
        xbound = np.column_stack([np.zeros_like(self.dyn.x_max), self.dyn.x_max])
        return tuple(
            canlinear_colloc_to_interpolate(
                # its 6th/7th arguments come back in the same places: (ubound, xbound) here
                a,
                b,
                c,
                F,
                g,
                None,
                xbound,
                np.asarray(gridpoints),
                identical=True,
            )
        )
