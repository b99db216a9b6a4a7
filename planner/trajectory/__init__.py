"""Time-optimal joint trajectories under DC-motor voltage, current and friction limits.

Data flows one way: a joint path (:mod:`~planner.trajectory.path`) → motor-limit constraints
(:mod:`~planner.trajectory.constraints`) → time-optimal parametrisation
(:mod:`~planner.trajectory.toppra_backend`, or the OCP / online generator) → a sampled trajectory
(:mod:`~planner.trajectory.result`) → verification by forward simulation
(:mod:`~planner.trajectory.verify`). :func:`plan_move` does all of it.

The names below are imported on first use: the mission stage reads this stage's result types
without loading toppra, pinocchio and the simulator (``planner check`` plans nothing).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from planner.lazy import lazy_attributes

if TYPE_CHECKING:
    from planner.trajectory.api import METHODS, inverse_model, plan_move, plan_tool_move
    from planner.trajectory.constraints import MotorLimitConstraint, PathDynamics, PlanningLimits
    from planner.trajectory.ocp import OcpSolution, OcpSolver, solve_ocp
    from planner.trajectory.online import MotionLimits, OnlineMotion, OnlineOutput, plan_online
    from planner.trajectory.path import JointPath, joint_path, joints_for_tool_points
    from planner.trajectory.result import Binding, JointTrajectory, MoveResult, Violation
    from planner.trajectory.toppra_backend import ToppraSolution, sample_profile, solve_toppra
    from planner.trajectory.verify import SimulationCheck, verify_trajectory

_WHERE = {
    "METHODS": "api",
    "inverse_model": "api",
    "plan_move": "api",
    "plan_tool_move": "api",
    "MotorLimitConstraint": "constraints",
    "PathDynamics": "constraints",
    "PlanningLimits": "constraints",
    "OcpSolution": "ocp",
    "OcpSolver": "ocp",
    "solve_ocp": "ocp",
    "MotionLimits": "online",
    "OnlineMotion": "online",
    "OnlineOutput": "online",
    "plan_online": "online",
    "JointPath": "path",
    "joint_path": "path",
    "joints_for_tool_points": "path",
    "Binding": "result",
    "JointTrajectory": "result",
    "MoveResult": "result",
    "Violation": "result",
    "ToppraSolution": "toppra_backend",
    "sample_profile": "toppra_backend",
    "solve_toppra": "toppra_backend",
    "SimulationCheck": "verify",
    "verify_trajectory": "verify",
}


__getattr__ = lazy_attributes(__name__, _WHERE)


__all__ = [
    "METHODS",
    "Binding",
    "JointPath",
    "JointTrajectory",
    "MotionLimits",
    "MotorLimitConstraint",
    "MoveResult",
    "OcpSolution",
    "OcpSolver",
    "OnlineMotion",
    "OnlineOutput",
    "PathDynamics",
    "PlanningLimits",
    "SimulationCheck",
    "ToppraSolution",
    "Violation",
    "inverse_model",
    "joint_path",
    "joints_for_tool_points",
    "plan_move",
    "plan_online",
    "plan_tool_move",
    "sample_profile",
    "solve_ocp",
    "solve_toppra",
    "verify_trajectory",
]
