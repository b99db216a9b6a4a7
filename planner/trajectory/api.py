"""Library API: plan one arm move, time-optimally under the motor limits, and verify it.

``plan_move`` is what the CLI, the mission planner and controllers call. Every move is
rest-to-rest. Methods:

- ``toppra``: time-optimal along a joint-space path (straight line, or a natural spline through
  ``via`` points), exact motor model with the √x convexification of
  :mod:`planner.trajectory.constraints`.
- ``ocp``: the minimum-time optimal control problem of :mod:`planner.trajectory.ocp` (path free
  between the endpoints), warm-started from toppra.
- ``ruckig``: the online jerk-limited generator of :mod:`planner.trajectory.online`.
- ``compare``: toppra and the OCP; the result is toppra's plan with both durations in ``extra``.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from planner.dynamics import ActuatorSet, RigidBody
from planner.dynamics.closed_form_kernel import bias_batch, closed_form_packed, mass_batch
from planner.dynamics.effects import ArmEffects
from planner.dynamics.loads import ExternalLoad, TabulatedLoad, ToolForce
from planner.errors import InfeasibleError, InputError
from planner.machines.loader import load_arm
from planner.machines.schema import ArmModel
from planner.trajectory import ocp, online
from planner.trajectory import screen_kernel as sk
from planner.trajectory.constraints import PlanningLimits, packed_joint_rows
from planner.trajectory.path import (
    JointPath,
    ShapedPath,
    as_joint_vector,
    check_joint_limits,
    joint_path,
    joints_for_tool_points,
)
from planner.trajectory.result import CSV_RATE_HZ, Binding, JointTrajectory, MoveResult
from planner.trajectory.screen_kernel import shaped_screening
from planner.trajectory.toppra_backend import (
    ToppraSolution,
    path_grid,
    sample_profile,
    screening_duration,
    solve_toppra,
)
from planner.trajectory.verify import (
    TRACKING_TOLERANCE_M,
    ControllerConfig,
    feedback_reserve_A,
    verify_trajectory,
)

__all__ = [
    "METHODS",
    "inverse_model",
    "plan_move",
    "plan_tool_move",
    "resolve_arm",
]

FloatArray = NDArray[np.float64]
JointInput = Sequence[float] | FloatArray

METHODS = ("toppra", "ocp", "ruckig", "compare")
BINDING_THRESHOLD = 0.98
"""A limit counts as active where a quantity is within 2 % of its planning limit."""
PATH_SHAPES = ("auto", "line")
SHAPE_GRID = 50
"""toppra segments of each path-shape trial (the chosen shape is re-solved on the full grid)."""
SHAPE_ITERATIONS = 1
"""√x-convexification solves of each path-shape trial: a screening estimate (within about
0.3 % of the converged duration, and biased alike for every trial), ≈ 4× cheaper than running
to convergence; the chosen shape is then solved exactly and kept only if it beats the line."""
SHAPE_BUDGET = 16
"""Most toppra solves of one path-shape search."""
SHAPE_BOUND = 0.95
"""|c| + |d| of a ShapedPath stays below this (φ' ≥ 0.05: no joint nearly stops mid-move)."""


_LOCAL = threading.local()
"""Per thread (a RigidBody keeps pinocchio data): ``arms``, the rigid body and actuators of a
(frozen) model and payload, by (id of the model, payload)."""


def _arm_models(model: ArmModel, payload_kg: float | None) -> tuple[RigidBody, ActuatorSet]:
    """The rigid body and actuators of ``model``, built once per model object and payload
    (building the pinocchio model and checking the closed forms against it cost ≈ 1 ms of a
    plan; the planner only reads them)."""
    arms: dict[tuple[int, float | None], tuple[ArmModel, RigidBody, ActuatorSet]]
    arms = _LOCAL.__dict__.setdefault("arms", {})
    key = (id(model), payload_kg)
    hit = arms.get(key)
    if hit is not None and hit[0] is model:
        return hit[1], hit[2]
    rigid = RigidBody(model, payload_kg=payload_kg)
    act = ActuatorSet(model)
    if len(arms) >= 16:
        arms.pop(next(iter(arms)))
    arms[key] = (model, rigid, act)
    return rigid, act


def resolve_arm(arm: ArmModel | str | Path) -> ArmModel:
    """An :class:`ArmModel` from a model, a bundled name or a model file path."""
    return arm if isinstance(arm, ArmModel) else load_arm(arm)


def inverse_model(
    rigid: RigidBody,
    act: ActuatorSet,
    time_s: FloatArray,
    q: FloatArray,
    qd: FloatArray,
    qdd: FloatArray,
    external_load: ExternalLoad | None = None,
    tool_force: ToolForce | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Terminal voltage and current (each (T, n), V and A) a sampled motion needs.

    Rigid body (pinocchio RNEA, links + tool + payload) → joint forces, minus the environment's
    loads → :meth:`ActuatorSet.voltage_for` (motor inertia, friction of the sense of motion,
    Ra·i + Kb·θ̇m) + the ``Joint.effects`` torques (:meth:`ArmEffects.motor_load_Nm`; no
    La·di/dt). Inputs (T,), (T, n) ×3 in joint units.
    """
    rb, _why = closed_form_packed(rigid)
    if rb is not None:
        # The seed's closed forms, compiled and vectorised (equal to pinocchio's RNEA to 1e-9
        # where closed_form_packed applies them): ≈ 50× faster on a 1 kHz trajectory.
        qc = np.ascontiguousarray(q, dtype=float)
        tau = np.einsum("kij,kj->ki", mass_batch(rb, qc), qdd)
        tau += bias_batch(rb, qc, np.ascontiguousarray(qd, dtype=float))
    else:
        model = rigid.pinocchio_model
        data = model.createData()
        tau = np.empty_like(q)
        for k in range(q.shape[0]):
            tau[k] = np.array(pin.rnea(model, data, q[k], qd[k], qdd[k]))
    if isinstance(external_load, TabulatedLoad):  # its own vectorised form, same formulas
        tau -= external_load.evaluate(np.asarray(time_s, dtype=float), q, qd)
    per_sample = None if isinstance(external_load, TabulatedLoad) else external_load
    for k in range(q.shape[0] if per_sample is not None or tool_force is not None else 0):
        if per_sample is not None:
            tau[k] -= np.asarray(per_sample(float(time_s[k]), q[k], qd[k]), dtype=float)
        if tool_force is not None:
            J = rigid.tool_jacobian(q[k])
            f = tool_force(float(time_s[k]), rigid.p_tool_in_base_m(q[k]), J @ qd[k])
            tau[k] -= J.T @ np.asarray(f, dtype=float)
    st = act.voltage_for(qd, qdd, tau)
    effects = ArmEffects.from_arm(rigid.arm)
    if not effects.any:  # (their torques would be zeros: ≈ 1 ms of exp/sin on a long move)
        return st.voltage_V, st.current_A
    # Joint.effects (Stribeck, ripple, joint-angle load) as the motor sees them, moving rigidly
    extra_A = effects.motor_load_Nm(q, qd, act.n, act.efficiency) / act.Km
    return st.voltage_V + act.Ra * extra_A, st.current_A + extra_A


def _check_holding(
    rigid: RigidBody,
    act: ActuatorSet,
    q: FloatArray,
    where: str,
    external_load: ExternalLoad | None,
    tool_force: ToolForce | None,
) -> None:
    """Raise if a motor cannot hold the arm still at ``q`` (gravity and loads beyond what
    stiction and the peak current together hold)."""
    z = np.zeros_like(q)
    tau = rigid.gravity(q)
    if external_load is not None:
        tau = tau - np.asarray(external_load(0.0, q, z), dtype=float)
    if tool_force is not None:
        J = rigid.tool_jacobian(q)
        tau = tau - J.T @ np.asarray(tool_force(0.0, rigid.p_tool_in_base_m(q), J @ z))
    eff = ArmEffects.from_arm(rigid.arm)  # joint-angle load exactly, ripple at its worst
    tau_m = np.abs(tau / (act.n * act.efficiency) + eff.gravity_Nm(q) / act.efficiency)
    tau_m = tau_m + np.abs(eff.ripple_amplitude_Nm)
    need_A = np.maximum(tau_m - act.stiction_Nm, 0.0) / act.Km
    limit_A = np.minimum(act.I_peak_A, act.V_max_V / act.Ra)
    for j in np.nonzero(need_A > limit_A)[0]:
        raise InfeasibleError(
            "current",
            f"joint {act.names[j]} at {where}",
            f"holding the arm against gravity and loads needs {need_A[j]:.3g} A, the motor "
            f"gives at most {limit_A[j]:.3g} A",
            "lighten the payload or loads, or use a stronger motor or a lower gear ratio",
        )


def _bindings(
    time_s: FloatArray,
    ratios: dict[str, FloatArray],
    names: list[str],
    duration_s: float,
) -> list[Binding]:
    """Active limits from per-sample ratios (quantity / planning limit, each (T, n))."""
    if duration_s <= 0.0 or time_s.size < 2:
        return []
    kinds = list(ratios)
    stack = np.stack([ratios[k] for k in kinds])  # (K, T, n)
    K, T, n = stack.shape
    flat = stack.transpose(1, 0, 2).reshape(T, K * n)
    best = np.argmax(flat, axis=1)
    active = flat[np.arange(T), best] >= BINDING_THRESHOLD
    dt = np.gradient(time_s)
    out = []
    for idx in np.unique(best[active]):
        mask = active & (best == idx)
        k, j = divmod(int(idx), n)
        tt = time_s[mask]
        out.append(
            Binding(
                constraint=kinds[k],
                joint=names[j],
                time_s=float(tt[0]),
                until_s=float(tt[-1]),
                share=float(np.sum(dt[mask]) / duration_s),
            )
        )
    return sorted(out, key=lambda b: -b.share)


def _trajectory(
    rigid: RigidBody,
    act: ActuatorSet,
    t: FloatArray,
    q: FloatArray,
    qd: FloatArray,
    qdd: FloatArray,
    external_load: ExternalLoad | None,
    tool_force: ToolForce | None,
) -> JointTrajectory:
    v, i = inverse_model(rigid, act, t, q, qd, qdd, external_load, tool_force)
    return JointTrajectory(time_s=t, q=q, qd=qd, qdd=qdd, voltage_V=v, current_A=i)


def _toppra_trajectory(
    rigid: RigidBody,
    act: ActuatorSet,
    path: JointPath,
    limits: PlanningLimits,
    grid_points: int,
    external_load: ExternalLoad | None,
    tool_force: ToolForce | None,
) -> tuple[JointTrajectory, int, float]:
    sol = solve_toppra(rigid, act, path, limits, grid_points, external_load, tool_force)
    return (
        _sampled(rigid, act, path, sol, external_load, tool_force),
        sol.iterations,
        sol.duration_s,
    )


def _sampled(
    rigid: RigidBody,
    act: ActuatorSet,
    path: JointPath,
    sol: ToppraSolution,
    external_load: ExternalLoad | None,
    tool_force: ToolForce | None,
) -> JointTrajectory:
    smp = sample_profile(path, sol, CSV_RATE_HZ)
    return _trajectory(rigid, act, smp.time_s, smp.q, smp.qd, smp.qdd, external_load, tool_force)


def _other_joint_binds(sol: ToppraSolution) -> bool:
    """True when the limits of more than one joint are active somewhere along the profile:
    only then can re-timing the joints against each other shorten the move."""
    ratio = np.maximum(np.maximum(sol.current_ratio, sol.voltage_ratio), sol.speed_ratio)
    active = np.any(ratio >= BINDING_THRESHOLD, axis=0)
    return int(np.count_nonzero(active)) > 1


def _screening_parameters(
    act: ActuatorSet, effects: ArmEffects, limits: PlanningLimits
) -> tuple[FloatArray, FloatArray]:
    """The packed joint parameters of :func:`planner.trajectory.screen_kernel.shaped_screening`
    (kp) and of the compiled rows (jp)."""
    kp = np.zeros((sk.KP_SIZE, len(act.names)))
    kp[sk.KP_N], kp[sk.KP_ETA], kp[sk.KP_JM] = act.n, act.efficiency, act.J_motor_kg_m2
    kp[sk.KP_KM], kp[sk.KP_KB], kp[sk.KP_RA] = act.Km, act.Kb, act.Ra
    kp[sk.KP_SPEED] = limits.speed
    kp[sk.KP_GA], kp[sk.KP_GP] = effects.gravity_amplitude_Nm, effects.gravity_phase_rad
    return kp, packed_joint_rows(act, effects, limits)


def _shape_search(
    rigid: RigidBody,
    act: ActuatorSet,
    q0: FloatArray,
    q1: FloatArray,
    limits: PlanningLimits,
    external_load: ExternalLoad | None,
    tool_force: ToolForce | None,
    line_s: float,
) -> tuple[FloatArray, float, int]:
    """Compass search over the (c, d) coefficients of :class:`ShapedPath` for the joints other
    than the slowest one (whose timing the others are shaped around), each trial a toppra solve
    on a coarse grid. Returns the best (c, d) (2, n), its coarse duration and the number of
    solves."""
    dq = q1 - q0
    tj = np.abs(dq) / limits.speed
    slowest = int(np.argmax(tj))
    free = [j for j in range(dq.size) if j != slowest and tj[j] > 1e-3 * tj[slowest]]
    best_cd = np.zeros((2, dq.size))
    evals = 0
    # The compiled screening (screen_kernel) where it applies: no loads, closed-form dynamics.
    packed, _why = closed_form_packed(rigid)
    compiled = packed is not None and external_load is None and tool_force is None
    if compiled:
        kp, jp = _screening_parameters(act, ArmEffects.from_arm(rigid.arm), limits)
        grid = path_grid(ShapedPath(q0, q1, limits.speed, best_cd).length_s, SHAPE_GRID)
        length_s = float(grid[-1])

    def duration(cd: FloatArray) -> float:
        nonlocal evals
        if np.any(np.abs(cd[0]) + np.abs(cd[1]) >= SHAPE_BOUND):
            return float("inf")
        evals += 1
        if compiled:
            assert packed is not None
            return float(
                shaped_screening(
                    q0, dq, length_s, cd, grid, packed, kp, jp, limits.control_period_s
                )
            )
        try:
            path = ShapedPath(q0, q1, limits.speed, cd)
            # = solve_toppra(..., SHAPE_GRID, max_iter=SHAPE_ITERATIONS, max_tighten=0)
            return screening_duration(
                rigid, act, path, limits, SHAPE_GRID, external_load, tool_force
            )
        except InfeasibleError:
            return float("inf")

    best = duration(best_cd)
    step = 0.4
    while step >= 0.1 and evals < SHAPE_BUDGET:
        improved = False
        for j in free:
            for row in (1, 0):
                for sign in (1.0, -1.0):
                    trial = best_cd.copy()
                    trial[row, j] += sign * step
                    d = duration(trial)
                    if d < best * (1.0 - 1e-4):
                        best, best_cd, improved = d, trial, True
                        break
                if evals >= SHAPE_BUDGET:
                    break
        if not improved:
            step *= 0.5
    return best_cd, min(best, line_s), evals


def _best_toppra(
    rigid: RigidBody,
    act: ActuatorSet,
    path: JointPath,
    q0: FloatArray,
    q1: FloatArray,
    limits: PlanningLimits,
    grid_points: int,
    external_load: ExternalLoad | None,
    tool_force: ToolForce | None,
    path_shape: str,
    extra: dict[str, object],
) -> tuple[JointTrajectory, int, float]:
    """toppra on the straight line and, with ``path_shape="auto"``, on the best
    :class:`ShapedPath` when that is shorter by more than 0.1 %; reports both in ``extra``."""
    t0 = time.perf_counter()
    sol = solve_toppra(rigid, act, path, limits, grid_points, external_load, tool_force)
    info: dict[str, object] = {
        "shape": "line",
        "straight_line_duration_s": sol.duration_s,
        "straight_line_compute_time_s": time.perf_counter() - t0,
    }
    chosen_path, chosen = path, sol
    iterations = sol.iterations
    if path_shape == "auto" and path.is_line and _other_joint_binds(sol):
        t1 = time.perf_counter()
        cd, _, evals = _shape_search(
            rigid, act, q0, q1, limits, external_load, tool_force, sol.duration_s
        )
        info["search_solves"] = evals
        if np.any(cd != 0.0):
            shaped = ShapedPath(q0, q1, limits.speed, cd)
            try:
                ssol = solve_toppra(
                    rigid, act, shaped, limits, grid_points, external_load, tool_force
                )
            except InfeasibleError:
                ssol = None
            if ssol is not None and ssol.duration_s < sol.duration_s * (1.0 - 1e-3):
                chosen_path, chosen = shaped, ssol
                iterations += ssol.iterations
                info.update(
                    shape="shaped",
                    shaped_duration_s=ssol.duration_s,
                    c=[float(v) for v in cd[0]],
                    d=[float(v) for v in cd[1]],
                )
        info["search_time_s"] = time.perf_counter() - t1
    extra["path"] = info
    tr = _sampled(rigid, act, chosen_path, chosen, external_load, tool_force)
    return tr, iterations, chosen.duration_s


def _ocp_trajectory(
    arm: ArmModel,
    rigid: RigidBody,
    act: ActuatorSet,
    q0: FloatArray,
    q1: FloatArray,
    warm: JointTrajectory | None,
    external_load: ExternalLoad | None,
    tool_force: ToolForce | None,
    limits: PlanningLimits,
) -> tuple[JointTrajectory, int, float]:
    if external_load is not None or tool_force is not None:
        raise InputError(
            "method 'ocp' does not model external loads",
            "use method 'toppra' for moves with soil or contact loads",
        )
    # The same limits as toppra's (headroom, feedback reserve, ZOH ripple): a fair comparison
    # and a plan that leaves the feedback the same room.
    sol = ocp.solve_ocp(arm, q0, q1, payload_kg=rigid.payload_kg, warm_start=warm, limits=limits)
    # Sample on the controller's ticks, as toppra's plans are: from 0 to the first tick at or
    # after T, at rest from T on (T is not a whole number of ticks).
    count = int(np.ceil(sol.duration_s * CSV_RATE_HZ - 1e-9)) + 1
    t = np.arange(count) / CSV_RATE_HZ
    q, qd, qdd = sol.evaluate(t)
    after = t >= sol.duration_s
    qd[after] = 0.0
    qdd[after] = 0.0
    tr = _trajectory(rigid, act, t, q, qd, qdd, None, None)
    return tr, int(sol.iterations), float(sol.duration_s)


def _ruckig_trajectory(
    arm: ArmModel,
    rigid: RigidBody,
    act: ActuatorSet,
    q0: FloatArray,
    q1: FloatArray,
    external_load: ExternalLoad | None,
    tool_force: ToolForce | None,
) -> tuple[JointTrajectory, int, float]:
    t, q, qd, qdd = online.plan_online_move(
        arm, q0, q1, payload_kg=rigid.payload_kg, rate_hz=CSV_RATE_HZ
    )
    tr = _trajectory(
        rigid,
        act,
        np.asarray(t, dtype=float),
        np.asarray(q, dtype=float),
        np.asarray(qd, dtype=float),
        np.asarray(qdd, dtype=float),
        external_load,
        tool_force,
    )
    return tr, 1, float(tr.duration_s)


def plan_move(
    arm: ArmModel | str | Path,
    q_from: JointInput,
    q_to: JointInput,
    via: Sequence[JointInput] | FloatArray | None = None,
    method: str = "toppra",
    payload_kg: float | None = None,
    verify: bool = True,
    external_load: ExternalLoad | None = None,
    tool_force: ToolForce | None = None,
    *,
    grid_points: int = 100,
    voltage_headroom: float = 0.0,
    current_headroom: float = 0.02,
    controller: ControllerConfig | None = None,
    tracking_tolerance_m: float = TRACKING_TOLERANCE_M,
    path_shape: str = "auto",
) -> MoveResult:
    """Plan a rest-to-rest move and (by default) verify it by forward simulation.

    Args:
        arm: the arm (model, bundled name or model file).
        q_from, q_to: start and goal joint positions, shape (n,), m|rad, joint order.
        via: joint via points, shape (V, n), m|rad (toppra only).
        method: one of :data:`METHODS`.
        payload_kg: point mass at the tool tip, kg (default: the model's default payload).
        verify: simulate the plan with the realistic controller (``verified`` stays False and
            ``simulated`` False when off).
        external_load: joint-side loads of the environment (soil torque/thrust): (t_s, q, qd)
            -> (n,), N|N·m along +q. The planner evaluates them at the planned speed; the
            simulation at the simulated state.
        tool_force: force of the environment on the tool tip: (t_s, p (3,), v (3,)) -> (3,), N.
        grid_points: toppra segments N.
        voltage_headroom, current_headroom: fraction of V_max / I_peak kept free for the
            feedback controller (default 0 and 2 %: at V_max the cruise runs saturated and still
            tracks; the current needs room for the PD's corrections and for the plan between
            its grid points). On top of it, the current the controller's PD asks for in answer
            to a one-count encoder step (:func:`~planner.trajectory.verify.feedback_reserve_A`)
            is kept free per joint.
        controller: the controller (``planner.trajectory.verify.ControllerConfig``) for the
            verification and the feedback reserve (default
            :func:`~planner.trajectory.verify.default_controller`).
        tracking_tolerance_m: tool-tip error a verified plan may have, m.
        path_shape: ``"auto"``: for a move without via points whose straight-line profile is
            limited by more than one joint, also try monotone re-timings of the joints
            (:class:`~planner.trajectory.path.ShapedPath`, a compass search of a few coarse
            toppra solves) and keep the best when it is more than 0.1 % faster; ``"line"``:
            the straight joint-space line only. ``extra["path"]`` reports the choice, both
            durations and the search's cost.

    Returns:
        The :class:`MoveResult`; a zero-length move gives a zero-duration, one-sample trajectory.

    Raises:
        InputError: bad method, joint vector, travel limit, payload (exit code 2).
        InfeasibleError: the motors cannot make the move at all (exit code 1).
    """
    t_start = time.perf_counter()
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}", f"choose one of {', '.join(METHODS)}")
    if path_shape not in PATH_SHAPES:
        raise InputError(
            f"unknown path_shape {path_shape!r}", f"choose one of {', '.join(PATH_SHAPES)}"
        )
    model = resolve_arm(arm)
    rigid, act = _arm_models(model, payload_kg)
    names = list(act.names)
    q0 = as_joint_vector(model, q_from, "from")
    q1 = as_joint_vector(model, q_to, "to")
    check_joint_limits(model, q0, "from")
    check_joint_limits(model, q1, "to")
    reserve = feedback_reserve_A(model, controller, np.vstack([q0, q1]), rigid.payload_kg)
    limits = PlanningLimits.from_actuators(
        act, voltage_headroom, current_headroom, feedback_current_A=reserve
    )
    if via is not None and len(via) > 0 and method != "toppra":
        raise InputError(
            f"method {method!r} plans its own path between the endpoints; via points need "
            "method 'toppra'"
        )
    _check_holding(rigid, act, q0, "the start", external_load, tool_force)
    _check_holding(rigid, act, q1, "the goal", external_load, tool_force)
    has_via = via is not None and len(via) > 0
    extra: dict[str, object] = {}
    compare_tr: JointTrajectory | None = None  # method "compare": the OCP's plan, verified too
    with_effects = sorted({f"{j.name}.{e}" for j in model.joints for e in j.effects})
    if with_effects and method in ("ocp", "ruckig", "compare"):
        # Only toppra's constraints bound the extra effects; the others plan with the nominal
        # joint model and rely on the verification, which simulates the effects: say so.
        extra["warnings"] = [
            f"method {method!r} plans with the nominal joint model; the effects "
            f"{', '.join(with_effects)} enter only the verification by simulation"
        ]
    if not has_via and np.all(np.abs(q1 - q0) <= 1e-12):
        t = np.zeros(1)
        z = np.zeros((1, q0.size))
        tr = _trajectory(rigid, act, t, q0[None, :], z, z.copy(), external_load, tool_force)
        iterations = 0
        used = method
    else:
        path = joint_path(model, q0, q1, via if has_via else None, limits.speed)
        used = method
        if method in ("toppra", "compare", "ocp"):
            # toppra is the plan itself, or the OCP's warm start (its path notes not kept then)
            tr, iterations, top_T = _best_toppra(
                rigid,
                act,
                path,
                q0,
                q1,
                limits,
                grid_points,
                external_load,
                tool_force,
                path_shape,
                extra if method != "ocp" else {},
            )
            if method == "compare":
                t_ocp = time.perf_counter()
                ocp_tr, _, ocp_T = _ocp_trajectory(
                    model, rigid, act, q0, q1, tr, external_load, tool_force, limits
                )
                path_info = extra["path"]
                assert isinstance(path_info, dict)  # set by _best_toppra
                line_T = float(path_info["straight_line_duration_s"])
                extra["toppra_duration_s"] = top_T
                extra["ocp_duration_s"] = ocp_T
                extra["toppra_over_ocp"] = top_T / ocp_T if ocp_T > 0 else float("nan")
                extra["straight_line_over_ocp"] = line_T / ocp_T if ocp_T > 0 else float("nan")
                extra["ocp_compute_time_s"] = time.perf_counter() - t_ocp
                compare_tr = ocp_tr
            elif method == "ocp":
                tr, iterations, _ = _ocp_trajectory(
                    model, rigid, act, q0, q1, tr, external_load, tool_force, limits
                )
        else:
            tr, iterations, _ = _ruckig_trajectory(
                model, rigid, act, q0, q1, external_load, tool_force
            )
    compute_s = time.perf_counter() - t_start

    speed = np.abs(tr.qd) / limits.speed
    ratios = {
        "voltage": np.abs(tr.voltage_V) / limits.voltage_V,
        "current": np.abs(tr.current_A) / limits.current_A,
        "speed": speed,
    }
    bindings = _bindings(tr.time_s, ratios, names, tr.duration_s)
    nan = np.full(len(names), np.nan)
    max_v = np.max(np.abs(tr.voltage_V), axis=0)
    max_i = np.max(np.abs(tr.current_A), axis=0)
    rms_i = np.sqrt(np.mean(tr.current_A**2, axis=0))
    track, joint_err = float("nan"), nan
    verified, simulated, violations, verify_s = False, False, [], 0.0
    if verify and tr.duration_s > 0.0:
        chk = verify_trajectory(
            model,
            tr,
            rigid.payload_kg,
            external_load,
            tool_force,
            controller,
            tracking_tolerance_m,
        )
        verified, simulated, violations = chk.verified, True, list(chk.violations)
        max_v, max_i, rms_i = chk.max_voltage_V, chk.max_current_A, chk.rms_current_A
        track, joint_err, verify_s = chk.max_tracking_error_m, chk.max_joint_error, chk.time_s
        extra["saturated_share"] = [float(x) for x in chk.saturated_share]
        if compare_tr is not None:
            ocp_chk = verify_trajectory(
                model, compare_tr, rigid.payload_kg, None, None, controller, tracking_tolerance_m
            )
            extra["toppra_verified"] = verified
            extra["ocp_verified"] = ocp_chk.verified
            extra["ocp_max_current_A"] = [float(v) for v in ocp_chk.max_current_A]
            extra["ocp_max_tracking_error_m"] = ocp_chk.max_tracking_error_m
            extra["ocp_violations"] = [v.to_json() for v in ocp_chk.violations]
            verified = verified and ocp_chk.verified
    elif tr.duration_s == 0.0:
        verified = bool(np.all(np.abs(tr.current_A[0]) <= act.I_peak_A)) and bool(
            np.all(np.abs(tr.voltage_V[0]) <= act.V_max_V)
        )
        track, joint_err = 0.0, np.zeros(len(names))
    return MoveResult(
        duration_s=tr.duration_s,
        method=used,
        verified=verified,
        trajectory=tr,
        joint_names=names,
        max_voltage_V=max_v,
        max_current_A=max_i,
        rms_current_A=rms_i,
        continuous_current_A=act.I_cont_A.copy(),
        max_tracking_error_m=track,
        max_joint_error=joint_err,
        binding=bindings[0] if bindings else None,
        bindings=bindings,
        compute_time_s=compute_s,
        verify_time_s=verify_s,
        violations=violations,
        iterations=iterations,
        voltage_limit_V=limits.voltage_V,
        current_limit_A=limits.current_A,
        simulated=simulated,
        extra=extra,
        simulation=chk.simulation if verify and tr.duration_s > 0.0 else None,
    )


def plan_tool_move(
    arm: ArmModel | str | Path,
    q_from: JointInput,
    p_tool_to_m: Sequence[float] | FloatArray,
    p_tool_via_m: Sequence[Sequence[float]] | FloatArray | None = None,
    method: str = "toppra",
    payload_kg: float | None = None,
    verify: bool = True,
    external_load: ExternalLoad | None = None,
    tool_force: ToolForce | None = None,
    *,
    q_via: Sequence[JointInput] | FloatArray | None = None,
    grid_points: int = 100,
    voltage_headroom: float = 0.0,
    current_headroom: float = 0.02,
    controller: ControllerConfig | None = None,
    tracking_tolerance_m: float = TRACKING_TOLERANCE_M,
    path_shape: str = "auto",
) -> MoveResult:
    """Like :func:`plan_move` with the goal and via points given as tool-tip positions (base
    frame, m, shapes (3,) and (V, 3)); each is turned into joints by inverse kinematics, staying
    on the elbow branch nearest to the previous point.

    Args:
        q_via: joint via points (V, n), m|rad, passed before the tool-tip ones (the tool goal
            is solved on the branch nearest to the last of them); the other arguments as
            :func:`plan_move`.

    Raises:
        InputError: a tool point outside the workspace or reachable only outside the limits,
            and as :func:`plan_move`.
    """
    model = resolve_arm(arm)
    q0 = as_joint_vector(model, q_from, "from")
    joints = [] if q_via is None else [as_joint_vector(model, q, "via") for q in q_via]
    pts = [] if p_tool_via_m is None else [np.asarray(p, dtype=float) for p in p_tool_via_m]
    pts.append(np.asarray(p_tool_to_m, dtype=float))
    qs = joints_for_tool_points(model, np.vstack(pts), joints[-1] if joints else q0)
    vias = [*joints, *qs[:-1]]
    return plan_move(
        model,
        q0,
        qs[-1],
        via=np.vstack(vias) if vias else None,
        method=method,
        payload_kg=payload_kg,
        verify=verify,
        external_load=external_load,
        tool_force=tool_force,
        grid_points=grid_points,
        voltage_headroom=voltage_headroom,
        current_headroom=current_headroom,
        controller=controller,
        tracking_tolerance_m=tracking_tolerance_m,
        path_shape=path_shape,
    )
