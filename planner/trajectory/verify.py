"""Verification of a plan by forward simulation of the full model with a realistic controller.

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

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from planner.dynamics import ActuatorSet
from planner.errors import PlannerError
from planner.machines.schema import ArmModel
from planner.trajectory.constraints import ExternalLoad, ToolForce
from planner.trajectory.result import JointTrajectory, Violation

if TYPE_CHECKING:
    from planner.sim import ControllerConfig

__all__ = [
    "SPEED_TOLERANCE",
    "TRACKING_TOLERANCE_M",
    "SimulationCheck",
    "default_controller",
    "verify_trajectory",
]

FloatArray = NDArray[np.float64]

TRACKING_TOLERANCE_M = 1e-3
"""Largest tool-tip tracking error of a verified plan, m (issue 3)."""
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


def default_controller() -> ControllerConfig:
    """The verification controller: the simulator's feedforward + PD on the quantised encoder at
    1 kHz (10 Hz bandwidth), with the encoder-velocity low-pass at 100 Hz and damping ratio 0.05.

    Why not the simulator's defaults (ζ = 1, 20 Hz filter): the velocity estimate then lags the
    reference by several ms, and kd·(q̇_ref − q̇_est) fights the feedforward whenever the plan
    accelerates hard, costing up to 30 % extra current and 3 mm of tracking on the trailer arm.
    The derived kd is max(0, 2ζω_n·I_eq − B): with ζ = 0.05 it is essentially zero and the
    damping comes from the motor itself (B = b + Km·Kb/Ra, the back-EMF), as in a
    feedforward-dominated servo.
    """
    from planner.sim import ControllerConfig

    return ControllerConfig(velocity_filter_hz=100.0, damping_ratio=0.05)


def _plan_at(traj: JointTrajectory, t: FloatArray) -> FloatArray:
    """Plan joint positions at times ``t`` (linear between samples, held after the end)."""
    tt = np.clip(t, 0.0, traj.duration_s)
    return np.column_stack([np.interp(tt, traj.time_s, traj.q[:, j]) for j in range(traj.dof)])


def verify_trajectory(
    arm: ArmModel,
    trajectory: JointTrajectory,
    payload_kg: float | None = None,
    external_load: ExternalLoad | None = None,
    tool_force: ToolForce | None = None,
    controller: object | None = None,
    tracking_tolerance_m: float = TRACKING_TOLERANCE_M,
    settle_s: float = 0.1,
) -> SimulationCheck:
    """Simulate ``trajectory`` with the realistic controller and check it (module docstring).

    Args:
        controller: a ``planner.sim.ControllerConfig`` (default: :func:`default_controller`).

    Raises:
        PlannerError: the simulator failed (its message is kept).
    """
    from planner.sim import ArmReference, ArmSimulator
    from planner.sim import ControllerConfig as _Config

    t0 = time.perf_counter()
    if controller is not None and not isinstance(controller, _Config):
        raise PlannerError(f"controller must be a planner.sim.ControllerConfig, got {controller!r}")
    act = ActuatorSet(arm)
    names = [j.name for j in arm.joints]
    sim = ArmSimulator(
        arm, payload_kg=payload_kg, external_load=external_load, tool_force=tool_force
    )
    ref = ArmReference(
        time_s=trajectory.time_s, q=trajectory.q, qd=trajectory.qd, qdd=trajectory.qdd
    )
    ctl = controller if controller is not None else default_controller()
    try:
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
                        name,
                        first(over),
                        float(val.max()),
                        float(limit),
                        f"joint {name}: simulated {constraint} reaches {val.max():.4g} {u}, "
                        f"limit {limit:.4g} {u}",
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
                    name,
                    first(out),
                    worst,
                    float(hi[j] if worst > hi[j] else lo[j]),
                    f"joint {name} leaves its travel [{lo[j]:.4g}, {hi[j]:.4g}] {unit}: "
                    f"reaches {worst:.4g} {unit}",
                )
            )
    if err.max() > tracking_tolerance_m:
        violations.append(
            Violation(
                "tracking",
                "",
                first(err > tracking_tolerance_m),
                float(err.max()),
                tracking_tolerance_m,
                f"the tool tip strays {1e3 * err.max():.3g} mm from the plan "
                f"(tolerance {1e3 * tracking_tolerance_m:.3g} mm)",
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
    )
