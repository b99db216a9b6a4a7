"""Reading a mission file: YAML, overrides, paths relative to the file, validation.

Every problem is a :class:`~planner.mission.overrides.MissionError` naming the file, the field
and what is allowed there (one line per problem, through the formatter machine files use too).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from pydantic import ValidationError

from planner.errors import InputError
from planner.gis import PointsFileError, points_from_spec
from planner.machines import read_yaml
from planner.machines.validation import validation_problems
from planner.mission.overrides import MissionError, RawTree, apply_mission_overrides
from planner.mission.schema import Mission

__all__ = ["MissionError", "load_mission", "read_mission_tree", "validate_mission"]


def read_mission_tree(path: Path) -> RawTree:
    """The raw mission tree of a YAML file (not validated), with ``points: {file: ...}`` read
    into the inline list (:func:`planner.gis.points_from_spec`, the file relative to the
    mission's folder), so file points are validated exactly as typed-in ones.

    Raises:
        MissionError: a missing file, a YAML syntax error (line and column), not a mapping; a
            points file that cannot be used (naming that file and the feature).
    """
    try:
        data = read_yaml(path)
    except InputError as exc:
        raise MissionError(str(path), "", exc.message.split(": ", 1)[-1], exc.hint) from exc
    if not isinstance(data, dict):
        raise MissionError(str(path), "", "a mission file must be a mapping at the top level")
    tree: RawTree = {str(k): v for k, v in data.items()}
    _read_points_file(tree, path)
    return tree


def _read_points_file(tree: RawTree, path: Path) -> None:
    spec = tree.get("points")
    if not isinstance(spec, dict):
        return
    try:
        tree["points"] = points_from_spec(
            {str(k): v for k, v in spec.items()}, path.parent, where="points"
        )
    except PointsFileError as exc:
        # "MISSION: points: FILE: FEATURE: problem" (the spec itself: "MISSION: points: problem")
        text = exc.message.removeprefix("points: ")
        raise MissionError(str(path), "points", text, exc.hint) from exc


def _absolute_paths(data: RawTree, folder: Path) -> None:
    # site files always, machine files only where a file of that name exists beside the
    # mission (otherwise the name is a bundled model's)
    site = data.get("site")
    if isinstance(site, dict):
        for k in ("map", "terrain"):
            v = site.get(k)
            if isinstance(v, str) and not Path(v).is_absolute():
                site[k] = str((folder / v).resolve())
            elif (  # {file, vertical_unit}
                isinstance(v, dict)
                and isinstance(v.get("file"), str)
                and not Path(v["file"]).is_absolute()
            ):
                site[k] = {**v, "file": str((folder / v["file"]).resolve())}
    machines = data.get("machines")
    if isinstance(machines, dict):
        for k in ("vehicle", "arm"):
            v = machines.get(k)
            if isinstance(v, str) and (folder / v).is_file():
                machines[k] = str((folder / v).resolve())


def validate_mission(data: RawTree, origin: str) -> Mission:
    """Validate a raw mission tree (paths in it already absolute).

    Raises:
        MissionError: unknown or missing fields (with their path and the allowed keys), invalid
            values; ``field`` is the first failing field.
    """
    try:
        return Mission.model_validate(data)
    except ValidationError as exc:
        problems = validation_problems(exc, Mission, data)
        field = problems[0].path if problems else ""
        text = "; ".join(f"{p.path}: {p.message}" for p in problems)
        # the path once: "FILE: base.lon_deg: problem", not "FILE: base.lon_deg: base.lon_deg: ..."
        raise MissionError(origin, field, text.removeprefix(f"{field}: ")) from exc


def load_mission(path: str | Path, overrides: Mapping[str, object] | None = None) -> Mission:
    """Read and validate a mission file.

    Relative paths in it (``site.map``, ``site.terrain``, ``points.file``, machine files) are
    resolved against the file's folder; ``points: {file: ...}`` is read into the inline list
    before overrides and validation. ``overrides`` maps dotted paths to values
    (``{"planning.seed": 3, "points.P1.depth_m": 0.12}``; list items by ``id`` or index; see
    :mod:`planner.mission.overrides`).

    Raises:
        MissionError: missing file, YAML syntax error (line and column), unknown or missing
            fields (with their path and the allowed keys/values), invalid values.
    """
    p = Path(path)
    data = apply_mission_overrides(read_mission_tree(p), overrides or {}, str(p), create=True)
    _absolute_paths(data, p.parent)
    return validate_mission(data, str(p))
