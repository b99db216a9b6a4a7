"""Kinematics and dynamics of the arms: pinocchio rigid bodies, the seed's closed forms in
CasADi and as compiled kernels, the integrated DC-motor/transmission/friction model, the extra
joint effects and the environment's loads.

The names below are imported on first use: kinematics alone (what `planner check` needs) loads
neither pinocchio nor CasADi nor numba.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from planner.lazy import lazy_attributes

if TYPE_CHECKING:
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

_WHERE = {
    "ActuatorSet": "actuator",
    "ArmEffects": "effects",
    "ClosedFormDynamics": "closed_form",
    "ClosedFormParams": "closed_form",
    "ExternalLoad": "loads",
    "ForwardKinematics": "kinematics",
    "IKSolution": "kinematics",
    "JointLimitError": "kinematics",
    "KinematicsError": "kinematics",
    "LinkParameters": "closed_form",
    "LoadTerm": "loads",
    "MotorState": "actuator",
    "RigidBody": "rigid_body",
    "TabulatedLoad": "loads",
    "ToolForce": "loads",
    "UnreachableTargetError": "kinematics",
    "auger_spindle_angle": "kinematics",
    "casadi_dynamics": "closed_form",
    "closed_form_params": "closed_form",
    "composite_last_link": "closed_form",
    "dh_transform": "rigid_body",
    "forward_kinematics": "kinematics",
    "inertia_matrix": "rigid_body",
    "inverse_kinematics": "kinematics",
    "jacobian": "kinematics",
    "kinematic_structure": "kinematics",
    "tool_positions": "kinematics",
}


__getattr__ = lazy_attributes(__name__, _WHERE)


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
