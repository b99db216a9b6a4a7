"""Forward simulators: voltage in, motor-side motion out."""

from planner.sim.arm import (
    ArmReference,
    ArmSimulator,
    ControllerConfig,
    ExternalLoad,
    LoadTerm,
    SimResult,
    TabulatedLoad,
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
    "LoadTerm",
    "SimResult",
    "TabulatedLoad",
    "ToolForce",
    "simulate_joint",
]
