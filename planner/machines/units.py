"""Unit conversion at the edge: model and mission files may quote a value in the unit its source
uses (the seed's oz-in, V/krpm, mph ...); everything inside the package is SI.

A unit belongs to one dimension; converting a value asks for the dimension the field expects, so
a torque given in inches is refused rather than silently scaled.
"""

from __future__ import annotations

import math

__all__ = ["DIMENSIONS", "UNITS", "UnitError", "si_unit", "to_si"]

_OZ_IN = 7.0615518e-3  # N·m per oz-in (1 ozf · 1 in)
_RPM = 2.0 * math.pi / 60.0  # rad/s per rpm
_LBF = 4.4482216152605  # N per lbf
_LB = 0.45359237  # kg per lb

# unit name -> (dimension, factor to SI)
UNITS: dict[str, tuple[str, float]] = {
    # dimensionless
    "1": ("dimensionless", 1.0),
    "%": ("dimensionless", 0.01),
    # length
    "m": ("length", 1.0),
    "mm": ("length", 1e-3),
    "cm": ("length", 1e-2),
    "km": ("length", 1e3),
    "in": ("length", 0.0254),
    "ft": ("length", 0.3048),
    "mi": ("length", 1609.344),
    # screw lead (length per revolution)
    "m/rev": ("lead", 1.0),
    "mm/rev": ("lead", 1e-3),
    "in/rev": ("lead", 0.0254),
    # angle
    "rad": ("angle", 1.0),
    "deg": ("angle", math.pi / 180.0),
    "rev": ("angle", 2.0 * math.pi),
    # mass
    "kg": ("mass", 1.0),
    "g": ("mass", 1e-3),
    "lb": ("mass", _LB),
    # time
    "s": ("time", 1.0),
    "ms": ("time", 1e-3),
    "min": ("time", 60.0),
    "h": ("time", 3600.0),
    # frequency
    "Hz": ("frequency", 1.0),
    # speed
    "m/s": ("speed", 1.0),
    "km/h": ("speed", 1.0 / 3.6),
    "mph": ("speed", 0.44704),
    "in/s": ("speed", 0.0254),
    "mm/s": ("speed", 1e-3),
    # angular speed
    "rad/s": ("angular_speed", 1.0),
    "rpm": ("angular_speed", _RPM),
    "krpm": ("angular_speed", 1000.0 * _RPM),
    "deg/s": ("angular_speed", math.pi / 180.0),
    # acceleration
    "m/s2": ("acceleration", 1.0),
    "g0": ("acceleration", 9.80665),
    # force
    "N": ("force", 1.0),
    "kN": ("force", 1e3),
    "lbf": ("force", _LBF),
    # torque
    "N*m": ("torque", 1.0),
    "oz-in": ("torque", _OZ_IN),
    "lb-in": ("torque", _LBF * 0.0254),
    "ft-lb": ("torque", _LBF * 0.3048),
    # rotational inertia
    "kg*m2": ("inertia", 1.0),
    "g*cm2": ("inertia", 1e-7),
    "oz-in-s2": ("inertia", _OZ_IN),
    # rotational viscous damping (torque per angular speed)
    "N*m*s/rad": ("rot_damping", 1.0),
    "oz-in-s/rad": ("rot_damping", _OZ_IN),
    "oz-in/krpm": ("rot_damping", _OZ_IN / (1000.0 * _RPM)),
    # motor torque constant
    "N*m/A": ("torque_constant", 1.0),
    "oz-in/A": ("torque_constant", _OZ_IN),
    # back-EMF constant
    "V*s/rad": ("emf_constant", 1.0),
    "V/krpm": ("emf_constant", 1.0 / (1000.0 * _RPM)),
    # electrical
    "V": ("voltage", 1.0),
    "A": ("current", 1.0),
    "ohm": ("resistance", 1.0),
    "H": ("inductance", 1.0),
    "mH": ("inductance", 1e-3),
    "W": ("power", 1.0),
    "kW": ("power", 1e3),
    "hp": ("power", 745.7),
    # volume
    "m3": ("volume", 1.0),
    "cm3": ("volume", 1e-6),
    # stiffness
    "N*m/rad": ("rot_stiffness", 1.0),
    "N/m": ("stiffness", 1.0),
    "N*s/m": ("damping", 1.0),
}

#: Every dimension and its SI unit.
DIMENSIONS: dict[str, str] = {
    "dimensionless": "1",
    "length": "m",
    "lead": "m/rev",
    "angle": "rad",
    "mass": "kg",
    "time": "s",
    "frequency": "Hz",
    "speed": "m/s",
    "angular_speed": "rad/s",
    "acceleration": "m/s2",
    "force": "N",
    "torque": "N*m",
    "inertia": "kg*m2",
    "rot_damping": "N*m*s/rad",
    "torque_constant": "N*m/A",
    "emf_constant": "V*s/rad",
    "voltage": "V",
    "current": "A",
    "resistance": "ohm",
    "inductance": "H",
    "power": "W",
    "volume": "m3",
    "rot_stiffness": "N*m/rad",
    "stiffness": "N/m",
    "damping": "N*s/m",
}


class UnitError(ValueError):
    """A unit that is unknown or does not fit the field's dimension."""


def si_unit(dimension: str) -> str:
    """The SI unit of a dimension, e.g. ``si_unit("torque") == "N*m"``."""
    return DIMENSIONS[dimension]


def to_si(value: float, unit: str, dimension: str) -> float:
    """Convert ``value`` given in ``unit`` to the SI unit of ``dimension``.

    Raises:
        UnitError: the unit is unknown, or measures another dimension.
    """
    if unit not in UNITS:
        known = ", ".join(sorted(u for u, (d, _) in UNITS.items() if d == dimension))
        raise UnitError(
            f"unknown unit {unit!r}; for a field of dimension {dimension} use one of: {known}"
        )
    dim, factor = UNITS[unit]
    if dim != dimension:
        known = ", ".join(sorted(u for u, (d, _) in UNITS.items() if d == dimension))
        raise UnitError(
            f"unit {unit!r} measures {dim}, but this field is of dimension {dimension}; "
            f"use one of: {known}"
        )
    return value * factor
