"""Kinematics and dynamics of the arms: pinocchio rigid bodies, the seed's closed forms in
CasADi, and the integrated DC-motor/transmission/friction model."""

from planner.dynamics.actuator import ActuatorSet, MotorState
from planner.dynamics.rigid_body import RigidBody, dh_transform, inertia_matrix

__all__ = [
    "ActuatorSet",
    "MotorState",
    "RigidBody",
    "dh_transform",
    "inertia_matrix",
]
