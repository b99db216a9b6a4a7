"""Planned arm moves kept on disk by content address, for the next plan that needs them.

A distinct arm move costs 0.01–0.1 s to plan and verify (toppra, the forward simulation), and a
plan of the bundled mission plans 27 of them again on every run, although a move depends only
on its own inputs (:meth:`~planner.mission.moves.MoveCache.key`: the arm model, the method and
settings, the canonical start and goal, the payload and the soil load) and on the code. So
``planner plan`` keeps each move it planned in the cache folder
(:func:`~planner.routing.ompl_planner.clearance_cache_dir`, folder ``moves/``) and the next
plan that needs the same move, of this mission or another one, loads it instead of planning it.
What is kept is the planned move itself (or the planner error it raised), so a plan is the same
with or without the kept moves.

A file's name hashes the move's key with a fingerprint of the code (the source of every module
of the ``planner`` package, so any edit of the planner is never served a stale move) and the
versions of the libraries that plan and simulate a move. A file that cannot be read, or names
another key, is ignored; one that cannot be written is only not kept.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import pickle
import shutil
import tempfile
from dataclasses import replace
from importlib import metadata
from pathlib import Path

import numpy as np

from planner.mission.moves import KeptEntry
from planner.routing.disk_cache import clearance_cache_dir

__all__ = [
    "KEPT_CSV_KEEP",
    "KEPT_MOVES_KEEP",
    "KEPT_MOVES_VERSION",
    "KeptCsvs",
    "KeptMoves",
    "code_fingerprint",
]

KEPT_MOVES_VERSION = "kept-moves-1"
"""Part of every file name: raise it when a kept move's format changes."""

KEPT_MOVES_KEEP = 512
"""Moves kept; writing one more removes the least recently used (assumed: ~0.5 MB a verified
auger move at 1 kHz, so ~250 MB at most, about twenty missions' worth of distinct moves)."""

_LIBRARIES = ("numpy", "scipy", "numba", "toppra", "casadi", "ruckig", "pin", "pydantic")
"""The libraries a move is planned and verified with (their versions enter the fingerprint)."""


@functools.cache
def code_fingerprint() -> str:
    """SHA-256 of the source of every module of the ``planner`` package (sorted by path) and of
    the versions of :data:`_LIBRARIES` (~10 ms, once per process)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256(KEPT_MOVES_VERSION.encode() + b"\0")
    for name in _LIBRARIES:
        try:
            version = metadata.version(name)
        except metadata.PackageNotFoundError:
            version = "-"
        h.update(f"{name}={version}\0".encode())
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


class KeptMoves:
    """The planned moves kept in ``folder`` (one file per move and code fingerprint).

    Args:
        folder: where the moves are kept (made when the first one is written).
    """

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.loaded = 0
        self.saved = 0

    @classmethod
    def default(cls) -> KeptMoves | None:
        """The kept moves of the user's cache folder (``$PLANNER_CACHE_DIR``, ``off`` for
        none: then None)."""
        root = clearance_cache_dir()
        return None if root is None else cls(root / "moves")

    def path(self, key: str) -> Path:
        """The file of the move ``key`` (its name: 64 hex digits)."""
        name = hashlib.sha256(f"{code_fingerprint()}\0{key}".encode()).hexdigest()
        return self.folder / f"{name}.pkl"

    def load(self, key: str) -> KeptEntry | None:
        """The kept move ``key`` (its planning times set to 0: this plan spent none), or None."""
        path = self.path(key)
        try:
            with path.open("rb") as fh:
                kept = pickle.load(fh)
            os.utime(path)  # recently used
        except FileNotFoundError:
            return None
        except Exception:  # a broken, truncated or foreign file: not kept
            return None
        if not (isinstance(kept, tuple) and len(kept) == 2 and kept[0] == key):
            return None
        entry = kept[1]
        if not isinstance(entry, KeptEntry):
            return None
        self.loaded += 1
        return replace(entry, plan_time_s=0.0, cpu_time_s=0.0)

    def save(self, key: str, entry: KeptEntry) -> bool:
        """Keep ``entry`` as the move ``key`` (written beside and renamed, so a reader never
        sees half a file); returns whether it was written."""
        path = self.path(key)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".pkl")
            try:
                with os.fdopen(fd, "wb") as fh:
                    pickle.dump((key, entry), fh, protocol=pickle.HIGHEST_PROTOCOL)
                os.replace(tmp, path)
            finally:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(tmp)
        except (OSError, pickle.PicklingError):
            return False  # a read-only or full cache: planning goes on without it
        self.saved += 1
        return True

    def evict(self, keep: int = KEPT_MOVES_KEEP) -> None:
        """Remove all but the ``keep`` most recently used moves (only files this cache wrote:
        named by a 64-digit content address)."""
        _evict(self.folder, ".pkl", keep)


KEPT_CSV_KEEP = 512
"""Move CSVs kept (assumed: as many as the moves, :data:`KEPT_MOVES_KEEP`; ~0.4 MB each)."""


class KeptCsvs:
    """The 1 kHz CSV text of arm moves (:meth:`~planner.trajectory.result.MoveResult.write_csv`)
    kept in ``folder`` by content address: the hash of the arrays the CSV is formatted from
    (time, q, qd, qdd, voltage) and of the module that formats them. Formatting the bundled
    mission's 27 CSVs (11 MB) takes ~0.5 s, copying kept ones ~20 ms; the files are the same.

    Args:
        folder: where the CSVs are kept (made when the first one is written).
    """

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)

    @classmethod
    def default(cls) -> KeptCsvs | None:
        """The kept CSVs of the user's cache folder (None when the cache is off)."""
        root = clearance_cache_dir()
        return None if root is None else cls(root / "csv")

    def path(self, arrays: tuple[np.ndarray, ...]) -> Path:
        """The file of the CSV of ``arrays`` (its name: 64 hex digits)."""
        h = hashlib.sha256(KEPT_MOVES_VERSION.encode() + b"\0" + _csv_source_cached())
        for a in arrays:
            arr = np.ascontiguousarray(a, dtype=np.float64)
            h.update(f"{arr.shape}".encode())
            h.update(arr.data)
        return self.folder / f"{h.hexdigest()}.csv"

    def copy_to(self, src: Path, dest: Path) -> bool:
        """Copy the kept CSV ``src`` (:meth:`path`) to ``dest``; whether there was one."""
        try:
            shutil.copyfile(src, dest)
            os.utime(src)  # recently used
        except OSError:
            with contextlib.suppress(OSError):
                dest.unlink(missing_ok=True)
            return False
        return True

    def keep(self, path: Path, written: Path) -> bool:
        """Keep the CSV ``written`` as ``path`` (:meth:`path` of its arrays); whether it was
        kept."""
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".csv")
            os.close(fd)
            try:
                shutil.copyfile(written, tmp)
                os.replace(tmp, path)
            finally:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(tmp)
        except OSError:
            return False
        return True

    def evict(self, keep: int = KEPT_CSV_KEEP) -> None:
        """Remove all but the ``keep`` most recently used CSVs (only files this cache wrote)."""
        _evict(self.folder, ".csv", keep)


@functools.cache
def _csv_source_cached() -> bytes:
    """The source of the module that formats a move's CSV (part of every CSV's address)."""
    from planner.trajectory import result

    return Path(result.__file__).read_bytes()


def _evict(folder: Path, suffix: str, keep: int) -> None:
    """Remove all but the ``keep`` most recently used ``*suffix`` files of ``folder`` named by a
    64-digit content address."""
    with contextlib.suppress(OSError):
        files = [
            p for p in folder.glob(f"*{suffix}") if len(p.stem) == 64 and not p.name.startswith(".")
        ]
        if len(files) <= keep:
            return
        files.sort(key=lambda p: p.stat().st_mtime, reverse=True)
        for p in files[keep:]:
            p.unlink(missing_ok=True)
