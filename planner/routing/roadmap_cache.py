"""The edge memo of a site roadmap, kept on disk by content address.

A roadmap prices and checks its edges only when a leg's search reaches them
(:mod:`planner.routing.roadmap`): about 25 µs an edge, 0.3–0.6 s of a bundled mission's routing
per process. What was priced is the same for every later plan on the same site with the same
vehicle and settings, so it is kept beside the site's distance field
(:func:`~planner.routing.ompl_planner.clearance_cache_dir`, folder ``roadmap/``) and loaded into
the next roadmap of that site before its workers fork. What the memo knows changes only the
work of a search, never its result (:func:`~planner.routing.roadmap_kernels.search`), so a plan is
the same with a cold, warm or partial memo.

The key (:func:`memo_key`) hashes everything an edge's cost and validity are computed from: the
distance field's own content address (site geometry, hazards, cell budget, its code), the slope
grids, the packed planner settings, the lattice, the library versions and the source of the
modules that compute an edge. A file is the sparse list of known slots; one that cannot be read
or does not fit the roadmap is ignored, one that cannot be written is only not kept.
"""

from __future__ import annotations

import hashlib
import os
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from planner.routing.disk_cache import clearance_cache_dir, write_npz_atomic
from planner.routing.disk_cache import evict as _evict

if TYPE_CHECKING:
    from planner.routing.ompl_planner import OmplCarPlanner
    from planner.routing.roadmap import Roadmap

__all__ = [
    "ROADMAP_CACHE_KEEP",
    "ROADMAP_CACHE_VERSION",
    "load_memo",
    "memo_key",
    "memo_path",
    "save_memo",
]

ROADMAP_CACHE_VERSION = "roadmap-memo-1"
"""Part of every key: raise it whenever an edge would be priced or checked differently from the
same inputs in a way the hashed sources do not show."""

ROADMAP_CACHE_KEEP = 16
"""Edge memos kept; writing one more removes the least recently used (assumed: as many as the
distance fields, :data:`~planner.routing.ompl_planner.CLEARANCE_CACHE_KEEP`; a memo is ~17
bytes a known edge, ~0.5 MB after the bundled mission)."""

_SOURCES = ("kernels.py", "roadmap_kernels.py", "roadmap.py", "ompl_planner.py", __file__)
"""The modules that compute an edge's cost and validity, and pack their settings."""


def memo_key(planner: OmplCarPlanner, lattice: tuple[np.ndarray, ...], head: bytes) -> str:
    """The content address of the edge memo of a roadmap of ``planner`` with the lattice arrays
    ``lattice`` (nodes, grid, offsets, allowed steps, bounds, segment codes) and ``head`` (the
    grid's origin and step, packed); "" when the distance field has no content address (built
    without the cache), so no memo is kept."""
    clearance_key = planner.clearance.content_key
    if not clearance_key:
        return ""
    import numba

    h = hashlib.sha256()
    for part in (ROADMAP_CACHE_VERSION, np.__version__, numba.__version__, clearance_key):
        h.update(part.encode() + b"\0")
    here = Path(__file__).parent
    for name in _SOURCES:
        h.update((here / name).read_bytes() + b"\0")
    h.update(repr(planner.towing).encode() + head)
    # the packed settings and every grid the kernels read, but the distance field and the
    # hazard grid, which its content address names (hashing them: 40 ms on the bundled site)
    named = (planner.clearance.clear_m, planner.clearance.hazard_s_per_m)
    grids = (
        planner._cp,
        planner.terrain.dzdx,
        planner.terrain.dzdy,
        *planner._valid_args,
        *lattice,
    )
    for a in grids:
        if any(a is b for b in named):
            h.update(b"named\0")
            continue
        arr = np.ascontiguousarray(a)
        h.update(f"{arr.dtype.str}{arr.shape}".encode())
        h.update(arr.data)
    return h.hexdigest()


def memo_path(roadmap: Roadmap, cache_dir: Path | None = None) -> Path | None:
    """Where the memo of ``roadmap`` is kept (None: no key, or the cache is off)."""
    root = clearance_cache_dir() if cache_dir is None else cache_dir
    if root is None or not roadmap.memo_key:
        return None
    return root / "roadmap" / f"{roadmap.memo_key}.npz"


def load_memo(roadmap: Roadmap, cache_dir: Path | None = None) -> int:
    """Fill the unknown slots of ``roadmap``'s memo from its file; returns the slots known
    afterwards (0 when there is no file or it does not fit)."""
    path = memo_path(roadmap, cache_dir)
    if path is None:
        return 0
    slots = roadmap.memo_cost_s.shape[0]
    try:
        with np.load(path, allow_pickle=False) as f:
            idx = np.asarray(f["slot"], np.int64)
            cost = np.asarray(f["cost_s"], np.float64)
            valid = np.asarray(f["valid"], np.int8)
        os.utime(path)  # recently used
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
        return 0
    if not (
        idx.ndim == 1
        and idx.shape == cost.shape == valid.shape
        and (idx.size == 0 or (int(idx.min()) >= 0 and int(idx.max()) < slots))
        and bool(np.all((valid >= 0) & (valid <= 2)))
    ):
        return 0
    priced = ~np.isnan(cost)
    roadmap.memo_cost_s[idx[priced]] = cost[priced]
    checked = valid != 0
    roadmap.memo_valid[idx[checked]] = valid[checked]
    known = _known(roadmap).size
    roadmap.memo_loaded[0] = known
    return known


def save_memo(roadmap: Roadmap, cache_dir: Path | None = None) -> bool:
    """Keep ``roadmap``'s memo in its file when it knows more than it loaded; returns whether
    it wrote. Written beside and renamed, so a reader never sees half a file."""
    path = memo_path(roadmap, cache_dir)
    if path is None:
        return False
    known = _known(roadmap)
    if known.size <= int(roadmap.memo_loaded[0]):
        return False
    try:
        write_npz_atomic(
            path,
            slot=known.astype(np.int64),
            cost_s=roadmap.memo_cost_s[known],
            valid=roadmap.memo_valid[known],
        )
        _evict(path.parent, ROADMAP_CACHE_KEEP)
    except OSError:
        return False  # a read-only or full cache: planning goes on without it
    roadmap.memo_loaded[0] = known.size
    return True


def _known(roadmap: Roadmap) -> np.ndarray:
    return np.flatnonzero(~np.isnan(roadmap.memo_cost_s) | (roadmap.memo_valid != 0))
