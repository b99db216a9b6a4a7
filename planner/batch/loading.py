"""Reading a study file and checking every axis against what it overrides (the model, the
base mission, the site generator, the case function's parameters) before any case runs.

Above :mod:`~planner.batch.study` (the study's data) and :mod:`~planner.batch.missions` (the
case missions): checking a ``mission.*`` axis builds the case mission it would make.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from pydantic import ValidationError

from planner.batch.missions import TERRAIN_FIELDS, check_mission_override, model_slot
from planner.batch.study import (
    DEFAULT_CASE_FUNCTION,
    NAMESPACES,
    CaseParam,
    SiteGenerator,
    Study,
    StudyError,
    _axis_label,
    _axis_values,
    _case_param_value,
    _check_range,
    _check_unit_values,
    _from_unit,
    _plain,
    expand_wildcards_model,
    resolve_case_function,
)
from planner.errors import InputError, PlannerError
from planner.machines.loader import load_model, read_yaml
from planner.machines.units import UnitError
from planner.machines.validation import format_validation_error
from planner.mission.loading import read_mission_tree, validate_mission

__all__ = ["check_study", "load_study"]


def load_study(path: str | Path) -> tuple[Study, Path]:
    """Read, validate and check a study file: every axis path, range and unit.

    Returns:
        the study and its absolute path.

    Raises:
        StudyError: bad YAML, an unknown field, an axis with an unknown path, an empty range,
            a value in a unit of the wrong dimension, a case function that cannot be imported.
    """
    p = Path(path).resolve()
    try:
        data = read_yaml(p)
    except PlannerError as exc:
        raise StudyError(str(path), "", exc.message, exc.hint) from exc
    if not isinstance(data, dict):
        raise StudyError(str(path), "", "a study file must be a mapping at the top level")
    try:
        study = Study.model_validate(data)
    except ValidationError as exc:
        raise StudyError(str(path), "", format_validation_error(exc, data, Study)) from exc
    check_study(study, p)
    return study, p


def check_study(study: Study, study_path: Path) -> None:
    """Check every axis against what it overrides (see :func:`load_study`)."""
    file = str(study_path)
    try:
        func = resolve_case_function(study.case_function)
    except InputError as exc:
        raise StudyError(file, "case_function", exc.message, exc.hint) from exc
    case_params: Mapping[str, CaseParam] = getattr(func, "case_params", {})
    if study.mission is not None and not (study_path.parent / study.mission).is_file():
        raise StudyError(
            file, "mission", f"no such file {study.mission!r}", "the path is relative to the study"
        )
    if study.sampling.method == "grid" and study.axes:
        n = 1
        for i, axis in enumerate(study.axes):
            n *= len(_axis_values(axis, file, _axis_label(i, axis)))
        if n > 10_000_000:
            raise StudyError(file, "axes", f"the grid has {n} cases", "sample it (lhs/random)")
    columns: set[str] = set()
    for i, axis in enumerate(study.axes):
        label = _axis_label(i, axis)
        if axis.column in columns:
            raise StudyError(file, label, f"column {axis.column!r} used twice", "set name:")
        columns.add(axis.column)
        if axis.range is not None:
            _check_range(axis.range, file, label)
            probe = [_from_unit(axis.range, 0.0), _from_unit(axis.range, 1.0)]
            targets = [(str(axis.path), v) for v in probe]
        elif axis.values is not None:
            vals = _axis_values(axis, file, label)
            _check_unit_values(vals, file, label)
            targets = [(str(axis.path), v) for v in vals]
        else:
            assert axis.choices is not None
            if not axis.choices:
                raise StudyError(file, label, "choices is empty", "give at least one choice")
            targets = [(p, v) for c in axis.choices for p, v in c.set.items()]
            _check_unit_values([v for _, v in targets], file, label)
        for path, value in targets:
            _check_target(study, study_path, path, value, case_params, file, label)


def _check_target(
    study: Study,
    study_path: Path,
    path: str,
    value: object,
    case_params: Mapping[str, CaseParam],
    file: str,
    label: str,
) -> None:
    ns, _, rest = path.partition(".")
    if ns not in NAMESPACES or not rest:
        raise StudyError(
            file,
            label,
            f"path {path!r} does not start with a namespace",
            f"start it with one of {', '.join(n + '.' for n in NAMESPACES)}",
        )
    if ns == "models":
        key, _, model_path = rest.partition(".")
        if not model_path:
            raise StudyError(file, label, f"path {path!r} names no field of model {key!r}")
        try:
            source = _model_source(study, study_path, key)
        except PlannerError as exc:
            raise StudyError(file, label, exc.message, exc.hint) from exc
        try:
            load_model(source, expand_wildcards_model(source, {model_path: value}))
        except PlannerError as exc:
            raise StudyError(file, label, f"{path} = {_show(value)}: {exc}") from exc
    elif ns == "case":
        if rest not in case_params:
            raise StudyError(
                file,
                label,
                f"{study.case_function} takes no parameter {rest!r}",
                f"its case parameters are {sorted(case_params) or 'none'}",
            )
        try:
            _case_param_value(value, case_params[rest])
        except (UnitError, ValueError, KeyError) as exc:
            raise StudyError(file, label, f"{path} = {_show(value)}: {exc}") from exc
    elif ns == "terrain":
        if rest not in TERRAIN_FIELDS:
            raise StudyError(
                file,
                label,
                f"no terrain field {rest!r}",
                f"terrain fields are {sorted(TERRAIN_FIELDS)} (a plane replacing the terrain)",
            )
        if study.mission is None:
            raise StudyError(file, label, "terrain.* axes need a base `mission:` file")
        try:
            _case_param_value(value, CaseParam("angle", 0.0))
        except (UnitError, ValueError, KeyError) as exc:
            raise StudyError(file, label, f"{path} = {_show(value)}: {exc}") from exc
    elif ns == "site":
        if study.generate is None:
            raise StudyError(file, label, "site.* axes need a `generate:` section")
        if rest not in SiteGenerator.model_fields:
            raise StudyError(
                file,
                label,
                f"the site generator has no field {rest!r}",
                f"fields are {sorted(SiteGenerator.model_fields)}",
            )
        try:
            SiteGenerator.model_validate({**study.generate.model_dump(), rest: _plain(value)})
        except ValidationError as exc:
            raise StudyError(file, label, format_validation_error(exc)) from exc
    else:
        if study.mission is None:
            raise StudyError(file, label, "mission.* axes need a base `mission:` file")
        try:
            check_mission_override(study_path.parent / study.mission, rest, value)
        except PlannerError as exc:
            raise StudyError(file, label, f"{path} = {_show(value)}: {exc}") from exc


def _model_source(study: Study, study_path: Path, key: str) -> str:
    """The model file or bundled name behind ``models.<key>`` for checking an axis."""
    if key in study.models:
        candidate = study_path.parent / study.models[key]
        return str(candidate) if candidate.is_file() else study.models[key]
    if study.mission is not None and study.case_function == DEFAULT_CASE_FUNCTION:
        mission_path = study_path.parent / study.mission
        mission = validate_mission(read_mission_tree(mission_path), str(mission_path))
        return model_slot(mission, key, mission_path.parent)[1]
    return key


def _show(value: object) -> str:
    if isinstance(value, Mapping) and "value" in value:
        return f"{value['value']} {value.get('unit', '')}".strip()
    return repr(value)
