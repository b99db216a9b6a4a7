"""Error messages about a mission file: one line, naming the file and each field once.

- :func:`describe_validation_error` turns pydantic's errors into ``path: problem`` items
  (``points.2.depth_m``: the dotted form overrides accept), the noise of union branches
  dropped (a ``soil: {torque_Nm: .inf}`` is not also "should be 'dry_normal' or 'rocky'"),
  and the allowed keys of an unknown field or the description of a missing one.
- :func:`naming_mission_file` makes every input error raised while a mission is used name the
  mission file, unless it already names the file at fault (a site map, a model file).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from planner.errors import DatasetError, InputError, ModelFileError
from planner.mission.inputs import MissionFieldError

__all__ = ["describe_validation_error", "naming_mission_file"]


def _inner_model(annotation: Any) -> Any:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()) or ():
        inner = _inner_model(arg)
        if inner is not None:
            return inner
    return None


def _model_at(root: type[BaseModel], loc: Sequence[Any]) -> type[BaseModel] | None:
    model: Any = root
    for part in loc:
        if isinstance(part, int):
            continue
        if not (isinstance(model, type) and issubclass(model, BaseModel)):
            return None
        f = model.model_fields.get(str(part))
        if f is None:
            return None
        model = _inner_model(f.annotation)
    return model if isinstance(model, type) and issubclass(model, BaseModel) else None


def _is_branch_name(part: Any) -> bool:
    # pydantic's union-branch labels in a loc: "ExplicitSoil", "literal['dry_normal','rocky']"
    return isinstance(part, str) and ("[" in part or part[:1].isupper())


def _label(loc: Sequence[Any]) -> str:
    # dotted, list items by index (points.0.soil): the form overrides and --set accept
    return ".".join(str(p) for p in loc) or "(top level)"


def describe_validation_error(
    exc: ValidationError, root: type[BaseModel], data: Any = None
) -> tuple[str, list[tuple[str, str]]]:
    """(first failing field path, ``[(path, problem), ...]``) of a validation error of
    ``root`` (``data``, the raw input, is accepted for callers that have it; unused)."""
    errs = []
    for err in exc.errors():
        loc = tuple(p for p in err["loc"] if not _is_branch_name(p))
        errs.append((loc, err))
    # a union that failed in every branch: keep the branch errors that went deepest (the
    # mapping the user meant), not "should be 'dry_normal' or 'rocky'" beside them
    locs = [loc for loc, _ in errs]
    kept = [
        (loc, err)
        for loc, err in errs
        if not any(len(o) > len(loc) and o[: len(loc)] == loc for o in locs)
    ]
    items: dict[tuple[str, str], None] = {}
    first = ""
    for loc, err in kept:
        path = _label(loc)
        msg = str(err["msg"]).removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            parent = _model_at(root, loc[:-1])
            allowed = sorted(parent.model_fields) if parent is not None else []
            msg = f"unknown field; allowed here: {', '.join(allowed)}"
        elif err["type"] == "missing":
            parent = _model_at(root, loc[:-1])
            f = parent.model_fields.get(str(loc[-1])) if parent is not None and loc else None
            desc = f" ({f.description})" if f is not None and f.description else ""
            msg = f"required field missing{desc}"
        elif err["type"] == "finite_number":
            msg = f"must be a finite number, got {err.get('input')!r}"
        elif err["type"] in ("model_type", "dict_type"):
            model = _model_at(root, loc)
            if model is not None:  # "a valid dictionary or instance of ExplicitSoil"
                msg = f"should be a mapping of {', '.join(model.model_fields)}"
        first = first or path
        items[(path, msg)] = None
    # the branches of one union at one field: one item, "should be A, or B"
    merged: dict[str, list[str]] = {}
    for path, msg in items:
        merged.setdefault(path, []).append(msg)
    return first, [(path, ", or ".join(msgs)) for path, msgs in merged.items()]


def validation_text(items: list[tuple[str, str]]) -> str:
    """``path: problem; path: problem`` of :func:`describe_validation_error` items."""
    return "; ".join(f"{p}: {m}" for p, m in items)


@contextmanager
def naming_mission_file(file: str | Path) -> Iterator[None]:
    """Re-raise input errors that do not name a file as errors of the mission ``file``.

    Errors that already name their file (a model file, a site map, the mission itself) pass
    unchanged; a :class:`MissionFieldError` becomes ``FILE: field: problem``.
    """
    from planner.mission import MissionError
    from planner.routing.site import SiteError
    from planner.routing.terrain import TerrainError

    name = str(file)
    try:
        yield
    except MissionError:
        raise
    except MissionFieldError as exc:
        raise MissionError(name, exc.field, exc.problem, exc.hint) from exc
    except (SiteError, TerrainError) as exc:
        if Path(exc.file).exists():
            raise  # the map or raster itself is at fault: named with its problem
        field = "site.map" if isinstance(exc, SiteError) else "site.terrain"
        raise MissionError(name, field, exc.message, exc.hint) from exc
    except (ModelFileError, DatasetError):
        raise  # these name the file at fault
    except InputError as exc:
        if name in exc.message:
            raise
        raise MissionError(name, "", exc.message, exc.hint) from exc
