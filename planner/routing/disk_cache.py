"""The cache folder of the routing stage's kept results (distance fields, edge memos, terrains)
and its file helpers: a module of its own, light (the standard library and numpy), so that
what reads a site without planning (``planner check``) loads no planner library."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = ["clearance_cache_dir", "evict", "write_npz_atomic"]


def write_npz_atomic(path: Path, **arrays: NDArray[np.generic]) -> None:
    """Write ``arrays`` to the ``.npz`` file ``path`` (its folder made if missing), written
    beside and renamed, so a reader never sees half a file.

    Raises:
        OSError: the folder cannot be made or written.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".npz")
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)  # type: ignore[arg-type]
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def clearance_cache_dir() -> Path | None:
    """Where :meth:`ClearanceMap.cached` keeps distance fields: ``$PLANNER_CACHE_DIR`` (empty or
    ``off``: no cache), else ``$XDG_CACHE_HOME/planner``, else ``~/.cache/planner``; the fields
    go in its ``clearance/`` folder, one ``.npz`` per site and setting (~16 bytes a cell)."""
    env = os.environ.get("PLANNER_CACHE_DIR")
    if env is not None:
        return None if env.strip().lower() in ("", "off") else Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "planner"


def evict(folder: Path, keep: int) -> None:
    """Remove all but the ``keep`` most recently used ``.npz`` files of ``folder`` (only files
    this cache wrote: named by a 64-digit content address)."""
    files = [p for p in folder.glob("*.npz") if len(p.stem) == 64 and not p.name.startswith(".")]
    files.sort(key=lambda p: p.stat().st_mtime, reverse=True)
    for p in files[keep:]:
        p.unlink(missing_ok=True)
