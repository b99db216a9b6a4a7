"""The machines of a mission, checked as input: what ``planner check`` and ``planner plan``
both refuse before any planning.

- Overrides (``machines.vehicle_overrides``, ``machines.arm_overrides``, ``comms.range_m``) are
  applied to a model that is valid without them, so an error found after applying them is the
  override's: it is reported at the mission's field (``machines.vehicle_overrides.limits.
  max_speed_m_per_s``), not at the bundled model file that was only its base.
- The arm must suit the mode (the auger arm in ``onboard_auger``, the trailer arm in
  ``trailer_ablation``), and the payloads must be within the machines' capacities.

Errors are :class:`MissionFieldError`: the field path and the problem, without the mission
file (a :class:`~planner.mission.schema.Mission` does not know it); the CLI adds the file
(:func:`planner.mission.messages.naming_mission_file`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

from planner.errors import InputError, ModelFileError
from planner.machines import ArmModel, VehicleModel, load_arm, load_vehicle
from planner.mission.schema import Mission
from planner.routing.site import Site

__all__ = [
    "MissionFieldError",
    "arm_kind",
    "check_comms_station",
    "check_machines",
    "load_mission_machines",
]

M = TypeVar("M", ArmModel, VehicleModel)


class MissionFieldError(InputError):
    """A mission field whose value cannot be used (the file is added by the caller).

    Attributes:
        field: dotted path of the field in the mission file.
        problem: what is wrong with it.
    """

    def __init__(self, field: str, problem: str, hint: str = "") -> None:
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}", hint)


def arm_kind(arm: ArmModel) -> str:
    """ "auger" (PPR, gravity along y0: the onboard auger arm, seed 8), "trailer" (PRR with
    gravity along -z0: the trailer's manipulator, seed 6) or "other"."""
    types = tuple(j.type for j in arm.joints)
    g = arm.gravity_m_per_s2.vec
    if types == ("prismatic", "prismatic", "revolute") and abs(g[1]) > abs(g[2]):
        return "auger"
    if types == ("prismatic", "revolute", "revolute") and abs(g[2]) > abs(g[1]):
        return "trailer"
    return "other"


_MODE_ARM = {"onboard_auger": "auger", "trailer_ablation": "trailer"}
_BUNDLED_FOR = {"auger": "auger_arm", "trailer": "trailer_arm"}


def load_mission_machines(mission: Mission) -> tuple[VehicleModel, ArmModel]:
    """The vehicle and the arm of ``mission`` with its overrides, checked
    (:func:`check_machines`).

    Raises:
        ModelFileError: a machine file that is invalid by itself.
        MissionFieldError: an override that makes the model invalid or implausible (at its
            mission field), an arm that does not suit the mode, a payload over a capacity.
    """
    m = mission.machines
    v_over: dict[str, Any] = dict(m.vehicle_overrides)
    fields = {k: f"machines.vehicle_overrides.{k}" for k in v_over}
    if mission.comms.range_m is not None:
        key = "comms.radio_range_m" if mission.comms.kind == "radio" else "comms.tether_length_m"
        v_over[key] = {"value": mission.comms.range_m, "source": "mission file: comms.range_m"}
        fields[key] = "comms.range_m"
    vehicle = _with_overrides(load_vehicle, m.vehicle, v_over, fields, "machines.vehicle")
    arm_name = m.arm or ("auger_arm" if mission.mode == "onboard_auger" else "trailer_arm")
    a_fields = {k: f"machines.arm_overrides.{k}" for k in m.arm_overrides}
    arm = _with_overrides(load_arm, arm_name, dict(m.arm_overrides), a_fields, "machines.arm")
    check_machines(mission, vehicle, arm)
    return vehicle, arm


def check_machines(mission: Mission, vehicle: VehicleModel, arm: ArmModel) -> None:
    """Refuse an arm that does not suit the mode and payloads beyond the capacities.

    Raises:
        MissionFieldError: naming ``machines.arm``, ``machines.vehicle_payload_kg`` or
            ``auger.sample_mass_kg``.
    """
    want = _MODE_ARM[mission.mode]
    kind = arm_kind(arm)
    if kind != want:
        what = "an arm of another kind" if kind == "other" else f"the {kind} arm type"
        raise MissionFieldError(
            "machines.arm",
            f"{arm.name} is {what}; {mission.mode} mode needs the {want} arm type "
            f"({'PPR, gravity along y0' if want == 'auger' else 'PRR, gravity along -z0'})",
            f"use machines.arm: {_BUNDLED_FOR[want]} (or a model that extends it), or change mode",
        )
    cap = vehicle.mass.payload_capacity_kg.v
    if mission.machines.vehicle_payload_kg > cap + 1e-9:
        raise MissionFieldError(
            "machines.vehicle_payload_kg",
            f"{mission.machines.vehicle_payload_kg:g} kg exceeds {vehicle.name}'s payload "
            f"capacity of {cap:g} kg",
            "carry less, or override mass.payload_capacity_kg if the vehicle really can",
        )
    arm_cap = arm.payload.capacity_kg.v
    if mission.mode == "onboard_auger" and mission.auger.sample_mass_kg > arm_cap + 1e-9:
        raise MissionFieldError(
            "auger.sample_mass_kg",
            f"{mission.auger.sample_mass_kg:g} kg exceeds {arm.name}'s payload capacity of "
            f"{arm_cap:g} kg",
            "a soil sample of a few hundred grams is usual",
        )


def check_comms_station(mission: Mission, site: Site) -> None:
    """Refuse radio or tether comms on a site map without the operator station (its ``base``
    feature), which the routing stage measures the range from.

    Raises:
        MissionFieldError: naming ``comms.kind``.
    """
    if site.station_xy_m is None:
        raise MissionFieldError(
            "comms.kind",
            f"{mission.comms.kind} needs the operator station, the site map's `base` feature, "
            f"to measure its range from; {mission.site.map} has none",
            "add a polygon with properties.kind = base (the staging area) to the site map",
        )


def _with_overrides(
    loader: Callable[..., M],
    name: str,
    overrides: Mapping[str, Any],
    fields: Mapping[str, str],
    name_field: str,
) -> M:
    try:
        base = loader(name)  # invalid by itself: the model file's fault, reported at that file
    except ModelFileError as exc:
        unresolved = exc.path == name and not Path(name).is_file()  # found no such model
        if not (unresolved or (exc.path == name and exc.field == "kind")):
            raise  # a model file at fault: named with its own field
        # the mission names no such model, or one of the wrong kind: the mission's field
        raise MissionFieldError(name_field, _problem(exc, ""), exc.hint) from exc
    if not overrides:
        return base
    try:
        return loader(name, overrides)
    except ModelFileError as exc:
        culprit = next((k for k in overrides if _fails(loader, name, {k: overrides[k]})), None)
        if culprit is None:  # only a combination fails (e.g. lower/upper): blame them all
            field = fields[next(iter(overrides))] if len(overrides) == 1 else "machines"
            raise MissionFieldError(
                field, f"the overrides together make {base.name} invalid: {_problem(exc, '')}"
            ) from exc
        raise MissionFieldError(
            fields[culprit],
            f"{_problem(exc, culprit)} (override of {base.name})",
            exc.hint,
        ) from exc


def _fails(loader: Callable[..., Any], name: str, overrides: Mapping[str, Any]) -> bool:
    try:
        loader(name, overrides)
    except ModelFileError:
        return True
    return False


def _problem(exc: ModelFileError, key: str) -> str:
    """The problem of ``exc`` without the model file and, where it is the override's own
    path, without that path (the caller names the mission field instead)."""
    where = f"{exc.path}: {exc.field}" if exc.field else exc.path
    text = exc.message.removeprefix(f"{where}: ")
    if exc.field and exc.field == key:
        return text
    lines = text.split("; ")
    if key:
        mine = [ln for ln in lines if ln.startswith((f"{key}: ", f"{key}."))] or lines
        lines = [_strip_path(ln, key) for ln in mine]
    return "; ".join(lines)


def _strip_path(line: str, key: str) -> str:
    # "joints.spindle.motor.V_max_V: problem" for the override "joints.2.motor.V_max_V": the
    # model names list items, the override may index them; either way the same field
    head, sep, rest = line.partition(": ")
    if head == "(top level)":  # a check across fields of the model: the override is named
        return rest
    if not sep or " " in head:
        return line
    head = head.removesuffix(".value")
    h, k = head.split("."), key.split(".")
    # the field itself, or the item holding it (a check across its fields: lower < upper)
    within = len(h) <= len(k) and all(a == b or b.isdigit() for a, b in zip(h, k, strict=False))
    return rest if within else line
