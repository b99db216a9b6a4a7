"""Forward simulators: voltage in, motor-side motion out."""

from planner.sim.arm import (
    ArmReference,
    ArmSimulator,
    ControllerConfig,
    ExternalLoad,
    SimResult,
    ToolForce,
)
from planner.sim.joint import (
    EFFECT_PARAMETERS,
    JointParams,
    JointResponse,
    simulate_joint,
)

__all__ = [
    "EFFECT_PARAMETERS",
    "ArmReference",
    "ArmSimulator",
    "ControllerConfig",
    "ExternalLoad",
    "JointParams",
    "JointResponse",
    "SimResult",
    "ToolForce",
    "simulate_joint",
]
