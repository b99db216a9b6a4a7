"""Pydantic validation errors as one line per problem: ``dotted.path: message``.

Machine descriptions, mission files and batch studies all report a failed validation the same
way: the path of the failing field (list items by name where the raw data gives them one), what
is wrong, and for an unknown or missing field the keys allowed there or the field's description.
A union that failed in every branch reports the branch that went deepest (the mapping the user
meant: ``soil.torque_Nm: must be a finite number``), not also "should be 'dry_normal' or
'rocky'" beside it; what is left of the branches at one field is one problem ("should be A, or
B").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from pydantic import BaseModel, ValidationError
from pydantic_core import ErrorDetails

__all__ = ["Problem", "format_validation_error", "validation_problems"]


@dataclass(frozen=True)
class Problem:
    """One failed field: its dotted ``path`` ("(top level)" for the whole document) and
    ``message``."""

    path: str
    message: str


def _union_tag(part: object) -> bool:
    # pydantic names the branch of a union in the location ("ExplicitSoil", "literal['dry']")
    return isinstance(part, str) and ("[" in part or part[:1].isupper())


def _clean_loc(loc: Sequence[int | str], model: type[BaseModel] | None) -> tuple[int | str, ...]:
    # Without the model, a field name cannot be told from a union tag: keep every part.
    if model is None:
        return tuple(loc)
    out: list[int | str] = []
    for part in loc:
        if _union_tag(part):
            here = _model_at(model, out)
            if here is None or str(part) not in here.model_fields:
                continue
        out.append(part)
    return tuple(out)


def _model_at(root: type[BaseModel] | None, loc: Sequence[int | str]) -> type[BaseModel] | None:
    model: object = root
    for part in loc:
        if isinstance(part, int):
            continue
        if not (isinstance(model, type) and issubclass(model, BaseModel)):
            return None
        info = model.model_fields.get(str(part))
        if info is None:
            return None
        model = _inner_model(info.annotation)
    return model if isinstance(model, type) and issubclass(model, BaseModel) else None


def _inner_model(annotation: object) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()) or ():
        inner = _inner_model(arg)
        if inner is not None:
            return inner
    return None


def _labels(loc: Sequence[int | str], data: object) -> list[str]:
    # list indices become the item's name (or id) where the raw data gives one
    out: list[str] = []
    node = data
    for p in loc:
        label = str(p)
        if isinstance(node, list) and isinstance(p, int) and p < len(node):
            item = node[p]
            if isinstance(item, dict) and isinstance(item.get("name"), str):
                label = item["name"]
            node = item
        elif isinstance(node, dict):
            node = node.get(p)
        else:
            node = None
        out.append(label)
    return out


def _shadowed(raw: tuple[int | str, ...], others: list[tuple[int | str, ...]]) -> bool:
    # a branch error of a union that another branch's error goes deeper than
    key = tuple(p for p in raw if not _union_tag(p))
    for o in others:
        okey = tuple(p for p in o if not _union_tag(p))
        deeper = len(okey) > len(key) and okey[: len(key)] == key
        if deeper and any(_union_tag(p) for p in (*raw, *o)):
            return True
    return False


def _message(err: ErrorDetails, loc: tuple[int | str, ...], model: type[BaseModel] | None) -> str:
    kind = err["type"]
    if kind == "finite_number":
        return f"must be a finite number, got {err.get('input')!r}"
    if model is not None and kind == "extra_forbidden":
        parent = _model_at(model, loc[:-1])
        allowed = sorted(parent.model_fields) if parent is not None else []
        return f"unknown field; allowed here: {', '.join(allowed)}"
    if model is not None and kind == "missing":
        parent = _model_at(model, loc[:-1])
        info = parent.model_fields.get(str(loc[-1])) if parent is not None and loc else None
        desc = f" ({info.description})" if info is not None and info.description else ""
        return f"required field missing{desc}"
    if model is not None and kind in ("model_type", "dict_type"):
        here = _model_at(model, loc)
        if here is not None:  # not "a valid dictionary or instance of ExplicitSoil"
            return f"should be a mapping of {', '.join(here.model_fields)}"
    return str(err["msg"]).removeprefix("Value error, ")


def validation_problems(
    exc: ValidationError, model: type[BaseModel] | None = None, data: object = None
) -> list[Problem]:
    """The problems of ``exc``, in order, duplicates dropped, one per field path.

    Args:
        exc: the error of ``model.model_validate(data)``.
        model: the validated model: unknown fields then list the allowed keys, missing ones
            their description, a non-mapping the fields expected.
        data: the raw data: list items in paths then show their ``name``.
    """
    errors = exc.errors()
    raws = [tuple(err["loc"]) for err in errors]
    merged: dict[str, list[str]] = {}
    for raw, err in zip(raws, errors, strict=True):
        if _shadowed(raw, raws):
            continue
        loc = _clean_loc(raw, model)
        path = ".".join(_labels(loc, data)) or "(top level)"
        msgs = merged.setdefault(path, [])
        msg = _message(err, loc, model)
        if msg not in msgs:
            msgs.append(msg)
    return [Problem(path, ", or ".join(msgs)) for path, msgs in merged.items()]


def format_validation_error(
    exc: ValidationError, data: object = None, model: type[BaseModel] | None = None
) -> str:
    """One line per problem, ``dotted.path: message``, joined by "; " (see
    :func:`validation_problems`)."""
    return "; ".join(f"{p.path}: {p.message}" for p in validation_problems(exc, model, data))
