"""Minimum-time rest-to-rest motion as an optimal control problem (CasADi + IPOPT).

The reference optimum for a move ``q_from → q_to``: the path is free between the endpoints, the
model is the full coupled one (the seed's closed forms, :mod:`planner.dynamics.closed_form`) and
the limits are the ones toppra honours, per joint and at every instant:

- terminal voltage ``|V| ≤ V_max`` with ``V = Ra·i + Kb·θ̇m`` and
  ``Km·i = Jm·n·q̈ + τ_joint/(n·η) + η_f(θ̇m)`` (6.19–6.32, friction 7.11);
- peak current ``|i| + Kb·n·|q̈|·T/(2Ra) ≤ I_lim`` (the current ripple inside one hold period T
  of the 1 kHz controller, as toppra's rows); no-load speed ``|q̇| ≤ joint_speed_limit``; travel
  limits. V_lim and I_lim are the planning limits toppra gets (``PlanningLimits``: V_max and
  I_peak less the feedback headroom and reserve), so that the two optima compare fairly.

Transcription (why this one). The unknowns are the duration T and the joint positions and
velocities at N + 1 nodes; between nodes each joint follows the cubic Hermite
polynomial of its node values, so q̈ is linear inside an interval and may jump at nodes (the
armature inductance is neglected, La = 0, so the current — hence q̈ — can jump). The model is
used in its inverse form τ = M(q) q̈ + h(q, q̇) + g(q), which is exactly equivalent to the
forward dynamics and keeps the NLP small and smooth: no integrator, no matrix inverse. The
limits are imposed at ``checks_per_interval`` points of every interval (both ends, since q̈ jumps,
and inside), and the result is then checked on a fine grid in the exact model.

Mesh and check points. N = 60 intervals, end-refined: node times T·φ(k/N) with φ a blend of
the identity and a cosine (:meth:`OcpSolver.mesh`), so the first and last intervals are ~0.2 %
of T, where the motors' electrical and mechanical transients are, and the cruise intervals
~2 %. The limits are imposed at 9 points in each of the 6 intervals at either end and at 5
elsewhere (the peaks between check points at the ends of the acceleration phase otherwise
exceed the limit by ~6e-4 and force a second solve). Fewer intervals were measured and
rejected: with N = 40 or 50 the Hermite profile can no longer follow toppra's bang-bang
switching closely and the OCP came out slower than toppra's straight line by up to 0.15 %
(N = 40; 0.09 % with N = 50; the "never slower" criterion allows 0.1 %); 3–4 check points
per interval need more second solves, whose tightened limits made the OCP slower than toppra
in up to 9 of 20 moves.

Solver settings (measured on 20 seeded moves per arm, ``benchmarks/trajectories.py``). The cost
of a solve is IPOPT's iterations (60–75 % of it the MUMPS factorisation of the ~6.5k KKT
system, 15–20 % the function evaluations), so the settings aim at fewer iterations from the
toppra warm start, which is already within ~0.1 % of the optimum on most moves:

- the warm start is toppra's profile evaluated at the nodes to second order (q, q̇ from the
  sample before the node plus its q̈), and its duration is the true end of the motion rather
  than the next 1 kHz tick (:func:`_warm_nodes`);
- ``mu_strategy monotone`` with ``mu_init 1e-6``: the barrier starts small. With the default
  (adaptive) rule or a large initial mu the ~6k barrier terms first drag T several per cent
  above the optimum and IPOPT spends 25–150 iterations walking back;
- ``warm_start_init_point yes`` with the variables and slacks pushed only 1e-4 into their
  bounds: median/max iterations on the trailer arm 15/27, against 17/46 with IPOPT's 1e-3,
  20/61 with 1e-2 and 16/31 with 1e-6 (the warm start sits on its active limits; pushed far
  it loses them, pushed too little the first steps out of its few violated rows get short).
  The first solve starts from zero multipliers; a second solve (after the fine-grid check
  tightened a limit) starts from the first one's multipliers, which saves 20–40 % of its
  iterations. Both come from the same call, so the result depends only on the inputs
  (deterministic); multipliers are never carried over from an earlier, different move, which
  would make a plan depend on what was solved before it;
- ``tol 1e-6``: the constraint rows are scaled to the limit, so 1e-6 is far below the 2e-4
  margin, and T is converged to ~1e-6 relative.

Rejected after measuring: the limited-memory Hessian (more time per iteration and a failure
to converge in 400 iterations), other MUMPS orderings and scalings (within the noise), and
CasADi's ``jit`` (compiling the NLP's derivatives took ~8 min on this machine, for a gain
capped at the ~20 % spent in function evaluations). The SX graph is expanded (``expand``).

Coulomb friction (non-smooth at q̇ = 0). The sense of motion of each joint is fixed to the sign
of its displacement and ``sense_i·q̇_i ≥ 0`` is imposed, so friction is the smooth branch of 7.11
for that sense everywhere in the feasible set. Every monotone path — the straight line toppra
follows among them — is feasible, so the optimum is never slower than toppra's (up to the
discretisation). A joint whose displacement is zero is held still (q̇ = 0); its friction is then
taken as zero (the motor supplies the whole holding torque: conservative, stiction only helps).
At the instants a moving joint starts and stops (q̇ = 0) friction is set-valued (stiction); the
OCP and the exact check both use the limit from inside the motion.

The NLP is built once per arm, payload and N (``OcpSolver``, ~2–5 s; :func:`solve_ocp` caches
it) with the friction senses as parameters and the endpoints as bounds, so a solve costs only
IPOPT.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Protocol

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from planner.dynamics.actuator import ActuatorSet
from planner.dynamics.closed_form import ClosedFormDynamics, casadi_dynamics, resolve_payload_kg
from planner.errors import InfeasibleError, InputError
from planner.machines.schema import ArmModel
from planner.trajectory.constraints import PlanningLimits

__all__ = [
    "OcpSolution",
    "OcpSolver",
    "WarmStart",
    "motor_voltage_V",
    "solve_ocp",
]

FloatArray = NDArray[np.float64]

#: Default number of intervals (see the module docstring for why 60).
DEFAULT_INTERVALS = 60
#: Intervals at either end of the move where the limits are checked twice as densely.
DENSE_END_INTERVALS = 6
#: Voltage head-room kept in the NLP so that the limit holds between check points too.
VOLTAGE_MARGIN = 2.0e-4
#: Fine-grid check: samples per interval and the tolerated excess over V_max (fraction).
CHECK_SAMPLES = 24
CHECK_TOL = 5.0e-4


class WarmStart(Protocol):
    """Anything with a sampled joint trajectory (e.g. toppra's ``JointTrajectory``).

    Attributes: ``time_s`` (T,), s, from 0; ``q`` (T, n), m|rad; ``qd`` (T, n), m/s|rad/s;
    ``qdd`` (T, n), m/s²|rad/s² (for a second-order guess).
    """

    @property
    def time_s(self) -> FloatArray: ...
    @property
    def q(self) -> FloatArray: ...
    @property
    def qd(self) -> FloatArray: ...
    @property
    def qdd(self) -> FloatArray: ...


class OcpSolveError(InfeasibleError):
    """IPOPT found no feasible minimum-time motion (``status`` is IPOPT's return status)."""

    def __init__(self, status: str, message: str, hint: str = "") -> None:
        self.status = status
        super().__init__("ocp", f"IPOPT status {status}", message, hint)


@dataclass(frozen=True)
class OcpSolution:
    """A minimum-time rest-to-rest motion.

    The motion is piecewise cubic Hermite in time between the (end-refined) nodes;
    :meth:`evaluate` gives it at any time and :meth:`sample` on a regular grid.

    Attributes:
        duration_s: minimum time T, s.
        node_time_s: node times, shape (N + 1,), s.
        q_nodes: joint positions at the nodes, shape (N + 1, n), m|rad, joint order.
        qd_nodes: joint velocities at the nodes, shape (N + 1, n), m/s|rad/s.
        sense: sense of motion per joint, shape (n,), +1, −1 or 0 (held).
        max_voltage_V: largest |terminal voltage| on the fine check grid (exact model), (n,).
        max_current_A: largest |current| on the fine check grid, shape (n,), A.
        max_speed_ratio: largest |q̇| / no-load speed on the check grid, shape (n,).
        voltage_ok: every joint's voltage ≤ V_max·(1 + CHECK_TOL) on the check grid.
        solve_time_s: wall time of the IPOPT solve, s.
        iterations: IPOPT iterations.
        status: IPOPT's return status.
        warm_started: started from a given trajectory rather than the built-in guess.
        current_ok: every joint's |i| + ZOH ripple ≤ I_lim·(1 + CHECK_TOL) on the check grid.
    """

    duration_s: float
    node_time_s: FloatArray
    q_nodes: FloatArray
    qd_nodes: FloatArray
    sense: FloatArray
    max_voltage_V: FloatArray
    max_current_A: FloatArray
    max_speed_ratio: FloatArray
    voltage_ok: bool
    solve_time_s: float
    iterations: int
    status: str
    warm_started: bool
    current_ok: bool = True
    _extra: dict[str, object] = field(default_factory=dict, repr=False, compare=False)

    def evaluate(self, time_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """q, q̇, q̈ at ``time_s`` (shape (K,), s, clipped to [0, T]); each (K, n).

        At a node q̈ is the value of the interval that starts there (the last node: the one
        that ends there).
        """
        t = np.clip(np.asarray(time_s, dtype=float).reshape(-1), 0.0, self.duration_s)
        n_int = self.node_time_s.size - 1
        if self.duration_s <= 0.0 or n_int == 0:
            z = np.zeros((t.size, self.q_nodes.shape[1]))
            return np.repeat(self.q_nodes[:1], t.size, axis=0), z, z.copy()
        k = np.clip(np.searchsorted(self.node_time_s, t, side="right") - 1, 0, n_int - 1)
        h = np.diff(self.node_time_s)[k]
        tau = (t - self.node_time_s[k]) / h
        return _hermite(self.q_nodes, self.qd_nodes, k, tau, h)

    def sample(
        self, rate_hz: float = 1000.0
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(time_s (K,), q, qd, qdd (K, n))`` at ``rate_hz`` from 0 to T inclusive.

        The last sample is the arm at rest at the goal (q̈ = 0: the motion has ended), so that
        an inverse model that sets friction to zero at q̇ = 0 does not see the braking
        acceleration without the friction that helps it.
        """
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise InputError(f"rate_hz must be > 0, got {rate_hz}")
        k = max(1, math.ceil(self.duration_s * rate_hz - 1e-9))
        t = np.linspace(0.0, self.duration_s, k + 1) if self.duration_s > 0 else np.zeros(1)
        q, qd, qdd = self.evaluate(t)
        qdd[-1] = 0.0
        return t, q, qd, qdd


def _hermite(
    Q: FloatArray, QD: FloatArray, k: NDArray[np.int_], tau: FloatArray, h_s: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Cubic Hermite interpolation in interval ``k`` (length ``h_s``) at fraction ``tau``."""
    q0, q1, v0, v1 = Q[k], Q[k + 1], QD[k], QD[k + 1]
    s = tau[:, None]
    h = np.asarray(h_s, dtype=float).reshape(-1)[:, None]
    s2, s3 = s * s, s * s * s
    q = (
        (2 * s3 - 3 * s2 + 1) * q0
        + (s3 - 2 * s2 + s) * h * v0
        + (-2 * s3 + 3 * s2) * q1
        + (s3 - s2) * h * v1
    )
    qd = (6 * s2 - 6 * s) * (q0 - q1) / h + (3 * s2 - 4 * s + 1) * v0 + (3 * s2 - 2 * s) * v1
    qdd = (12 * s - 6) * (q0 - q1) / h**2 + (6 * s - 4) * v0 / h + (6 * s - 2) * v1 / h
    return q, qd, qdd


def motor_voltage_V(
    act: ActuatorSet,
    qd: FloatArray,
    qdd: FloatArray,
    tau_joint: FloatArray,
    sense: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Terminal voltage and current (each (K, n): V, A) in the exact model (6.32, 7.11).

    ``qd``, ``qdd``, ``tau_joint``: (K, n) joint units. Friction takes its sign from q̇, and
    where q̇ = 0 from ``sense`` (+1/−1; 0: no friction), i.e. the limit from inside the motion.
    """
    w = act.motor_speed(qd)
    s = np.where(w > 0.0, 1.0, np.where(w < 0.0, -1.0, np.broadcast_to(sense, w.shape)))
    fric = np.where(
        s > 0.0,
        act.coulomb_pos_Nm + act.viscous_pos * w,
        np.where(s < 0.0, act.coulomb_neg_Nm + act.viscous_neg * w, 0.0),
    )
    tau_m = act.J_motor_kg_m2 * act.n * qdd + tau_joint / (act.n * act.efficiency) + fric
    i = tau_m / act.Km
    return act.Ra * i + act.Kb * w, i


def _hermite_sx(
    q0: ca.SX, q1: ca.SX, v0: ca.SX, v1: ca.SX, h: ca.SX, s: float
) -> tuple[ca.SX, ca.SX, ca.SX]:
    s2, s3 = s * s, s * s * s
    q = (
        (2 * s3 - 3 * s2 + 1) * q0
        + (s3 - 2 * s2 + s) * h * v0
        + (-2 * s3 + 3 * s2) * q1
        + (s3 - s2) * h * v1
    )
    qd = (6 * s2 - 6 * s) * (q0 - q1) / h + (3 * s2 - 4 * s + 1) * v0 + (3 * s2 - 2 * s) * v1
    qdd = (12 * s - 6) * (q0 - q1) / h**2 + (6 * s - 4) * v0 / h + (6 * s - 2) * v1 / h
    return q, qd, qdd


class OcpSolver:
    """The minimum-time NLP of one arm with one payload, built once and solved many times.

    Args:
        arm: the arm (a structure the seed's closed forms cover: PRR or PPR).
        payload_kg: point mass at the tool tip, kg (default: the arm's default payload).
        n_intervals: number of time intervals N (≥ 4); 40–60 is a good trade.
        checks_per_interval: points per interval where the limits are imposed (≥ 2: both ends).
        tol: IPOPT tolerance (the rows are scaled to their limits; T converges to about it).
        max_iter: IPOPT iteration limit.

    Raises:
        InputError: bad payload, too few intervals, or an arm the closed forms do not cover.
    """

    def __init__(
        self,
        arm: ArmModel,
        payload_kg: float | None = None,
        n_intervals: int = DEFAULT_INTERVALS,
        checks_per_interval: int = 5,
        tol: float = 1e-6,
        max_iter: int = 400,
    ) -> None:
        if n_intervals < 4:
            raise InputError(f"n_intervals must be ≥ 4, got {n_intervals}")
        if checks_per_interval < 2:
            raise InputError(f"checks_per_interval must be ≥ 2, got {checks_per_interval}")
        self.arm = arm
        self.payload_kg = resolve_payload_kg(arm, payload_kg)
        self.dyn: ClosedFormDynamics = casadi_dynamics(arm, self.payload_kg)
        self.act = ActuatorSet(arm)
        self.n_intervals = int(n_intervals)
        c = int(checks_per_interval)
        # The fast motor transients and the ends of the acceleration phases sit in the first
        # and last few intervals: check twice as densely there.
        dense = DENSE_END_INTERVALS
        self.checks = [
            np.linspace(0.0, 1.0, 2 * c - 1 if min(k, n_intervals - 1 - k) < dense else c)
            for k in range(n_intervals)
        ]
        self.dof = arm.dof
        self.lower = np.array([j.lower.v for j in arm.joints])
        self.upper = np.array([j.upper.v for j in arm.joints])
        self.qd_max = self.act.joint_speed_limit()
        self.mesh_beta = 0.9
        self._build(tol, max_iter)

    # -- NLP -------------------------------------------------------------------------------
    def _build(self, tol: float, max_iter: int) -> None:
        n, N, a = self.dof, self.n_intervals, self.act
        T = ca.SX.sym("T")
        Q = ca.SX.sym("Q", n, N + 1)
        V = ca.SX.sym("QD", n, N + 1)
        sp = ca.SX.sym("sense_pos", n)  # 1 where the joint moves in +, else 0
        sn = ca.SX.sym("sense_neg", n)
        wfrac = ca.SX.sym("interval_fractions", N)  # h_k = T·w_k, Σ w = 1
        vinv = ca.SX.sym("inverse_voltage_limit", n)  # 1 / V_lim per joint, 1/V
        iinv = ca.SX.sym("inverse_current_limit", n)  # 1 / I_lim per joint, 1/A
        ripple = ca.SX.sym("zoh_ripple", n)  # Kb·n·T/(2Ra), A per joint unit of acceleration
        g_volt, g_curr, g_speed = [], [], []
        J_n = ca.DM(a.J_motor_kg_m2 * a.n)
        inv_ne = ca.DM(1.0 / (a.n * a.efficiency))
        n_dm, Km, Kb, Ra = ca.DM(a.n), ca.DM(a.Km), ca.DM(a.Kb), ca.DM(a.Ra)
        cp, cn = ca.DM(a.coulomb_pos_Nm), ca.DM(a.coulomb_neg_Nm)
        vp, vn = ca.DM(a.viscous_pos), ca.DM(a.viscous_neg)
        for k in range(N):
            h = T * wfrac[k]
            for s in self.checks[k]:
                q, qd, qdd = _hermite_sx(Q[:, k], Q[:, k + 1], V[:, k], V[:, k + 1], h, float(s))
                tau = self.dyn.tau_expr(q, qd, qdd)
                w = n_dm * qd
                fric = sp * (cp + vp * w) + sn * (cn + vn * w)
                tau_m = J_n * qdd + tau * inv_ne + fric
                i = tau_m / Km
                g_volt.append((Ra * i + Kb * w) * vinv)
                # |i| + ripple·|q̈| ≤ I_lim: the current strays by that much inside a hold
                # period of the controller (as toppra's rows, constraints.PathDynamics).
                g_curr.append((i + ripple * qdd) * iinv)
                g_curr.append((i - ripple * qdd) * iinv)
            # q̇ is quadratic in an interval: its Bernstein coefficients (q̇_k, m, q̇_k+1) bound
            # it, so |m| ≤ q̇_max (with the node bounds) holds the speed limit everywhere in the
            # interval, not only at check points (a cruise at the no-load speed would otherwise
            # overshoot between them and the fine check would lower the limit for the whole move).
            _, qd_mid, _ = _hermite_sx(Q[:, k], Q[:, k + 1], V[:, k], V[:, k + 1], h, 0.5)
            g_speed.append(2.0 * qd_mid - 0.5 * (V[:, k] + V[:, k + 1]))
        g = ca.vertcat(*g_volt, *g_curr, *g_speed)
        # A whisper of smoothness: joints with slack have many optimal profiles; this picks the
        # gentlest without moving T (weight ~1e-6 of the objective's scale).
        dq = ca.vec(V[:, 1:] - V[:, :-1]) / ca.repmat(ca.DM(self.qd_max), N, 1)
        f = T + 1e-6 * ca.sumsqr(dq) / N
        x = ca.vertcat(T, ca.vec(Q), ca.vec(V))
        p = ca.vertcat(sp, sn, wfrac, vinv, iinv, ripple)
        opts: dict[str, str | float | bool] = {
            "expand": True,
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.linear_solver": "mumps",
            "ipopt.tol": tol,
            "ipopt.acceptable_tol": 1e-5,
            "ipopt.acceptable_iter": 5,
            "ipopt.max_iter": max_iter,
            "ipopt.nlp_scaling_method": "gradient-based",
            # Start near the optimum and stay there (module docstring, "Solver settings").
            "ipopt.mu_strategy": "monotone",
            "ipopt.mu_init": 1e-6,
            "ipopt.warm_start_init_point": "yes",
            "ipopt.warm_start_bound_push": 1e-4,
            "ipopt.warm_start_bound_frac": 1e-4,
            "ipopt.warm_start_slack_bound_push": 1e-4,
            "ipopt.warm_start_slack_bound_frac": 1e-4,
        }
        self._solver = ca.nlpsol("min_time", "ipopt", {"x": x, "p": p, "f": f, "g": g}, opts)
        self._n_volt = len(g_volt) * n
        self._n_speed = len(g_speed) * n
        self._n_speed_pts = len(g_speed)
        self._tau_map = self.dyn.tau

    def _unpack(self, x: FloatArray) -> tuple[float, FloatArray, FloatArray]:
        n, N = self.dof, self.n_intervals
        T = float(x[0])
        Q = x[1 : 1 + n * (N + 1)].reshape(N + 1, n)
        V = x[1 + n * (N + 1) :].reshape(N + 1, n)
        return T, Q, V

    def mesh(self, duration_s: float) -> FloatArray:
        """Interval lengths as fractions of T, shape (N,), summing to 1.

        Node times ``T·φ(k/N)`` with φ(u) = (1 − β)·u + β·(1 − cos πu)/2: denser at both ends,
        where the motors' fast transients are (the mechanical time constants are ~10 ms, far
        below T/N), coarser in the cruise; β = ``self.mesh_beta``.
        """
        u = np.linspace(0.0, 1.0, self.n_intervals + 1)
        b = self.mesh_beta
        phi = (1.0 - b) * u + b * 0.5 * (1.0 - np.cos(np.pi * u))
        return np.diff(phi)

    def _guess(
        self, q0: FloatArray, q1: FloatArray, warm: WarmStart | None, w: FloatArray
    ) -> tuple[FloatArray, bool]:
        n = self.dof
        if warm is not None:
            t = np.asarray(warm.time_s, dtype=float).reshape(-1)
            wq = np.asarray(warm.q, dtype=float).reshape(t.size, n)
            wv = np.asarray(warm.qd, dtype=float).reshape(t.size, n)
            if t.size >= 2 and t[-1] > 0.0 and np.all(np.isfinite(wq)) and np.all(np.isfinite(wv)):
                wa = np.asarray(warm.qdd, dtype=float).reshape(t.size, n)
                Q, V, T0 = _warm_nodes(t, wq, wv, wa, w)
                Q[0], Q[-1], V[0], V[-1] = q0, q1, 0.0, 0.0
                return np.concatenate([[T0], Q.reshape(-1), V.reshape(-1)]), True
        # Smooth-step straight line at ~half the no-load speed of the slowest joint.
        dq = q1 - q0
        T0 = max(float(np.max(np.abs(dq) / (0.5 * self.qd_max))), 1e-3)
        u = np.concatenate([[0.0], np.cumsum(w)])[:, None]
        Q = q0 + dq * (3 * u**2 - 2 * u**3)
        V = dq * (6 * u - 6 * u**2) / T0
        return np.concatenate([[T0], Q.reshape(-1), V.reshape(-1)]), False

    def solve(
        self,
        q_from: FloatArray,
        q_to: FloatArray,
        warm_start: WarmStart | None = None,
        voltage_headroom: float = 0.0,
        current_headroom: float = 0.0,
        limits: PlanningLimits | None = None,
    ) -> OcpSolution:
        """Minimum-time rest-to-rest motion from ``q_from`` to ``q_to`` (each (n,), m|rad).

        ``voltage_headroom``, ``current_headroom``: fraction of V_max / I_peak kept free (for
        the feedback of the controller that will track the plan), in [0, 0.5). ``limits``:
        the planning limits to use instead (voltage, current and control period, exactly as
        toppra gets them, e.g. from ``plan_move``); the headrooms are then ignored. The
        current limit includes the controller's zero-order-hold ripple Kb·n·|q̈|·T/(2Ra), as
        toppra's rows do, with T = ``limits.control_period_s`` (default 1 ms).

        Raises:
            InputError: wrong length, non-finite values or an endpoint outside the joint limits.
            OcpSolveError: IPOPT found no feasible motion (e.g. a joint cannot move its load).
        """
        q0 = _check_q(self.arm, q_from, "q_from", self.lower, self.upper)
        q1 = _check_q(self.arm, q_to, "q_to", self.lower, self.upper)
        dq = q1 - q0
        scale = np.minimum(np.maximum(self.upper - self.lower, 1e-9), 1.0e3)
        sense = np.where(np.abs(dq) <= 1e-9 * scale, 0.0, np.sign(dq))
        if not np.any(sense):
            return self._zero(q0)
        w = self.mesh(1.0)
        x0, warm = self._guess(q0, q1, warm_start, w)
        if limits is None:
            limits = PlanningLimits.from_actuators(self.act, voltage_headroom, current_headroom)
        v_plan = np.asarray(limits.voltage_V, dtype=float)
        i_plan = np.asarray(limits.current_A, dtype=float)
        a = self.act
        ripple = a.Kb * a.n * 0.5 * float(limits.control_period_s) / a.Ra
        v_lim = v_plan * (1.0 - VOLTAGE_MARGIN)
        i_lim = i_plan * (1.0 - VOLTAGE_MARGIN)
        qd_lim = self.qd_max * (1.0 - VOLTAGE_MARGIN)
        total_time, total_iter = 0.0, 0
        lam: tuple[FloatArray, FloatArray] | None = None
        # The limits hold at the check points; between them the exact model may exceed them by
        # a fraction of a percent. If the fine-grid check finds that, tighten the limits of the
        # joints at fault by the excess and re-solve from the solution and its multipliers
        # (rarely needed, rarely more than once).
        for _attempt in range(3):
            x, status, t_solve, iters, lam = self._solve_once(
                q0, q1, sense, x0, w, v_lim, qd_lim, i_lim, ripple, lam
            )
            total_time += t_solve
            total_iter += iters
            T, Q, V = self._unpack(x)
            node_t = T * np.concatenate([[0.0], np.cumsum(w)])
            node_t[-1] = T
            vmax, imax, sratio, irip = self.check(node_t, Q, V, sense, ripple=ripple)
            over_v = vmax / v_plan - 1.0
            over_i = irip / i_plan - 1.0
            over_s = sratio - 1.0
            if max(over_v.max(), over_i.max(), over_s.max()) <= CHECK_TOL:
                break
            for lim, over in ((v_lim, over_v), (i_lim, over_i), (qd_lim, over_s)):
                lim *= 1.0 - np.maximum(over, 0.0) - np.where(over > 0, 5e-4, 0.0)
            x0 = x
        return OcpSolution(
            duration_s=T,
            node_time_s=node_t,
            q_nodes=Q,
            qd_nodes=V,
            sense=sense,
            max_voltage_V=vmax,
            max_current_A=imax,
            max_speed_ratio=sratio,
            voltage_ok=bool(np.all(over_v <= CHECK_TOL)),
            solve_time_s=total_time,
            iterations=total_iter,
            status=status,
            warm_started=warm,
            current_ok=bool(np.all(over_i <= CHECK_TOL)),
        )

    def _solve_once(
        self,
        q0: FloatArray,
        q1: FloatArray,
        sense: FloatArray,
        x0: FloatArray,
        w: FloatArray,
        v_lim: FloatArray,
        qd_lim: FloatArray,
        i_lim: FloatArray,
        ripple: FloatArray,
        lam: tuple[FloatArray, FloatArray] | None = None,
    ) -> tuple[FloatArray, str, float, int, tuple[FloatArray, FloatArray]]:
        """One IPOPT solve from ``x0`` (and multipliers ``lam`` = (lam_x, lam_g), default 0).

        Returns the solution, IPOPT's status, wall time, iterations and the multipliers."""
        N = self.n_intervals
        lo_q = np.where(sense != 0, np.minimum(q0, q1), q0)
        hi_q = np.where(sense != 0, np.maximum(q0, q1), q0)
        lo_v = np.where(sense < 0, -qd_lim, 0.0)
        hi_v = np.where(sense > 0, qd_lim, 0.0)
        lbQ, ubQ = np.tile(lo_q, (N + 1, 1)), np.tile(hi_q, (N + 1, 1))
        lbQ[0] = ubQ[0] = q0
        lbQ[-1] = ubQ[-1] = q1
        lbV, ubV = np.tile(lo_v, (N + 1, 1)), np.tile(hi_v, (N + 1, 1))
        lbV[0] = ubV[0] = lbV[-1] = ubV[-1] = 0.0
        lbx = np.concatenate([[1e-4], lbQ.reshape(-1), lbV.reshape(-1)])
        ubx = np.concatenate([[1e4], ubQ.reshape(-1), ubV.reshape(-1)])
        n_vc = self._n_volt
        # Held joints' interior speeds are identically 0 (fixed nodes): give them loose bounds
        # so that IPOPT does not count them as equality constraints.
        lo_g = np.where(sense == 0, -qd_lim, lo_v)
        hi_g = np.where(sense == 0, qd_lim, hi_v)
        # Rows: voltage (n_vc), current ± ripple (2·n_vc), speed.
        lbg = np.concatenate([-np.ones(3 * n_vc), np.tile(lo_g, self._n_speed_pts)])
        ubg = np.concatenate([np.ones(3 * n_vc), np.tile(hi_g, self._n_speed_pts)])
        p = np.concatenate(
            [
                (sense > 0).astype(float),
                (sense < 0).astype(float),
                w,
                1.0 / v_lim,
                1.0 / i_lim,
                ripple,
            ]
        )
        duals: dict[str, FloatArray] = {}
        if lam is not None:
            duals = {"lam_x0": lam[0], "lam_g0": lam[1]}
        t_start = time.perf_counter()
        res = self._solver(
            x0=np.clip(x0, lbx, ubx), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=p, **duals
        )
        solve_time = time.perf_counter() - t_start
        stats = self._solver.stats()
        status = str(stats.get("return_status", "unknown"))
        x = np.asarray(res["x"], dtype=float).reshape(-1)
        if not stats.get("success", False) and status != "Solved_To_Acceptable_Level":
            gv = np.asarray(res["g"], dtype=float).reshape(-1)
            viol = float(np.max(np.maximum(gv - ubg, lbg - gv)))
            raise OcpSolveError(
                status,
                f"no feasible minimum-time motion from {q0.tolist()} to {q1.tolist()} "
                f"(largest constraint violation {viol:.3g}, in units of the limit)",
                "check that every joint can hold and move its load within V_max and I_peak "
                "(e.g. a payload too heavy for joint 1)",
            )
        lam_out = (
            np.asarray(res["lam_x"], dtype=float).reshape(-1),
            np.asarray(res["lam_g"], dtype=float).reshape(-1),
        )
        return x, status, solve_time, int(stats.get("iter_count", -1)), lam_out

    def _zero(self, q0: FloatArray) -> OcpSolution:
        z = np.zeros(self.dof)
        return OcpSolution(
            duration_s=0.0,
            node_time_s=np.zeros(1),
            q_nodes=q0[None, :].copy(),
            qd_nodes=np.zeros((1, self.dof)),
            sense=z.copy(),
            max_voltage_V=z.copy(),
            max_current_A=z.copy(),
            max_speed_ratio=z.copy(),
            voltage_ok=True,
            solve_time_s=0.0,
            iterations=0,
            status="zero_length",
            warm_started=False,
        )

    def check(
        self,
        node_time_s: FloatArray,
        Q: FloatArray,
        V: FloatArray,
        sense: FloatArray,
        samples: int = CHECK_SAMPLES,
        ripple: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Exact-model check on a fine grid: max |V| (V), max |i| (A), max |q̇|/no-load and
        max |i| + ripple·|q̈| (A; ``ripple`` (n,) in A per joint unit of acceleration, default 0),
        each (n,).

        Samples every interval at ``samples`` + 1 points including both ends (q̈ one-sided).
        """
        N = Q.shape[0] - 1
        tau = np.tile(np.linspace(0.0, 1.0, samples + 1), N)
        k = np.repeat(np.arange(N), samples + 1)
        q, qd, qdd = _hermite(Q, V, k, tau, np.diff(node_time_s)[k])
        tj = np.asarray(self._tau_map(q.T, qd.T, qdd.T), dtype=float).T
        volt, cur = motor_voltage_V(self.act, qd, qdd, tj, sense)
        rip = np.zeros(self.dof) if ripple is None else np.asarray(ripple, dtype=float)
        return (
            np.max(np.abs(volt), axis=0),
            np.max(np.abs(cur), axis=0),
            np.max(np.abs(qd), axis=0) / self.qd_max,
            np.max(np.abs(cur) + rip * np.abs(qdd), axis=0),
        )


def _warm_nodes(
    time_s: FloatArray,
    q: FloatArray,
    qd: FloatArray,
    qdd: FloatArray | None,
    fractions: FloatArray,
) -> tuple[FloatArray, FloatArray, float]:
    """A sampled trajectory at the OCP's nodes: ``(Q, V (N + 1, n), duration_s)``.

    ``time_s`` (K,), s; ``q``, ``qd``, ``qdd`` (K, n) joint units (``qdd`` may be None);
    ``fractions`` (N,): interval lengths as fractions of the duration.

    The planned trajectories are sampled at 1 kHz from 0 to the first tick at or after the end
    of the motion, at rest from then on; the duration is the end of the motion (the last moving
    sample plus the time its braking takes to stop it, within one sample period), not the tick.
    The nodes near the ends are a fraction of a millisecond apart, so linear interpolation of
    the samples would give the end intervals accelerations far from toppra's; with ``qdd`` the
    node values are the second-order expansion from the sample before each node (exact for
    toppra's constant-s̈ segments up to the path's curvature).
    """
    K, n = q.shape
    acc: FloatArray | None = None
    if qdd is not None and qdd.size == K * n:
        acc = np.asarray(qdd, dtype=float).reshape(K, n)
        if not np.all(np.isfinite(acc)):
            acc = None
    T = float(time_s[-1])
    moving = np.flatnonzero(np.any(qd != 0.0, axis=1))
    if acc is not None and moving.size and int(moving[-1]) + 1 < K:
        m = int(moving[-1])
        braking = qd[m] * acc[m] < 0.0
        gap = float(time_s[m + 1] - time_s[m])
        stop = -qd[m][braking] / acc[m][braking] if np.any(braking) else np.array([gap])
        T = float(time_s[m]) + float(np.clip(np.max(stop), 0.0, gap))
    tn = T * np.concatenate([[0.0], np.cumsum(fractions)])
    if acc is None:
        Q = np.column_stack([np.interp(tn, time_s, q[:, j]) for j in range(n)])
        V = np.column_stack([np.interp(tn, time_s, qd[:, j]) for j in range(n)])
        return Q, V, T
    k = np.clip(np.searchsorted(time_s, tn, side="right") - 1, 0, K - 1)
    d = (tn - time_s[k])[:, None]
    return q[k] + qd[k] * d + 0.5 * acc[k] * d * d, qd[k] + acc[k] * d, T


def _check_q(
    arm: ArmModel, q: FloatArray, name: str, lower: FloatArray, upper: FloatArray
) -> FloatArray:
    v = np.asarray(q, dtype=float).reshape(-1)
    if v.shape != (arm.dof,):
        raise InputError(f"{name} must have {arm.dof} values (one per joint), got {v.size}")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{name} must be finite, got {v.tolist()}")
    for j, joint in enumerate(arm.joints):
        if not (lower[j] - 1e-12 <= v[j] <= upper[j] + 1e-12):
            raise InputError(
                f"{name}: joint {j + 1} ({joint.name}) = {v[j]:g} {joint.unit} is outside its "
                f"limits [{lower[j]:g}, {upper[j]:g}] {joint.unit}",
                "give a value within the joint's travel",
            )
    return np.clip(v, lower, upper)


_CACHE: dict[tuple[int, float, int], OcpSolver] = {}


def solve_ocp(
    arm: ArmModel,
    q_from: FloatArray,
    q_to: FloatArray,
    payload_kg: float | None = None,
    warm_start: WarmStart | None = None,
    n_intervals: int = DEFAULT_INTERVALS,
    voltage_headroom: float = 0.0,
    current_headroom: float = 0.0,
    limits: PlanningLimits | None = None,
) -> OcpSolution:
    """Minimum-time rest-to-rest motion of ``arm`` from ``q_from`` to ``q_to`` (see module doc).

    Args:
        arm: the arm.
        q_from, q_to: start and goal, shape (n,), m|rad, joint order.
        payload_kg: point mass at the tool tip, kg (default: the arm's default payload).
        warm_start: a trajectory to start from (toppra's ``JointTrajectory``: ``time_s``, ``q``,
            ``qd``); default a smooth straight-line guess.
        n_intervals: N, number of time intervals.
        voltage_headroom, current_headroom: fraction of V_max / I_peak left free for feedback.
        limits: the planning limits (as toppra's, from ``plan_move``); replaces the headrooms.

    The NLP is built on the first call for an (arm, payload, N) and reused afterwards.

    Raises:
        InputError: bad endpoints or payload, or an arm the closed forms do not cover.
        OcpSolveError: no feasible motion (an :class:`InfeasibleError`).
    """
    m = resolve_payload_kg(arm, payload_kg)
    key = (id(arm), m, int(n_intervals))
    solver = _CACHE.get(key)
    if solver is None or solver.arm is not arm:
        solver = OcpSolver(arm, m, n_intervals=n_intervals)
        if len(_CACHE) > 16:
            _CACHE.clear()
        _CACHE[key] = solver
    return solver.solve(q_from, q_to, warm_start, voltage_headroom, current_headroom, limits)
