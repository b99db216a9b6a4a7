"""Kinematics and dynamics of the arms: pinocchio rigid bodies, the seed's closed forms in
CasADi and as compiled kernels, the integrated DC-motor/transmission/friction model, the extra
joint effects and the environment's loads."""

from planner.dynamics.actuator import ActuatorSet, MotorState
from planner.dynamics.closed_form import (
    ClosedFormDynamics,
    ClosedFormParams,
    LinkParameters,
    casadi_dynamics,
    closed_form_params,
    composite_last_link,
)
from planner.dynamics.effects import ArmEffects
from planner.dynamics.kinematics import (
    ForwardKinematics,
    IKSolution,
    JointLimitError,
    KinematicsError,
    UnreachableTargetError,
    auger_spindle_angle,
    forward_kinematics,
    inverse_kinematics,
    jacobian,
    kinematic_structure,
    tool_positions,
)
from planner.dynamics.loads import ExternalLoad, LoadTerm, TabulatedLoad, ToolForce
from planner.dynamics.rigid_body import RigidBody, dh_transform, inertia_matrix

__all__ = [
    "ActuatorSet",
    "ArmEffects",
    "ClosedFormDynamics",
    "ClosedFormParams",
    "ExternalLoad",
    "ForwardKinematics",
    "IKSolution",
    "JointLimitError",
    "KinematicsError",
    "LinkParameters",
    "LoadTerm",
    "MotorState",
    "RigidBody",
    "TabulatedLoad",
    "ToolForce",
    "UnreachableTargetError",
    "auger_spindle_angle",
    "casadi_dynamics",
    "closed_form_params",
    "composite_last_link",
    "dh_transform",
    "forward_kinematics",
    "inertia_matrix",
    "inverse_kinematics",
    "jacobian",
    "kinematic_structure",
    "tool_positions",
]
