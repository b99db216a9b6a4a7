"""Verification of a plan by forward simulation of the full model with a realistic controller.

This module is the trajectory and mission stages' only door to the simulator
(:mod:`planner.sim`): it re-exports the controller's configuration (``ControllerConfig``) and
the simulated run (``SimResult``) for their type annotations.

The plan is handed to :class:`planner.sim.ArmSimulator` as an :class:`ArmReference`; the
simulator's controller is the one a real cabinet runs: feedforward voltage from the inverse model
plus PD on the quantised encoder at 1 kHz, saturating at V_max (``ControllerConfig``). A plan is
*verified* when, over the move and the settling time after it,

- no joint's current exceeds I_peak, no voltage exceeds V_max,
- no joint leaves its travel limits or exceeds its no-load speed by more than
  :data:`SPEED_TOLERANCE`,
- the tool tip stays within ``tracking_tolerance_m`` (1 mm) of the plan's tool tip.

The RMS current over the move is reported against the continuous (thermal) rating; it is
information, not a verdict: a move lasts seconds, a winding's thermal time constant minutes.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.dynamics.loads import ExternalLoad, ToolForce
from planner.errors import InputError, PlannerError, Violation
from planner.machines.schema import ArmModel
from planner.sim import controller as _controller_design
from planner.sim.arm import ArmSimulator
from planner.sim.controller import ControllerConfig
from planner.sim.reference import ArmReference
from planner.sim.result import SimResult
from planner.trajectory.result import JointTrajectory

__all__ = [
    "SPEED_TOLERANCE",
    "TRACKING_TOLERANCE_M",
    "ControllerConfig",
    "SimResult",
    "SimulationCheck",
    "default_controller",
    "feedback_reserve_A",
    "sampled_reference",
    "verify_trajectory",
]

FloatArray = NDArray[np.float64]

TRACKING_TOLERANCE_M = 1e-3
"""Largest tool-tip tracking error of a verified plan, m (assumed: 1 mm, well inside the
sampling tools' capture and the ablation cell's spot)."""
SPEED_TOLERANCE = 0.02
"""Overshoot of the no-load speed the check tolerates (the feedback's transient), fraction."""
_TOL = 1e-6


@dataclass(frozen=True)
class SimulationCheck:
    """What the simulated execution of a plan did.

    Attributes:
        verified: no violation.
        violations: each limit exceeded / requirement missed.
        max_voltage_V, max_current_A: largest |V|, |i| per joint over the simulation, (n,).
        rms_current_A: RMS current per joint over the move (0 ≤ t ≤ T), (n,), A.
        max_tracking_error_m: largest tool-tip distance to the plan, m.
        max_joint_error: largest |q_sim − q_plan| per joint, (n,), m|rad.
        saturated_share: per joint, fraction of controller ticks that clipped at V_max, (n,).
        time_s: simulation wall time, s.
        simulation: the simulated run itself.
    """

    verified: bool
    violations: list[Violation]
    max_voltage_V: FloatArray
    max_current_A: FloatArray
    rms_current_A: FloatArray
    max_tracking_error_m: float
    max_joint_error: FloatArray
    saturated_share: FloatArray
    time_s: float
    simulation: SimResult | None = None


def default_controller() -> ControllerConfig:
    """The verification controller: inverse-model feedforward + PD on the quantised encoder at
    1 kHz, saturating at V_max, with the simulator's derived gains (10 Hz bandwidth, damping
    ratio 0.7, encoder-velocity low-pass at 20 Hz = 2 × bandwidth) and the derivative acting on
    the filtered rate of the position *error* (``filter_reference_velocity``).

    Why these choices:

    - The derived kd is max(0, 2ζω_n·I_eq − B)·Ra/Km: the motor's own back-EMF damping
      B = b + Km·Kb/Ra counts towards ζ. The trailer's upper arm and forearm (back-EMF alone
      gives ζ ≈ 0.13 and 0.28) get a real derivative gain; the trailer shoulder and the auger's
      joints are already damped past ζ = 0.7 by their back-EMF and get kd = 0 (adding D there
      would only feed encoder noise into the voltage).
    - Comparing the filtered encoder velocity with the *unfiltered* reference makes the
      filter's lag (≈ 1/(2π·20 Hz) = 8 ms) read as a velocity error whenever the plan
      accelerates, and kd then fights the feedforward (up to 30 % extra current on the
      trailer arm). Filtering the reference through the same estimator removes that.
    - One encoder count (2π/400 at the motor) is the resolution of the error; the PD's answer
      to a one-count step, (kp + kd·β/T)·Δθ/Ra, is the current the planner keeps free for the
      feedback (:func:`feedback_reserve_A`).
    """
    return ControllerConfig(filter_reference_velocity=True)


def feedback_reserve_A(
    arm: ArmModel,
    controller: ControllerConfig | None = None,
    q_samples: FloatArray | None = None,
    payload_kg: float | None = None,
) -> FloatArray:
    """Current (n,), A, the PD of ``controller`` asks for in answer to a one-count encoder step:
    (kp + kd·β/T)·(2π/counts)/Ra per joint (motor side, β the velocity filter's gain per tick).

    The quantised encoder makes the measured angle jump by a count at arbitrary instants, so
    this much current can add to the plan's at any time; the planner keeps it free.

    Args:
        controller: the controller (default: :func:`default_controller`).
        q_samples: configurations (K, n), m|rad, whose mean inertia sets the derived gains
            (as the simulator does with the reference; default mid-travel).
    """
    ctl = _controller(controller)
    sim = _simulator(arm, payload_kg, None, None)  # its rigid body, built once per model
    return _controller_design.feedback_reserve_A(
        arm, ctl, q_samples, payload_kg, sim.rigid_body, sim.actuators
    )


def _controller(controller: ControllerConfig | None) -> ControllerConfig:
    if controller is None:
        return default_controller()
    if not isinstance(controller, ControllerConfig):
        raise InputError(
            f"controller must be a planner.sim.ControllerConfig, got {controller!r}",
            "pass planner.trajectory.verify.ControllerConfig(...) or None for the default",
        )
    return controller


def _plan_at(traj: JointTrajectory, t: FloatArray) -> FloatArray:
    """Plan joint positions at times ``t`` (linear between samples, held after the end)."""
    tt = np.clip(t, 0.0, traj.duration_s)
    return np.column_stack([np.interp(tt, traj.time_s, traj.q[:, j]) for j in range(traj.dof)])


def sampled_reference(
    sim: ArmSimulator, trajectory: JointTrajectory, rate_hz: float, loads: bool = True
) -> ArmReference:
    """The plan as the controller sees it: the set points at every control tick and, for each
    hold interval, the feedforward voltage of the inverse model at the interval's middle with
    the interval's *mean* acceleration (q̇_ref(t_k+1) − q̇_ref(t_k))/T.

    A time-optimal plan switches its acceleration (accelerate → brake) at instants that fall
    inside a hold interval; the acceleration at the middle (or the average of the two ends)
    then gives the wrong share of braking and the arm leaves the plan by several A of
    feedback. The mean acceleration is what the held voltage must produce for the arm to be
    on the plan at the next tick. The returned reference interleaves ticks and midpoints
    (2 × ``rate_hz``); its ``voltage_ff_V`` is meant at the midpoints, where the simulator
    reads it.
    """
    base = ArmReference(
        time_s=trajectory.time_s, q=trajectory.q, qd=trajectory.qd, qdd=trajectory.qdd
    )
    T = 1.0 / rate_hz
    K = int(np.ceil(trajectory.duration_s / T - 1e-9)) + 1
    tk = T * np.arange(K, dtype=float)
    qk, qdk, qddk = base.sample(tk)
    if K < 2:
        return ArmReference(time_s=tk, q=qk, qd=qdk, qdd=qddk)
    tm = tk[:-1] + 0.5 * T
    qm, qdm, _ = base.sample(tm)
    acc = np.diff(qdk, axis=0) / T
    v_m = sim.feedforward_voltage(tm, qm, qdm, acc, loads)
    n = trajectory.dof
    t2 = np.empty(2 * K - 1)
    t2[0::2], t2[1::2] = tk, tm
    q2, qd2, qdd2, v2 = (np.empty((2 * K - 1, n)) for _ in range(4))
    q2[0::2], q2[1::2] = qk, qm
    qd2[0::2], qd2[1::2] = qdk, qdm
    qdd2[0::2], qdd2[1::2] = qddk, acc
    v2[1::2] = v_m
    # At the ticks: the mean of the neighbouring intervals (read only through rounding of t).
    v2[0], v2[-1] = v_m[0], v_m[-1]
    v2[2:-1:2] = 0.5 * (v_m[:-1] + v_m[1:])
    return ArmReference(time_s=t2, q=q2, qd=qd2, qdd=qdd2, voltage_ff_V=v2)


_LOCAL = threading.local()
"""Per thread (a simulator keeps pinocchio data): ``sims``, the simulators without
environment loads by (id of the frozen arm model, payload)."""


def _simulator(
    arm: ArmModel,
    payload_kg: float | None,
    external_load: ExternalLoad | None,
    tool_force: ToolForce | None,
) -> ArmSimulator:
    """The arm's simulator; one without loads is built once per model and payload (building
    one — the pinocchio model, the closed forms checked against it, the time constants —
    costs about as much as simulating a short move, and ``track`` does not change it)."""
    if external_load is not None or tool_force is not None:
        return ArmSimulator(
            arm, payload_kg=payload_kg, external_load=external_load, tool_force=tool_force
        )
    sims: dict[tuple[int, float | None], tuple[ArmModel, ArmSimulator]]
    sims = _LOCAL.__dict__.setdefault("sims", {})
    key = (id(arm), payload_kg)
    hit = sims.get(key)
    if hit is not None and hit[0] is arm:  # the same (frozen) model object
        return hit[1]
    sim = ArmSimulator(arm, payload_kg=payload_kg)
    if len(sims) >= 16:
        sims.pop(next(iter(sims)))
    sims[key] = (arm, sim)
    return sim


def verify_trajectory(
    arm: ArmModel,
    trajectory: JointTrajectory,
    payload_kg: float | None = None,
    external_load: ExternalLoad | None = None,
    tool_force: ToolForce | None = None,
    controller: ControllerConfig | None = None,
    tracking_tolerance_m: float = TRACKING_TOLERANCE_M,
    settle_s: float = 0.1,
) -> SimulationCheck:
    """Simulate ``trajectory`` with the realistic controller and check it (module docstring).

    Args:
        controller: the controller (default: :func:`default_controller`).

    Raises:
        PlannerError: the simulator failed (its message is kept).
    """
    t0 = time.perf_counter()
    ctl = _controller(controller)
    names = [j.name for j in arm.joints]
    sim = _simulator(arm, payload_kg, external_load, tool_force)
    act = sim.actuators  # (its La may be the effect's; the checks read I_peak, V_max, speed)
    try:
        ref = sampled_reference(sim, trajectory, float(ctl.rate_hz), ctl.load_feedforward)
        res = sim.track(ref, ctl, settle_s=settle_s)
    except PlannerError:
        raise
    except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
        raise PlannerError(f"the arm simulation failed: {exc}") from exc

    ts = np.asarray(res.time_s, dtype=float)
    q = np.asarray(res.q, dtype=float)
    qd = np.asarray(res.qd, dtype=float)
    # Peak current inside each control interval, not only at the ticks.
    cur = np.asarray(res.current_abs_max_A, dtype=float)
    volt = np.asarray(res.voltage_V, dtype=float)
    q_plan = _plan_at(trajectory, ts) if res.q_ref is None else np.asarray(res.q_ref)
    if res.tool_error_m is not None:
        err = np.asarray(res.tool_error_m, dtype=float)
    else:
        p_plan = sim.p_tool_in_base_m(q_plan)
        err = np.linalg.norm(np.asarray(res.p_tool_in_base_m) - p_plan, axis=1)
    joint_err = np.max(np.abs(q - q_plan), axis=0)

    violations: list[Violation] = []

    def first(mask: NDArray[np.bool_]) -> float:
        return float(ts[int(np.argmax(mask))])

    lo = np.array([j.lower.v for j in arm.joints])
    hi = np.array([j.upper.v for j in arm.joints])
    speed_lim = act.joint_speed_limit()
    for j, name in enumerate(names):
        unit = arm.joints[j].unit
        checks = (
            ("current", np.abs(cur[:, j]), act.I_peak_A[j] * (1 + _TOL), act.I_peak_A[j], "A"),
            ("voltage", np.abs(volt[:, j]), act.V_max_V[j] * (1 + _TOL), act.V_max_V[j], "V"),
            (
                "speed",
                np.abs(qd[:, j]),
                speed_lim[j] * (1 + SPEED_TOLERANCE),
                speed_lim[j],
                f"{unit}/s",
            ),
        )
        for constraint, val, bound, limit, u in checks:
            over = val > bound
            if over.any():
                violations.append(
                    Violation(
                        constraint,
                        f"joint {name}, t = {first(over):.3f} s",
                        f"joint {name}: simulated {constraint} reaches {val.max():.4g} {u}, "
                        f"limit {limit:.4g} {u}",
                        joint=name,
                        time_s=first(over),
                        value=float(val.max()),
                        limit=float(limit),
                    )
                )
        out = (q[:, j] < lo[j] - _TOL) | (q[:, j] > hi[j] + _TOL)
        if out.any():
            worst = float(
                q[out, j][np.argmax(np.abs(q[out, j] - np.clip(q[out, j], lo[j], hi[j])))]
            )
            violations.append(
                Violation(
                    "joint_limit",
                    f"joint {name}, t = {first(out):.3f} s",
                    f"joint {name} leaves its travel [{lo[j]:.4g}, {hi[j]:.4g}] {unit}: "
                    f"reaches {worst:.4g} {unit}",
                    joint=name,
                    time_s=first(out),
                    value=worst,
                    limit=float(hi[j] if worst > hi[j] else lo[j]),
                )
            )
    if err.max() > tracking_tolerance_m:
        violations.append(
            Violation(
                "tracking",
                f"tool tip, t = {first(err > tracking_tolerance_m):.3f} s",
                f"the tool tip strays {1e3 * err.max():.3g} mm from the plan "
                f"(tolerance {1e3 * tracking_tolerance_m:.3g} mm)",
                joint="",
                time_s=first(err > tracking_tolerance_m),
                value=float(err.max()),
                limit=tracking_tolerance_m,
            )
        )
    T = trajectory.duration_s
    rms = res.rms_current_A(0.0, T) if T > 0.0 else np.abs(cur[0])
    sat = np.mean(np.asarray(res.saturated, dtype=bool), axis=0)
    return SimulationCheck(
        verified=not violations,
        violations=violations,
        max_voltage_V=np.max(np.abs(volt), axis=0),
        max_current_A=np.max(np.abs(cur), axis=0),
        rms_current_A=rms,
        max_tracking_error_m=float(err.max()),
        max_joint_error=joint_err,
        saturated_share=sat,
        time_s=time.perf_counter() - t0,
        simulation=res,
    )
