"""Machine descriptions: schemas, loading with overrides, units."""

from planner.machines.loader import (
    apply_overrides,
    bundled_models,
    load_arm,
    load_model,
    load_vehicle,
    models_dir,
    read_yaml,
    repo_root,
)
from planner.machines.schema import (
    ArmModel,
    Friction,
    Joint,
    Motor,
    Quantity,
    Transmission,
    VehicleModel,
)
from planner.machines.units import to_si

__all__ = [
    "ArmModel",
    "Friction",
    "Joint",
    "Motor",
    "Quantity",
    "Transmission",
    "VehicleModel",
    "apply_overrides",
    "bundled_models",
    "load_arm",
    "load_model",
    "load_vehicle",
    "models_dir",
    "read_yaml",
    "repo_root",
    "to_si",
]
