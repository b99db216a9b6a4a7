"""Trajectory optimisation and mission planning for remote soil sampling.

Stages, data flowing one way: ``machines`` (descriptions, units) → ``dynamics`` (kinematics,
rigid-body and actuator models) → ``sim`` (forward simulation) → ``trajectory`` (time-optimal
joint motion, verification) and ``routing`` (vehicle routes) → ``mission`` → ``batch``;
``ident`` fits and corrects joint models from measured logs.
"""

from planner.errors import (
    DatasetError,
    InfeasibleError,
    InputError,
    ModelFileError,
    PlannerError,
)

__all__ = [
    "DatasetError",
    "InfeasibleError",
    "InputError",
    "ModelFileError",
    "PlannerError",
]

__version__ = "0.1.0"
