"""Schemas of the machine descriptions in ``models/`` (pydantic, validated on load).

Every number in a model file is a *quantity*: ``{value: ..., source: "...", unit: "..."}``.
``source`` is the seed section or table it comes from, or ``"assumed: <why>"``; ``unit`` is
optional and defaults to the field's SI unit (the suffix of the field name says which: ``_m``,
``_rad``, ``_Nm`` ...). After validation every ``value`` is SI and ``given`` keeps what the file
said (``"192 oz-in"``) so that nothing a user wrote is lost.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator

from planner.machines.units import UnitError, si_unit, to_si

__all__ = [
    "DH",
    "EFFECT_PARAMETERS",
    "Actuator",
    "ArmModel",
    "Comms",
    "Friction",
    "Joint",
    "LinkInertia",
    "Motor",
    "Payload",
    "Quantity",
    "Tool",
    "Trailer",
    "Transmission",
    "VehicleModel",
]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Quantity(_Strict):
    """A number with its provenance. ``value`` is SI after validation (a float or a vector)."""

    value: float | list[float]
    source: str = Field(min_length=1, description="seed section/table, or 'assumed: <why>'")
    unit: str | None = Field(default=None, description="unit of the value as written; SI if absent")
    given: str | None = Field(default=None, description="the value as the file wrote it")

    @property
    def v(self) -> float:
        """The SI value of a scalar quantity."""
        if isinstance(self.value, list):
            raise TypeError("this quantity is a vector; use .vec")
        return float(self.value)

    @property
    def vec(self) -> list[float]:
        """The SI value of a vector quantity."""
        if not isinstance(self.value, list):
            return [float(self.value)]
        return [float(x) for x in self.value]


def convert(q: Quantity, dimension: str, length: int | None = None) -> Quantity:
    """Return ``q`` with its value in the SI unit of ``dimension`` (vector of ``length`` if set)."""
    if length is not None:
        if not isinstance(q.value, list) or len(q.value) != length:
            raise ValueError(f"expected a list of {length} numbers, got {q.value!r}")
    elif isinstance(q.value, list):
        raise ValueError(f"expected one number, got a list {q.value!r}")
    if q.unit is None or q.unit == si_unit(dimension):
        if q.given is not None:
            return q
        return q.model_copy(update={"unit": si_unit(dimension)})
    try:
        if isinstance(q.value, list):
            value: float | list[float] = [to_si(x, q.unit, dimension) for x in q.value]
        else:
            value = to_si(q.value, q.unit, dimension)
    except UnitError as exc:
        raise ValueError(str(exc)) from exc
    given = f"{q.value} {q.unit}"
    return q.model_copy(update={"value": value, "unit": si_unit(dimension), "given": given})


def _q(
    dimension: str,
    length: int | None = None,
    positive: bool = False,
    at_most: float | None = None,
    why: str = "",
    at_least: float | None = None,
) -> Callable[[Quantity], Quantity]:
    """A validator of a quantity of ``dimension``: SI conversion, finite, and the bounds.

    ``at_most`` / ``at_least`` (SI) are plausibility bounds: a value beyond them is no
    machine this planner models (a vehicle override of 100 m/s top speed), and ``why`` says
    where the bound comes from.
    """

    def check(q: Quantity) -> Quantity:
        out = convert(q, dimension, length)
        if any(not math.isfinite(x) for x in out.vec):
            raise ValueError(f"must be finite, got {out.value}")
        if positive and any(x <= 0.0 for x in out.vec):
            raise ValueError(f"must be > 0, got {out.value}")
        unit = "" if dimension == "dimensionless" else f" {si_unit(dimension)}"
        shown = out.value if isinstance(out.value, list) else f"{out.value:g}"
        if at_most is not None and any(x > at_most for x in out.vec):
            raise ValueError(f"{shown}{unit} is not plausible: at most {at_most:g}{unit} ({why})")
        if at_least is not None and any(x < at_least for x in out.vec):
            raise ValueError(f"{shown}{unit} is not plausible: at least {at_least:g}{unit} ({why})")
        return out

    return check


Length = Annotated[Quantity, AfterValidator(_q("length"))]
PosLength = Annotated[Quantity, AfterValidator(_q("length", positive=True))]
Vec3_m = Annotated[Quantity, AfterValidator(_q("length", 3))]
Angle = Annotated[Quantity, AfterValidator(_q("angle"))]
PosAngle = Annotated[Quantity, AfterValidator(_q("angle", positive=True))]
Mass = Annotated[Quantity, AfterValidator(_q("mass"))]
PosMass = Annotated[Quantity, AfterValidator(_q("mass", positive=True))]
Inertia6 = Annotated[Quantity, AfterValidator(_q("inertia", 6))]
PosInertia = Annotated[Quantity, AfterValidator(_q("inertia", positive=True))]
Inertia = Annotated[Quantity, AfterValidator(_q("inertia"))]
Ratio = Annotated[Quantity, AfterValidator(_q("dimensionless", positive=True))]
Dimensionless = Annotated[Quantity, AfterValidator(_q("dimensionless"))]
Lead = Annotated[Quantity, AfterValidator(_q("lead", positive=True))]
Torque = Annotated[Quantity, AfterValidator(_q("torque"))]
PosTorque = Annotated[Quantity, AfterValidator(_q("torque", positive=True))]
RotDamping = Annotated[Quantity, AfterValidator(_q("rot_damping"))]
TorqueConst = Annotated[Quantity, AfterValidator(_q("torque_constant", positive=True))]
EmfConst = Annotated[Quantity, AfterValidator(_q("emf_constant", positive=True))]
Resistance = Annotated[Quantity, AfterValidator(_q("resistance", positive=True))]
Inductance = Annotated[Quantity, AfterValidator(_q("inductance"))]
Voltage = Annotated[Quantity, AfterValidator(_q("voltage", positive=True))]
Current = Annotated[Quantity, AfterValidator(_q("current", positive=True))]
AngSpeed = Annotated[Quantity, AfterValidator(_q("angular_speed", positive=True))]
Speed = Annotated[Quantity, AfterValidator(_q("speed", positive=True))]
Accel3 = Annotated[Quantity, AfterValidator(_q("acceleration", 3))]
Accel = Annotated[Quantity, AfterValidator(_q("acceleration", positive=True))]
Force = Annotated[Quantity, AfterValidator(_q("force"))]
Power = Annotated[Quantity, AfterValidator(_q("power", positive=True))]
Volume = Annotated[Quantity, AfterValidator(_q("volume", positive=True))]
Time = Annotated[Quantity, AfterValidator(_q("time", positive=True))]
TimeNonNeg = Annotated[Quantity, AfterValidator(_q("time"))]
Frequency = Annotated[Quantity, AfterValidator(_q("frequency", positive=True))]
RotStiffness = Annotated[Quantity, AfterValidator(_q("rot_stiffness", positive=True))]

# Plausibility bounds (SI): beyond them a value is a typo or a unit slip, not a machine.
_SITE_VEHICLE = "assumed: a site vehicle off road, the seed's tops at 6.7 m/s (15 mph, 4.3)"
_FRICTION = "assumed: tyre-soil friction coefficient at most 1"
DriveSpeed = Annotated[
    Quantity, AfterValidator(_q("speed", positive=True, at_most=30.0, why=_SITE_VEHICLE))
]
GroundAccel = Annotated[
    Quantity, AfterValidator(_q("acceleration", positive=True, at_most=9.81, why=_FRICTION))
]
SlopeAngle = Annotated[
    Quantity, AfterValidator(_q("angle", positive=True, at_most=math.pi / 4, why=_FRICTION))
]
SteerAngle = Annotated[
    Quantity,
    AfterValidator(
        _q("angle", positive=True, at_most=math.pi / 3, why="assumed: Ackermann wheels ≤ 60°")
    ),
]
RadioRange = Annotated[
    Quantity,
    AfterValidator(
        _q("length", positive=True, at_most=1e5, why="assumed: a ground radio link ≤ 100 km")
    ),
]
TetherLength = Annotated[
    Quantity,
    AfterValidator(
        _q("length", positive=True, at_most=1e4, why="assumed: an umbilical cable ≤ 10 km")
    ),
]
VehicleLength = Annotated[
    Quantity,
    AfterValidator(_q("length", positive=True, at_most=20.0, why="assumed: a road-legal size")),
]
VehicleMassKg = Annotated[
    Quantity,
    AfterValidator(_q("mass", positive=True, at_most=5e4, why="assumed: ≤ 50 t off road")),
]
EnginePower = Annotated[
    Quantity,
    AfterValidator(_q("power", positive=True, at_most=1e6, why="assumed: ≤ 1 MW for 50 t")),
]
Efficiency = Annotated[
    Quantity,
    AfterValidator(
        _q("dimensionless", positive=True, at_most=1.0, why="an efficiency cannot exceed 1")
    ),
]
RollingResistance = Annotated[
    Quantity,
    AfterValidator(
        _q(
            "dimensionless",
            at_most=0.5,
            at_least=0.0,
            why="assumed: 0.01 on pavement to 0.3 in soft sand",
        )
    ),
]
MotorVoltage = Annotated[
    Quantity,
    AfterValidator(_q("voltage", positive=True, at_most=1000.0, why="assumed: low-voltage drive")),
]
MotorCurrent = Annotated[
    Quantity,
    AfterValidator(
        _q("current", positive=True, at_most=2000.0, why="assumed: servo drives ≤ 2 kA")
    ),
]
MotorSpeed = Annotated[
    Quantity,
    AfterValidator(
        _q(
            "angular_speed",
            positive=True,
            at_most=1e4,
            why="assumed: ≤ 95 000 rpm, beyond any servo motor",
        )
    ),
]


# --------------------------------------------------------------------------- arms

#: Extra physical effects a joint may carry (``Joint.effects``), each with its SI parameters.
#: The simulators and the discrepancy workflow implement exactly these.
EFFECT_PARAMETERS: dict[str, tuple[str, ...]] = {
    "stribeck": ("excess_Nm", "speed_rad_per_s"),
    "position_ripple": ("amplitude_Nm", "cycles_per_rev", "phase_rad"),
    "backlash": ("gap_rad",),
    "armature_inductance": ("inductance_H",),
    "gravity": ("amplitude_Nm", "phase_rad"),
    "joint_compliance": ("stiffness_Nm_per_rad", "damping_Nm_s_per_rad"),
}


class DH(_Strict):
    """Craig's modified Denavit–Hartenberg row of joint i: a_{i-1}, α_{i-1}, d_i, θ_i.

    The joint variable adds to ``d_m`` (prismatic) or to ``theta_rad`` (revolute).
    """

    a_m: Length
    alpha_rad: Angle
    d_m: Length
    theta_rad: Angle


class LinkInertia(_Strict):
    """Rigid-body parameters of the link moved by joint i, in frame {i}."""

    mass_kg: Mass
    com_m: Vec3_m = Field(description="centre of mass in frame {i}, [x, y, z] m")
    inertia_kg_m2: Inertia6 = Field(
        description="about the centre of mass, axes of frame {i}: [Ixx, Iyy, Izz, Ixy, Ixz, Iyz]"
    )


class Motor(_Strict):
    """Armature-controlled permanent-magnet DC motor (6.7–6.12, table D.3)."""

    model: str
    Km_Nm_per_A: TorqueConst
    Kb_V_s_per_rad: EmfConst
    Ra_ohm: Resistance
    La_H: Inductance
    J_rotor_kg_m2: PosInertia
    V_max_V: MotorVoltage
    I_peak_A: MotorCurrent
    tau_cont_stall_Nm: PosTorque
    tau_peak_Nm: PosTorque
    no_load_speed_rad_per_s: MotorSpeed
    damping_Nm_s_per_rad: RotDamping = Field(
        description="the motor's own damping; informative only: the joint's identified viscous "
        "friction (table 7.1) already includes it, so models do not add it again"
    )

    @property
    def I_cont_A(self) -> float:
        """Continuous (thermal) current rating, A: continuous stall torque / Km."""
        return self.tau_cont_stall_Nm.v / self.Km_Nm_per_A.v


class Transmission(_Strict):
    """Motor-to-joint transmission (6.13–6.24).

    ``ball_screw``: joint displacement d = lead/(2π) · θ_m. ``harmonic_drive``: θ = θ_m / (ratio ·
    belt_ratio). ``J_extra_kg_m2`` is the inertia on the motor shaft beyond the rotor (screw,
    wave generator, pulley).
    """

    kind: Literal["ball_screw", "harmonic_drive"]
    lead_m_per_rev: Lead | None = None
    ratio: Ratio | None = None
    belt_ratio: Ratio | None = None
    J_extra_kg_m2: Inertia
    efficiency: Ratio

    @model_validator(mode="after")
    def _check(self) -> Transmission:
        if self.kind == "ball_screw" and self.lead_m_per_rev is None:
            raise ValueError("a ball_screw needs lead_m_per_rev")
        if self.kind == "harmonic_drive" and self.ratio is None:
            raise ValueError("a harmonic_drive needs ratio")
        if self.efficiency.v > 1.0:
            raise ValueError("efficiency must be ≤ 1")
        if self.J_extra_kg_m2.v < 0.0:
            raise ValueError(
                f"J_extra_kg_m2 must be ≥ 0 (inertia beyond the rotor), got {self.J_extra_kg_m2.v}"
            )
        return self

    @property
    def motor_rad_per_joint_unit(self) -> float:
        """Motor radians per joint unit (per m for a screw, per rad for a gear): 1/TR."""
        if self.kind == "ball_screw":
            assert self.lead_m_per_rev is not None  # checked in _check
            return 2.0 * math.pi / self.lead_m_per_rev.v
        assert self.ratio is not None  # checked in _check
        belt = self.belt_ratio.v if self.belt_ratio is not None else 1.0
        return self.ratio.v * belt


class Friction(_Strict):
    """Friction at the motor shaft, asymmetric by sense of motion (7.11, table 7.1).

    ``coulomb_neg_Nm`` is signed as in table 7.1 (negative). Viscous coefficients are ≥ 0.
    """

    coulomb_pos_Nm: Torque
    coulomb_neg_Nm: Torque
    viscous_pos_Nm_s_per_rad: RotDamping
    viscous_neg_Nm_s_per_rad: RotDamping
    stiction_Nm: Torque

    @model_validator(mode="after")
    def _check(self) -> Friction:
        if self.coulomb_pos_Nm.v < 0 or self.coulomb_neg_Nm.v > 0:
            raise ValueError("coulomb_pos_Nm must be ≥ 0 and coulomb_neg_Nm ≤ 0 (table 7.1 signs)")
        if self.viscous_pos_Nm_s_per_rad.v < 0 or self.viscous_neg_Nm_s_per_rad.v < 0:
            raise ValueError("viscous coefficients must be ≥ 0")
        if self.stiction_Nm.v < 0:
            raise ValueError("stiction_Nm must be ≥ 0")
        return self


class Joint(_Strict):
    """One joint: its D-H row, travel, the link it moves, and its drive."""

    name: str = Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")
    type: Literal["prismatic", "revolute"]
    dh: DH
    lower: Quantity = Field(description="lower travel limit, m or rad")
    upper: Quantity = Field(description="upper travel limit, m or rad")
    continuous: bool = Field(default=False, description="revolute joint with no travel limit")
    link: LinkInertia
    motor: Motor
    transmission: Transmission
    friction: Friction
    encoder_counts_per_rev: Ratio
    effects: dict[str, dict[str, Quantity]] = Field(
        default_factory=dict,
        description="extra physical effects found by `planner discrepancy` (name -> SI parameters);"
        " empty for the seed's nominal model (6.31 with 7.11)",
    )

    @model_validator(mode="after")
    def _check(self) -> Joint:
        for eff, pars in self.effects.items():
            if eff not in EFFECT_PARAMETERS:
                raise ValueError(
                    f"unknown effect {eff!r} in effects; known: {sorted(EFFECT_PARAMETERS)}"
                )
            want = set(EFFECT_PARAMETERS[eff])
            if set(pars) != want:
                raise ValueError(
                    f"effect {eff!r} needs exactly the parameters {sorted(want)}, "
                    f"got {sorted(pars)}"
                )
            for key, q in pars.items():
                if isinstance(q.value, list) or not math.isfinite(q.v):
                    raise ValueError(f"effects.{eff}.{key} must be one finite number (SI)")
        dim = "length" if self.type == "prismatic" else "angle"
        lower = convert(self.lower, dim)
        upper = convert(self.upper, dim)
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        if not lower.v < upper.v:
            raise ValueError(f"lower ({lower.v}) must be below upper ({upper.v})")
        return self

    @property
    def motor_rad_per_joint_unit(self) -> float:
        """Motor radians per joint unit (m or rad)."""
        return self.transmission.motor_rad_per_joint_unit

    @property
    def unit(self) -> str:
        """Unit of the joint variable: "m" or "rad"."""
        return "m" if self.type == "prismatic" else "rad"


class Tool(_Strict):
    """The end effector: the tool tip in the last joint's frame, and the tool's own mass."""

    name: str
    tip_m: Vec3_m = Field(description="tool tip in the last joint frame, [x, y, z] m")
    mass_kg: Mass = Field(description="mass of the end effector")
    com_m: Vec3_m = Field(description="end-effector centre of mass in the last joint frame, m")
    inertia_kg_m2: Inertia6 = Field(
        description="about its centre of mass, last joint axes: [Ixx, Iyy, Izz, Ixy, Ixz, Iyz]"
    )


class Payload(_Strict):
    """Load carried at the tool tip (in addition to the tool)."""

    default_kg: Mass
    capacity_kg: PosMass


class ArmModel(_Strict):
    """A serial manipulator: joints in order from the base, its tool and payload."""

    name: str
    kind: Literal["arm"]
    description: str
    gravity_m_per_s2: Accel3 = Field(description="gravity vector in the base frame {0}, m/s²")
    joints: list[Joint] = Field(min_length=1)
    tool: Tool
    payload: Payload

    @model_validator(mode="after")
    def _check(self) -> ArmModel:
        names = [j.name for j in self.joints]
        if len(set(names)) != len(names):
            raise ValueError(f"joint names must be unique, got {names}")
        if self.payload.default_kg.v > self.payload.capacity_kg.v:
            raise ValueError("payload.default_kg exceeds payload.capacity_kg")
        return self

    @property
    def dof(self) -> int:
        """Number of joints."""
        return len(self.joints)

    def joint(self, name: str) -> Joint:
        """The joint called ``name``."""
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(f"no joint {name!r}; joints are {[j.name for j in self.joints]}")


# --------------------------------------------------------------------------- vehicle


class Actuator(_Strict):
    """A 12 V ball-drive linear actuator of the vehicle's controls (table D.1)."""

    model: str
    stroke_m: PosLength
    speed_m_per_s: Speed
    load_N: Force

    @property
    def full_stroke_s(self) -> float:
        """Time for one full stroke, s."""
        return self.stroke_m.v / self.speed_m_per_s.v


class Trailer(_Strict):
    """The towed manipulator trailer (single axle)."""

    hitch_offset_m: Length = Field(description="rear axle of the vehicle to the hitch point, m")
    length_m: PosLength = Field(description="hitch point to the trailer axle, m")
    body_length_m: PosLength
    body_width_m: PosLength
    body_rear_overhang_m: Length = Field(description="trailer axle to the rear of its body, m")
    mass_kg: PosMass
    jackknife_limit_rad: PosAngle


class Comms(_Strict):
    """Links from the operator's station in the protected area."""

    radio_range_m: RadioRange
    tether_length_m: TetherLength


class VehicleGeometry(_Strict):
    length_m: VehicleLength
    width_m: VehicleLength
    wheelbase_m: VehicleLength
    rear_overhang_m: Length = Field(description="rear axle to the rear bumper, m")
    front_wheel_diameter_m: PosLength
    rear_wheel_diameter_m: PosLength
    cg_height_m: PosLength
    track_m: PosLength


class VehicleMass(_Strict):
    curb_kg: VehicleMassKg
    payload_capacity_kg: VehicleMassKg


class Engine(_Strict):
    displacement_m3: Volume
    power_W: EnginePower
    drivetrain_efficiency: Efficiency
    rolling_resistance: RollingResistance


class Steering(_Strict):
    max_steer_rad: SteerAngle
    min_turn_radius_m: PosLength


class FieldTestPoint(_Strict):
    """One observation of the field test (4.3)."""

    speed_m_per_s: Speed
    grade_rad: Angle
    payload_kg: Mass
    kind: Literal["observed", "requirement"]


class VehicleLimits(_Strict):
    max_speed_m_per_s: DriveSpeed
    max_reverse_speed_m_per_s: DriveSpeed = Field(
        description="top speed in reverse, m/s (routing caps reverse legs with it)"
    )
    max_grade_rad: SlopeAngle
    max_side_slope_rad: SlopeAngle
    max_lateral_accel_m_per_s2: GroundAccel
    max_decel_m_per_s2: GroundAccel


class VehicleModel(_Strict):
    """The car-like guide vehicle (ch. 3, 4, app. D.1)."""

    name: str
    kind: Literal["vehicle"]
    description: str
    geometry: VehicleGeometry
    mass: VehicleMass
    engine: Engine
    steering: Steering
    actuators: dict[Literal["steering", "transmission", "throttle", "brake"], Actuator]
    shift_time_s: Time = Field(description="one F–N or N–R shift of the transmission actuator, s")
    limits: VehicleLimits
    trailer: Trailer
    comms: Comms
    field_test: list[FieldTestPoint]

    @model_validator(mode="after")
    def _check(self) -> VehicleModel:
        missing = {"steering", "transmission", "throttle", "brake"} - set(self.actuators)
        if missing:
            raise ValueError(f"actuators missing: {sorted(missing)}")
        return self
