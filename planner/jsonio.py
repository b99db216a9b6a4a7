"""JSON output: NaN and infinities become null, files are replaced atomically.

The library's writers (``plan.json``, study summaries) and the CLI's ``--json`` share this one
serialiser, so every file the tool writes parses in every JSON reader.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from pydantic import JsonValue

__all__ = ["json_clean", "write_json"]


def json_clean(obj: object) -> JsonValue:
    """``obj`` as plain JSON values: mappings with string keys, lists, finite floats (NaN and
    infinities become None), numpy scalars and arrays as Python numbers and lists.

    Raises:
        TypeError: a value JSON cannot hold (an object of another type).
    """
    if obj is None or isinstance(obj, bool | int | str):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): json_clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_clean(v) for v in obj]
    if isinstance(obj, np.ndarray | np.generic):
        return json_clean(obj.tolist())
    raise TypeError(f"{type(obj).__name__} is not a JSON value")


def write_json(obj: object, path: Path | None) -> str:
    """Serialise ``obj`` (see :func:`json_clean`); write it to ``path`` if given, atomically
    (written beside it, then renamed)."""
    text = json.dumps(json_clean(obj), indent=2, sort_keys=False)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(text + "\n", encoding="utf-8")
        tmp.replace(path)
    return text
