"""Changing values of a raw mission tree by dotted path: the one setter behind
``load_mission(path, overrides)``, ``planner plan --seed`` and the ``mission.*`` axes of batch
studies.

A path walks mapping keys and list items by ``id`` (or ``name``, or index):
``planning.seed``, ``points.A1.depth_m``, ``points.A1.soil.torque_Nm`` (a soil preset name is
expanded to its torque and thrust on the way). A value may carry a unit, ``{value: 12, unit:
cm}``, for a field whose name ends in a unit suffix (``_m``, ``_s``, ``_deg``, ``_N``, ``_Nm``,
``_kg``, ``_m_per_s``, ``_m_per_rev``); it is converted to that field's unit.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping

from planner.errors import InputError
from planner.machines.paths import PathError, expand_wildcards, resolve_parent
from planner.machines.units import UNITS, UnitError, to_si
from planner.mission.schema import SOIL_PRESETS

__all__ = ["MissionError", "RawTree", "apply_mission_overrides", "set_mission_value"]

RawTree = dict[str, object]
"""A mission as read from YAML (mappings, lists and plain values), before validation."""

# field-name suffix -> (dimension, unit the field is in); longest suffixes first
_SUFFIX_UNITS = (
    ("_m_per_rev", "lead", "m/rev"),
    ("_m_per_s", "speed", "m/s"),
    ("_Nm", "torque", "N*m"),
    ("_kg", "mass", "kg"),
    ("_deg", "angle", "deg"),
    ("_N", "force", "N"),
    ("_m", "length", "m"),
    ("_s", "time", "s"),
)


class MissionError(InputError):
    """A mission file (or a value set in it) that cannot be used.

    Attributes:
        file: the mission file.
        field: dotted path of the failing field ("" for the whole file).
    """

    def __init__(self, file: str, field: str, message: str, hint: str = "") -> None:
        self.file = file
        self.field = field
        where = f"{file}: {field}" if field else file
        super().__init__(f"{where}: {message}", hint)


def _expand_soil(node: dict[str, object], key: str) -> None:
    # A soil preset name stands for its torque and thrust; a path may set either.
    value = node[key]
    if key == "soil" and isinstance(value, str) and value in SOIL_PRESETS:
        torque, thrust = SOIL_PRESETS[value]
        node[key] = {"torque_Nm": torque, "thrust_N": thrust}


def _convert(field: str, value: object, origin: str, path: str) -> object:
    if not (isinstance(value, Mapping) and "value" in value and "unit" in value):
        return copy.deepcopy(value)
    for suffix, dim, unit in _SUFFIX_UNITS:
        if field.endswith(suffix):
            try:
                si = to_si(float(value["value"]), str(value["unit"]), dim)
            except (UnitError, TypeError, ValueError) as exc:
                raise MissionError(origin, path, str(exc)) from exc
            return si / UNITS[unit][1]
    raise MissionError(
        origin, path, f"field {field!r} takes a plain number", "give the value without a unit"
    )


def set_mission_value(
    data: RawTree, path: str, value: object, origin: str, *, create: bool = False
) -> None:
    """Set the value at dotted ``path`` of ``data`` in place.

    Args:
        data: the raw mission tree.
        path: dotted path (list items by ``id``, ``name`` or index).
        value: the new value (a ``{value, unit}`` mapping is converted, see the module doc).
        origin: the mission file, for messages.
        create: make missing mapping keys (a file that leaves a field to its default); the
            schema then says whether the field exists. Otherwise a missing key is an error
            that lists the keys there.

    Raises:
        MissionError: the path leads nowhere, or a unit that does not fit the field.
    """
    try:
        node, key = resolve_parent(
            data, path, create=create, item_keys=("id", "name"), on_enter=_expand_soil
        )
    except PathError as exc:
        raise MissionError(origin, path, exc.message, exc.hint) from exc
    if isinstance(node, list):
        node[int(key)] = copy.deepcopy(value)
    else:
        node[str(key)] = _convert(str(key), value, origin, path)


def apply_mission_overrides(
    data: RawTree, overrides: Mapping[str, object], origin: str, *, create: bool = False
) -> RawTree:
    """A copy of ``data`` with every ``path: value`` of ``overrides`` set (see
    :func:`set_mission_value`); a ``*`` in a path stands for every key or list item there
    (``points.*.depth_m``: every point's depth).

    Raises:
        MissionError: as :func:`set_mission_value`, or a ``*`` that matches nothing.
    """
    out = copy.deepcopy(data)
    try:
        concrete = expand_wildcards(_by_id(out), overrides, origin)
    except InputError as exc:
        raise MissionError(origin, "", exc.message) from exc
    for path, value in concrete.items():
        set_mission_value(out, str(path), value, origin, create=create)
    return out


def _by_id(data: object) -> object:
    # The tree with list items named by their id, as expand_wildcards names items by "name".
    if isinstance(data, dict):
        return {k: _by_id(v) for k, v in data.items()}
    if isinstance(data, list):
        out: list[object] = []
        for x in data:
            if isinstance(x, dict) and ("id" in x or "name" in x):
                item = {k: _by_id(v) for k, v in x.items()}
                item["name"] = x.get("id", x.get("name"))
                out.append(item)
            else:
                out.append(_by_id(x))
        return out
    return data
