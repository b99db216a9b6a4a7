"""Study files: a base mission (or a seeded site generator), axes that override model, mission,
site or case values, and how to sample them; expansion into cases with stable ``case_id`` s.

A study file (YAML)::

    name: spindle_gear_vs_soil
    mission: ../auger_mission.yaml          # relative to the study file; or `generate:` a site
    case_function: planner.batch.cases:mission_case   # the default
    sampling: {method: grid}                # or {method: lhs, n: 200, seed: 1} / random
    axes:
      - path: models.auger_arm.joints.spindle.transmission.ratio
        values: [30, 50, 80]
      - path: mission.points.*.soil.torque_Nm     # `*` = every item of the list
        name: soil_torque_Nm
        range: {low: 1.0, high: 6.0, unit: "N*m", steps: 6}
      - name: spindle_motor                 # a bundle of overrides chosen together
        choices:
          - {label: E-0642, set: {models.auger_arm.joints.spindle.motor.Km_Nm_per_A: 0.0836}}

Axis paths start with a namespace: ``models.<model>.<dotted path in the model file>`` (same
paths as :func:`planner.machines.apply_overrides`), ``mission.<dotted path in the mission
file>``, ``site.<generator field>`` (with ``generate:``) or ``case.<parameter>`` (a parameter
the case function declares). A value is a number (SI), ``{value, unit}`` (any unit of
:mod:`planner.machines.units`), a string or a boolean. Parameter columns hold SI numbers.

A case's ``case_id`` is the first 16 hex digits of the SHA-256 of the canonical JSON (sorted
keys, SI floats) of its ``{path: value}`` mapping: independent of the axis order, of the case's
place in the study and of the process that computes it.
"""

from __future__ import annotations

import hashlib
import importlib
import itertools
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Protocol, runtime_checkable

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from planner.data import missions_dir
from planner.errors import InputError
from planner.machines.loader import load_model
from planner.machines.paths import expand_wildcards
from planner.machines.units import DIMENSIONS, UNITS, to_si

__all__ = [
    "NAMESPACES",
    "Axis",
    "Case",
    "CaseParam",
    "Choice",
    "RangeSpec",
    "RatedResult",
    "Sampling",
    "SiteGenerator",
    "Study",
    "StudyError",
    "canonical_json",
    "case_id_for",
    "expand_cases",
    "resolve_case_function",
    "study_hash",
    "study_json_schema",
    "write_study_schema",
]

NAMESPACES = ("models", "mission", "site", "terrain", "case")
DEFAULT_CASE_FUNCTION = "planner.batch.cases:mission_case"


class StudyError(InputError):
    """A study file that cannot be used.

    Attributes:
        file: the study file.
        axis: the failing axis (``axes[i] (name)``), or the field, "" for the whole file.
    """

    def __init__(self, file: str, axis: str, message: str, hint: str = "") -> None:
        self.file = file
        self.axis = axis
        where = f"{file}: {axis}" if axis else file
        super().__init__(f"{where}: {message}", hint)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


Scalar = float | int | str | bool


class UnitValue(_Strict):
    """A number with its unit, e.g. ``{value: 5.1, unit: "N*m"}``; converted to SI."""

    value: float
    unit: str = Field(description="a unit of planner.machines.units, e.g. 'N*m', 'oz-in', 'deg'")


AxisValue = UnitValue | Scalar


class RangeSpec(_Strict):
    """A continuous range: a grid of ``steps`` points (grid sampling) or sampled (random/lhs)."""

    low: float = Field(description="lower end, in `unit` (SI if no unit)")
    high: float = Field(description="upper end, in `unit`; must be above low")
    unit: str | None = Field(default=None, description="unit of low/high; SI if absent")
    steps: int | None = Field(
        default=None, ge=2, description="grid sampling: number of evenly spaced points (≥ 2)"
    )
    log: bool = Field(default=False, description="space the points/samples evenly in log(value)")


class Choice(_Strict):
    """One option of a choice axis: a label and the overrides it sets together."""

    label: str = Field(min_length=1, description="the value of the axis' column for this choice")
    set: dict[str, object] = Field(
        min_length=1, description="full axis paths (models./mission./site./case.) to values"
    )


class Axis(_Strict):
    """One swept parameter: exactly one of ``values``, ``range`` or ``choices``."""

    path: str | None = Field(
        default=None,
        description="what it overrides: models.<model>.<path>, mission.<path> (`*` = every "
        "list item), site.<field> or case.<parameter>; not used by a choice axis",
    )
    name: str | None = Field(
        default=None, description="column name in results.parquet; the path if absent"
    )
    values: list[AxisValue] | None = Field(
        default=None, description="explicit values: numbers (SI), {value, unit}, strings, booleans"
    )
    range: RangeSpec | None = None
    choices: list[Choice] | None = None

    @model_validator(mode="after")
    def _check(self) -> Axis:
        given = [k for k in ("values", "range", "choices") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(
                f"give exactly one of values, range or choices (got {given or 'none'})"
            )
        if self.choices is None and not self.path:
            raise ValueError("a values/range axis needs a path")
        if self.choices is not None and not self.name:
            raise ValueError("a choice axis needs a name (its column)")
        return self

    @property
    def column(self) -> str:
        """The axis' column name in the results."""
        return self.name or str(self.path)


class Sampling(_Strict):
    """How cases are drawn: the full grid, or ``n`` seeded random / Latin-hypercube samples."""

    method: Literal["grid", "random", "lhs"] = "grid"
    n: int | None = Field(default=None, ge=1, description="random/lhs: number of samples")
    seed: int | None = Field(default=None, ge=0, description="random/lhs: the generator's seed")

    @model_validator(mode="after")
    def _check(self) -> Sampling:
        if self.method == "grid" and (self.n is not None or self.seed is not None):
            raise ValueError("grid sampling takes neither n nor seed")
        if self.method != "grid" and (self.n is None or self.seed is None):
            raise ValueError(f"{self.method} sampling needs n and seed")
        return self


class SiteGenerator(_Strict):
    """A random rectangular-ish site with obstacles and sampling points, drawn from ``seed``.

    The generated GeoJSON and points replace the base mission's site and points; every field
    can be an axis (``site.seed``, ``site.n_points`` ...).
    """

    seed: int = Field(default=0, ge=0)
    n_points: int = Field(default=6, ge=1, le=200, description="number of sampling points")
    width_m: float = Field(default=80.0, gt=10.0, description="site extent east-west, m")
    depth_m: float = Field(default=60.0, gt=10.0, description="site extent north-south, m")
    n_obstacles: int = Field(default=3, ge=0, le=50)
    obstacle_size_m: float = Field(default=6.0, gt=0.0, description="mean obstacle side, m")
    clearance_m: float = Field(
        default=4.0, ge=0.0, description="points and base keep this far from obstacles, m"
    )
    lon_deg: float = Field(default=-93.65, ge=-180, le=180, description="site centre longitude")
    lat_deg: float = Field(default=42.03, ge=-90, le=90, description="site centre latitude")
    soil: str = Field(default="dry_normal", description="soil of every generated point")
    depth_sample_m: float = Field(
        default=0.1, gt=0.0, le=0.14, description="sample depth of every point, m"
    )


class Summary(_Strict):
    """What summary.html plots: the two axes (column names) of the feasibility map."""

    x: str | None = Field(default=None, description="column on the x axis; first axis if absent")
    y: str | None = Field(default=None, description="column on the y axis; second axis if absent")


class Study(_Strict):
    """A batch feasibility study (see the module docstring)."""

    name: str = Field(min_length=1)
    description: str = ""
    mission: str | None = Field(
        default=None,
        description="base mission file, relative to the study file (with `generate`, the "
        "template whose site and points are replaced)",
    )
    generate: SiteGenerator | None = Field(
        default=None, description="generate a random site and points per case"
    )
    models: dict[str, str] = Field(
        default_factory=dict,
        description="models.<key> → model file or bundled name; a key absent here is a bundled "
        "model name",
    )
    case_function: str = Field(
        default=DEFAULT_CASE_FUNCTION,
        pattern=r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$",
        description="module:function called per case (default: plan the mission)",
    )
    sampling: Sampling = Sampling()
    axes: list[Axis] = Field(default_factory=list)
    summary: Summary = Summary()


# --------------------------------------------------------------------------- cases


@dataclass(frozen=True)
class CaseParam:
    """A parameter a case function accepts in the ``case.`` namespace.

    Attributes:
        dimension: its dimension (a key of ``planner.machines.units.DIMENSIONS``), or "text".
        default: its SI value when no axis sets it.
        doc: what it is.
    """

    dimension: str
    default: float | str
    doc: str = ""


@dataclass(frozen=True)
class Case:
    """One case of a study: what to override, where its results go.

    Attributes:
        case_id: stable id (see the module docstring).
        index: its place in the study's case order.
        params: column name → value (SI float, string or bool) for the results table.
        overrides: full axis path → override value (SI number, string, bool, or
            ``{value, unit}`` as the study wrote it; ``*`` wildcards unexpanded).
        mission_path: the base mission file (absolute), or None.
        models: models.<key> → model file or bundled name.
        site: the site generator's fields for this case, or None without ``generate``.
    """

    case_id: str
    index: int
    params: dict[str, object]
    overrides: dict[str, object]
    mission_path: str | None = None
    models: dict[str, str] = field(default_factory=dict)
    site: dict[str, object] | None = None

    def model_overrides(self, key: str) -> dict[str, object]:
        """Overrides of ``models.<key>.*`` as :func:`planner.machines.apply_overrides` takes."""
        prefix = f"models.{key}."
        return {k[len(prefix) :]: v for k, v in self.overrides.items() if k.startswith(prefix)}

    def model_keys(self) -> list[str]:
        """The model keys this case overrides."""
        return sorted({k.split(".")[1] for k in self.overrides if k.startswith("models.")})

    def mission_overrides(self) -> dict[str, object]:
        """Overrides of ``mission.*`` (dotted paths in the mission file)."""
        return {k[8:]: v for k, v in self.overrides.items() if k.startswith("mission.")}

    def model_source(self, key: str) -> str:
        """The model file or bundled name behind ``models.<key>``."""
        return self.models.get(key, key)

    def param(self, name: str, spec: CaseParam) -> float | str:
        """The SI value of ``case.<name>`` (its default if no axis sets it)."""
        raw = self.overrides.get(f"case.{name}", spec.default)
        return _case_param_value(raw, spec)


def _case_param_value(raw: object, spec: CaseParam) -> float | str:
    if spec.dimension == "text":
        if not isinstance(raw, str):
            raise ValueError(f"expected a text value, got {raw!r}")
        return raw
    if isinstance(raw, Mapping):
        return to_si(float(raw["value"]), str(raw["unit"]), spec.dimension)
    if isinstance(raw, bool) or not isinstance(raw, int | float):
        raise ValueError(f"expected a number ({DIMENSIONS[spec.dimension]}), got {raw!r}")
    return float(raw)


def _norm(value: object) -> object:
    """Canonical form for hashing: numbers as floats, {value, unit} as SI floats."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int | float):
        return float(value)
    if isinstance(value, Mapping):
        if set(value) == {"value", "unit"} and isinstance(value["unit"], str):
            unit = value["unit"]
            return float(value["value"]) * UNITS[unit][1] if unit in UNITS else dict(value)
        return {str(k): _norm(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_norm(v) for v in value]
    return str(value)


def canonical_json(obj: object) -> str:
    """Canonical JSON: sorted keys, no spaces, numbers as floats (``repr``: exact, stable)."""
    return json.dumps(_norm(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)


def case_id_for(parameters: Mapping[str, object]) -> str:
    """The stable id of a case from its ``{path: value}`` mapping (16 hex digits)."""
    return hashlib.sha256(canonical_json(dict(parameters)).encode()).hexdigest()[:16]


# --------------------------------------------------------------------------- loading


def _axis_label(i: int, axis: Axis) -> str:
    return f"axes[{i}] ({axis.column})"


def _axis_values(axis: Axis, file: str, label: str) -> list[object]:
    """Grid values of an axis (as override values; ranges as {value, unit} or SI floats)."""
    if axis.values is not None:
        if not axis.values:
            raise StudyError(file, label, "values is empty", "give at least one value")
        return [v.model_dump() if isinstance(v, UnitValue) else v for v in axis.values]
    if axis.choices is not None:
        if not axis.choices:
            raise StudyError(file, label, "choices is empty", "give at least one choice")
        return [c.label for c in axis.choices]
    r = axis.range
    assert r is not None  # checked by Axis._check
    if r.steps is None:
        raise StudyError(
            file, label, "grid sampling needs range.steps", "add steps: N (≥ 2) to the range"
        )
    return [_from_unit(r, u) for u in np.linspace(0.0, 1.0, r.steps)]


def _from_unit(r: RangeSpec, u: float) -> object:
    """The point at fraction ``u`` ∈ [0, 1] of a range, as an override value."""
    if r.log:
        x = math.exp(math.log(r.low) + u * (math.log(r.high) - math.log(r.low)))
    else:
        x = r.low + u * (r.high - r.low)
    x = float(r.high) if u >= 1.0 else float(x)
    return {"value": x, "unit": r.unit} if r.unit is not None else x


def _check_range(r: RangeSpec, file: str, label: str) -> None:
    if not (math.isfinite(r.low) and math.isfinite(r.high)):
        raise StudyError(file, label, "range ends must be finite numbers")
    if not r.low < r.high:
        raise StudyError(
            file,
            label,
            f"range is empty (low {r.low} ≥ high {r.high})",
            "make low < high, or use values: [x] for a single value",
        )
    if r.log and r.low <= 0.0:
        raise StudyError(file, label, "a log range needs low > 0")
    if r.unit is not None and r.unit not in UNITS:
        raise StudyError(file, label, f"unknown unit {r.unit!r}", "see planner.machines.units")


def _check_unit_values(values: list[object], file: str, label: str) -> None:
    for v in values:
        if isinstance(v, Mapping) and v.get("unit") not in UNITS:
            raise StudyError(
                file, label, f"unknown unit {v.get('unit')!r}", "see planner.machines.units"
            )


@runtime_checkable
class CaseResult(Protocol):
    """What a case function returns (``MissionPlan`` and
    :class:`~planner.batch.cases.CaseOutcome` are ones); a mapping with these keys does too."""

    @property
    def feasible(self) -> bool | None: ...
    @property
    def total_duration_s(self) -> float: ...
    @property
    def binding_constraint(self) -> str | None: ...


@runtime_checkable
class RatedResult(Protocol):
    """A case result that also gives its samples per hour (``MissionPlan`` does; the
    ``samples_per_hour`` column of the results table, NaN for results that do not)."""

    @property
    def samples_per_hour(self) -> float: ...


CaseFunction = Callable[[Case], CaseResult | Mapping[str, object]]
"""A case function: ``module:function`` of a study's ``case_function``."""


def resolve_case_function(spec: str) -> CaseFunction:
    """Import ``module:function``.

    Raises:
        InputError: the module or function does not exist, or the module cannot be imported
            (a module of this package that fails to import is a bug, and raises as such).
    """
    module_name, _, func_name = spec.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        missing = isinstance(exc, ModuleNotFoundError) and exc.name == module_name
        if module_name.split(".")[0] == "planner" and not missing:
            raise
        raise InputError(
            f"case_function {spec!r}: cannot import {module_name!r}: {exc}",
            "give module:function of an importable module (installed or on PYTHONPATH)",
        ) from exc
    func = getattr(module, func_name, None)
    if not callable(func):
        raise InputError(f"case_function {spec!r}: {module_name} has no function {func_name!r}")
    case_function: CaseFunction = func
    return case_function


def _plain(value: object) -> object:
    """A ``{value, unit}`` as its SI number (a value in an unknown unit as given)."""
    if isinstance(value, Mapping) and "value" in value:
        unit = value.get("unit")
        return float(value["value"]) * UNITS[unit][1] if unit in UNITS else value["value"]
    return value


def expand_wildcards_model(source: str, overrides: Mapping[str, object]) -> dict[str, object]:
    """:func:`expand_wildcards` against a machine model (validated, so list items have names)."""
    if not any("*" in str(k).split(".") for k in overrides):
        return dict(overrides)
    return expand_wildcards(load_model(source).model_dump(), overrides, source)


# --------------------------------------------------------------------------- expansion


def _sample_units(study: Study) -> np.ndarray:
    """(n, n_axes) points in [0, 1) for random/lhs sampling, from the study's seed."""
    s = study.sampling
    assert s.n is not None and s.seed is not None  # checked by Sampling._check
    d = len(study.axes)
    if s.method == "lhs":
        from scipy.stats import qmc

        return np.asarray(qmc.LatinHypercube(d=d, seed=np.random.default_rng(s.seed)).random(s.n))
    return np.random.default_rng(s.seed).random((s.n, d))


def _sampled_value(axis: Axis, u: float) -> object:
    if axis.range is not None:
        return _from_unit(axis.range, u)
    options: list[object]
    if axis.values is not None:
        options = [v.model_dump() if isinstance(v, UnitValue) else v for v in axis.values]
    else:
        assert axis.choices is not None
        options = [c.label for c in axis.choices]
    return options[min(int(u * len(options)), len(options) - 1)]


def _column_value(value: object) -> float | str | bool:
    """The results-table value: SI float for numbers, the string/bool itself otherwise."""
    if isinstance(value, bool | str):
        return value
    if isinstance(value, Mapping):
        return float(value["value"]) * UNITS[str(value["unit"])][1]
    if isinstance(value, int | float):
        return float(value)
    raise StudyError("", "", f"axis value {value!r} is not a number, text or {{value, unit}}")


def expand_cases(study: Study, study_path: Path) -> list[Case]:
    """Every case of the study, in study order, duplicates (same parameters) dropped.

    Grid: the product of the axes' values, the first axis varying slowest. Random/LHS:
    ``sampling.n`` points drawn from ``sampling.seed`` (range axes continuous, the others
    uniform over their values or choices).
    """
    axes = study.axes
    file = str(study_path)
    if not axes:
        rows: list[list[object]] = [[]]
    elif study.sampling.method == "grid":
        rows = [
            list(r)
            for r in itertools.product(
                *[_axis_values(a, file, _axis_label(i, a)) for i, a in enumerate(axes)]
            )
        ]
    else:
        units = _sample_units(study)
        rows = [[_sampled_value(a, float(u[j])) for j, a in enumerate(axes)] for u in units]
    mission_path = str(study_path.parent / study.mission) if study.mission else None
    models = {
        k: (str(study_path.parent / v) if (study_path.parent / v).is_file() else v)
        for k, v in study.models.items()
    }
    cases: list[Case] = []
    seen: set[str] = set()
    for row in rows:
        overrides: dict[str, object] = {}
        params: dict[str, object] = {}
        for axis, value in zip(axes, row, strict=True):
            params[axis.column] = _column_value(value)
            if axis.choices is not None:
                choice = next(c for c in axis.choices if c.label == value)
                overrides.update(choice.set)
            else:
                overrides[str(axis.path)] = value
        ident = {**overrides, **{f"choice:{a.column}": p for a, p in _choices(axes, params)}}
        cid = case_id_for(ident)
        if cid in seen:
            continue
        seen.add(cid)
        site = None
        if study.generate is not None:
            site = study.generate.model_dump()
            for k, v in overrides.items():
                if k.startswith("site."):
                    site[k[5:]] = _plain(v)
        cases.append(
            Case(
                case_id=cid,
                index=len(cases),
                params=params,
                overrides=overrides,
                mission_path=mission_path,
                models=models,
                site=site,
            )
        )
    return cases


def _choices(axes: list[Axis], params: dict[str, object]) -> list[tuple[Axis, object]]:
    return [(a, params[a.column]) for a in axes if a.choices is not None]


def study_hash(study: Study, study_path: Path) -> str:
    """SHA-256 of the study's canonical content and of the base mission file's bytes."""
    h = hashlib.sha256(canonical_json(study.model_dump(mode="json")).encode())
    if study.mission is not None:
        mission = study_path.parent / study.mission
        if mission.is_file():
            h.update(mission.read_bytes())
    return h.hexdigest()


def study_json_schema() -> dict[str, object]:
    """The JSON Schema of study files (published as ``missions/studies/study.schema.json``)."""
    schema = Study.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "planner batch study"
    return schema


def write_study_schema(path: Path | None = None) -> Path:
    """Write :func:`study_json_schema` to ``path`` (default: the published one in
    ``missions/studies/study.schema.json``)."""
    target = path or missions_dir() / "studies" / "study.schema.json"
    target.write_text(json.dumps(study_json_schema(), indent=2) + "\n", encoding="utf-8")
    return target
