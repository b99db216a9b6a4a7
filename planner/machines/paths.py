"""Dotted paths into raw YAML trees (``joints.shoulder.motor.Ra_ohm``, ``points.A1.soil``).

Model overrides, mission overrides and batch-study axes all address a value the same way: keys
of mappings, and list items by their ``name`` or ``id`` (or by index). One walker serves them,
so that they agree on what a path means and on how a wrong one is reported.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

from planner.errors import InputError

__all__ = ["PathError", "expand_wildcards", "list_index", "resolve_parent"]


class PathError(Exception):
    """A dotted path that does not lead anywhere.

    Attributes:
        where: the part of the path that failed (``joints.elbow``).
        message: what is wrong there.
        hint: what exists there instead.
    """

    def __init__(self, where: str, message: str, hint: str) -> None:
        self.where = where
        self.message = message
        self.hint = hint
        super().__init__(f"{message} ({hint})" if hint else message)


def list_index(
    items: list[object], key: str, item_keys: Sequence[str] = ("name", "id")
) -> int | None:
    """Index of the item whose ``name``/``id`` is ``key`` (or of index ``key``), else None."""
    for k, item in enumerate(items):
        if isinstance(item, dict) and any(item.get(f) == key for f in item_keys):
            return k
    if key.isdigit() and int(key) < len(items):
        return int(key)
    return None


def resolve_parent(
    data: object,
    path: str,
    *,
    create: bool = False,
    item_keys: Sequence[str] = ("name", "id"),
    on_enter: Callable[[dict[str, object], str], None] | None = None,
) -> tuple[dict[str, object] | list[object], str | int]:
    """Walk ``path`` in ``data`` and return ``(container, key)`` of its last part.

    Args:
        data: the raw tree (mappings and lists), changed in place only by ``create``/``on_enter``.
        path: dotted path.
        create: make missing mapping keys on the way (the schema validates the result later);
            otherwise a missing key is a :class:`PathError` listing the keys that exist.
        item_keys: fields that name a list item.
        on_enter: called as ``on_enter(mapping, key)`` before descending into ``mapping[key]``
            (to expand shorthand values such as a soil preset into a mapping).

    Raises:
        PathError: the path leaves the tree (unknown key or item, or through a plain value).
    """
    parts = str(path).split(".")
    node: object = data
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        here = ".".join(parts[: i + 1])
        if isinstance(node, list):
            idx = list_index(node, part, item_keys)
            if idx is None:
                names = [
                    next((str(x[f]) for f in item_keys if f in x), str(k))
                    if isinstance(x, dict)
                    else str(k)
                    for k, x in enumerate(node)
                ]
                raise PathError(here, f"no item {part!r} at {here}", f"items are {names}")
            if last:
                return node, idx
            node = node[idx]
        elif isinstance(node, dict):
            if part not in node:
                if not create:
                    raise PathError(
                        here, f"unknown key {part!r} at {here}", f"keys there are {sorted(node)}"
                    )
                if not last:
                    node[part] = {}
            if last:
                return node, part
            if on_enter is not None:
                on_enter(node, part)
            node = node[part]
        else:
            raise PathError(here, f"{here} is a value, not a mapping", "")
    raise PathError(str(path), "empty path", "give a dotted path such as joints.shoulder.link")


def expand_wildcards(
    data: object, overrides: Mapping[str, object], origin: str
) -> dict[str, object]:
    """Replace ``*`` in dotted paths by every key (mapping) or item name/index (list) of ``data``.

    ``{"points.*.depth_m": 0.1}`` over a tree whose ``points`` are named A1 and A2 becomes
    ``{"points.A1.depth_m": 0.1, "points.A2.depth_m": 0.1}``; a path without ``*`` is kept.

    Raises:
        InputError: a ``*`` at a plain value or at an empty list or mapping.
    """
    out: dict[str, object] = {}
    for path, value in overrides.items():
        for concrete in _expand(data, str(path).split("."), [], origin, str(path)):
            out[concrete] = value
    return out


def _expand(node: object, parts: list[str], done: list[str], origin: str, path: str) -> list[str]:
    if not parts:
        return [".".join(done)]
    head, tail = parts[0], parts[1:]
    if head != "*":
        child: object = None
        if isinstance(node, dict):
            child = node.get(head)
        elif isinstance(node, list):
            child = next((x for x in node if isinstance(x, dict) and x.get("name") == head), None)
            if child is None and head.isdigit() and int(head) < len(node):
                child = node[int(head)]
        if child is None or "*" not in tail:
            return [".".join([*done, head, *tail])]
        return _expand(child, tail, [*done, head], origin, path)
    keys: list[str]
    children: list[object]
    if isinstance(node, dict):
        keys = [str(k) for k in node]
        children = list(node.values())
    elif isinstance(node, list):
        keys = [
            str(x["name"]) if isinstance(x, dict) and "name" in x else str(k)
            for k, x in enumerate(node)
        ]
        children = list(node)
    else:
        raise InputError(f"{origin}: {path}: '*' at {'.'.join(done)}, which is not a list or map")
    if not keys:
        raise InputError(f"{origin}: {path}: '*' at {'.'.join(done)} matches nothing (empty)")
    out: list[str] = []
    for k, child in zip(keys, children, strict=True):
        out.extend(_expand(child, tail, [*done, k], origin, path))
    return out
