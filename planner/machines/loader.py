"""Loading machine descriptions: bundled names, user files, and overrides.

A user changes any value without editing the bundled files, in one of two ways:

- an override mapping, ``{"joints.shoulder.motor.Ra_ohm": 1.6}`` (dotted path; list items by
  ``name`` or index; a plain number is taken as SI, a mapping may give ``value``, ``unit`` and
  ``source``);
- a file of their own that starts from a bundled model::

      extends: trailer_arm          # a bundled name or a path relative to this file
      name: my_trailer_arm
      overrides:
        joints.shoulder.link.mass_kg: {value: 70, source: "weighed 2026-03-02"}
"""

from __future__ import annotations

import copy
import os
from collections.abc import Mapping
from pathlib import Path

from pydantic import ValidationError

from planner.data import data_dir
from planner.data import models_dir as bundled_models_dir
from planner.errors import ModelFileError
from planner.machines.paths import PathError, resolve_parent
from planner.machines.schema import ArmModel, VehicleModel
from planner.machines.validation import format_validation_error
from planner.yamlio import load_yaml

__all__ = [
    "apply_overrides",
    "bundled_models",
    "format_validation_error",
    "load_arm",
    "load_model",
    "load_vehicle",
    "models_dir",
    "read_yaml",
    "repo_root",
]

MachineModel = ArmModel | VehicleModel


def repo_root() -> Path:
    """The folder that holds the bundled ``models/``, ``missions/`` and ``config/``: the
    package data (:func:`planner.data.data_dir`), so that it is there in an installed package
    too (in the repository, its entries link to the folders at the top). Kept for existing
    callers; new code uses :mod:`planner.data`."""
    return data_dir()


def models_dir() -> Path:
    """Folder of the bundled machine descriptions (``$PLANNER_MODELS_DIR`` overrides it)."""
    env = os.environ.get("PLANNER_MODELS_DIR")
    return Path(env) if env else bundled_models_dir()


def bundled_models() -> list[str]:
    """Names of the bundled machine descriptions."""
    return sorted(p.stem for p in models_dir().glob("*.yaml"))


def read_yaml(path: Path) -> object:
    """Read a YAML file strictly (:func:`planner.yamlio.load_yaml`: UTF-8 with or without a
    BOM, no duplicate keys, YAML 1.2 numbers); errors name the file, line and column.

    Raises:
        ModelFileError: the file is missing, not UTF-8 text or not valid YAML.
    """
    return load_yaml(Path(path))


def _resolve(name_or_path: str | Path, relative_to: Path | None = None) -> Path:
    text = str(name_or_path)
    candidate = Path(text)
    if relative_to is not None and not candidate.is_absolute():
        rel = relative_to / candidate
        if rel.is_file():
            return rel
    if candidate.is_file():
        return candidate
    bundled = models_dir() / f"{text}.yaml"
    if bundled.is_file():
        return bundled
    raise ModelFileError(
        text,
        "",
        "no such model file or bundled model",
        f"bundled models are: {', '.join(bundled_models())}; or give a path to a .yaml file",
    )


def _wrap_override(value: object) -> object:
    if isinstance(value, bool):
        return value
    if isinstance(value, int | float):
        return {"value": float(value), "source": "user override"}
    if isinstance(value, list) and all(isinstance(x, int | float) for x in value):
        return {"value": [float(x) for x in value], "source": "user override"}
    if isinstance(value, Mapping) and "value" in value:
        out = dict(value)
        out.setdefault("source", "user override")
        return out
    return copy.deepcopy(value)


def apply_overrides(
    data: dict[str, object], overrides: Mapping[str, object], origin: str
) -> dict[str, object]:
    """Return a copy of the raw model ``data`` with ``overrides`` applied.

    Raises:
        ModelFileError: an override path that does not exist (naming the keys that do).
    """
    out = {str(k): _tree_copy(v) for k, v in data.items()}
    for path, value in overrides.items():
        try:
            node, key = resolve_parent(out, str(path), item_keys=("name",))
        except PathError as exc:
            raise ModelFileError(origin, str(path), exc.message, exc.hint) from exc
        if isinstance(node, list):
            node[int(key)] = _wrap_override(value)
        else:
            node[str(key)] = _merge_quantity(node[str(key)], value)
    return out


def _tree_copy(obj: object) -> object:
    # Not copy.deepcopy: YAML anchors/aliases (``motor: *E0644``) load as one shared object, and
    # deepcopy keeps the sharing, so an override of one joint's motor would change them all.
    if isinstance(obj, dict):
        return {k: _tree_copy(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_tree_copy(v) for v in obj]
    return copy.deepcopy(obj)


def _merge_quantity(old: object, value: object) -> object:
    new = _wrap_override(value)
    # An override of a number keeps nothing of the old provenance but says it was overridden.
    if isinstance(old, dict) and "value" in old and isinstance(new, dict) and "value" in new:
        src = new.get("source", "user override")
        if src == "user override" and "source" in old:
            new["source"] = f"user override (was {old.get('value')}: {old['source']})"
    return new


def _raw(
    name_or_path: str | Path, relative_to: Path | None, depth: int
) -> tuple[dict[str, object], str]:
    if depth > 8:
        raise ModelFileError(str(name_or_path), "extends", "too many levels of 'extends'")
    path = _resolve(name_or_path, relative_to)
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise ModelFileError(str(path), "", "a model file must be a mapping at the top level")
    if "extends" in data:
        base, _ = _raw(data["extends"], path.parent, depth + 1)
        extra = data.get("overrides") or {}
        if not isinstance(extra, dict):
            raise ModelFileError(str(path), "overrides", "must be a mapping of dotted paths")
        merged = apply_overrides(base, extra, str(path))
        for key, value in data.items():
            if key not in ("extends", "overrides"):
                merged[key] = value
        return merged, str(path)
    return data, str(path)


def load_model(
    name_or_path: str | Path, overrides: Mapping[str, object] | None = None
) -> MachineModel:
    """Load a machine description by bundled name (``trailer_arm``, ``auger_arm``,
    ``guide_vehicle``) or path, apply ``overrides``, validate it.

    Raises:
        ModelFileError: the file is missing, malformed or invalid, naming the field.
    """
    data, origin = _raw(name_or_path, None, 0)
    if overrides:
        data = apply_overrides(data, overrides, origin)
    kind = data.get("kind")
    cls: type[ArmModel] | type[VehicleModel]
    if kind == "arm":
        cls = ArmModel
    elif kind == "vehicle":
        cls = VehicleModel
    else:
        raise ModelFileError(origin, "kind", f"unknown kind {kind!r}", "use 'arm' or 'vehicle'")
    try:
        return cls.model_validate(data)
    except ValidationError as exc:
        raise ModelFileError(origin, "", format_validation_error(exc, data)) from exc


def load_arm(name_or_path: str | Path, overrides: Mapping[str, object] | None = None) -> ArmModel:
    """Load an arm description (see :func:`load_model`)."""
    model = load_model(name_or_path, overrides)
    if not isinstance(model, ArmModel):
        raise ModelFileError(
            str(name_or_path), "kind", f"is a {model.kind} model, an arm was expected"
        )
    return model


def load_vehicle(
    name_or_path: str | Path, overrides: Mapping[str, object] | None = None
) -> VehicleModel:
    """Load a vehicle description (see :func:`load_model`)."""
    model = load_model(name_or_path, overrides)
    if not isinstance(model, VehicleModel):
        raise ModelFileError(
            str(name_or_path), "kind", f"is an {model.kind} model, a vehicle was expected"
        )
    return model
