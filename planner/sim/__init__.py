"""Forward simulators: voltage in, motor-side motion out.

:mod:`planner.sim.arm` is the whole-arm simulator, :mod:`planner.sim.controller` its joint
controller (configuration and gain design), :mod:`planner.sim.reference` what it tracks,
:mod:`planner.sim.result` what a run returns, :mod:`planner.sim.engine` its Python engine and
:mod:`planner.sim.arm_kernel` the compiled one; :mod:`planner.sim.joint` simulates one joint.

The model pieces the planner shares (effects, loads, the closed-form kernels) live in
:mod:`planner.dynamics`; ``ExternalLoad``, ``LoadTerm``, ``TabulatedLoad`` and ``ToolForce``
are re-exported here for callers of the old paths.
"""

from planner.dynamics.loads import ExternalLoad, LoadTerm, TabulatedLoad, ToolForce
from planner.sim.arm import ArmSimulator
from planner.sim.controller import (
    ControllerConfig,
    ControllerGains,
    derive_gains,
    feedback_reserve_A,
)
from planner.sim.joint import (
    EFFECT_PARAMETERS,
    JointParams,
    JointResponse,
    simulate_joint,
)
from planner.sim.reference import ArmReference
from planner.sim.result import EnergyLedger, SimEvent, SimResult

__all__ = [
    "EFFECT_PARAMETERS",
    "ArmReference",
    "ArmSimulator",
    "ControllerConfig",
    "ControllerGains",
    "EnergyLedger",
    "ExternalLoad",
    "JointParams",
    "JointResponse",
    "LoadTerm",
    "SimEvent",
    "SimResult",
    "TabulatedLoad",
    "ToolForce",
    "derive_gains",
    "feedback_reserve_A",
    "simulate_joint",
]
