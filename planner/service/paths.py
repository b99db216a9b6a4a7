"""Paths in submitted documents, confined to the server's ``--data-root``.

A path is refused (:class:`PathRefused`, HTTP 400) before anything is read when it has a ``..``
component, is absolute outside the data root, or leads outside it through a symlink (the
resolved path must lie inside the resolved data root). Only regular files are read (never a
FIFO or a device), opened without following a final symlink, up to :data:`MAX_FILE_BYTES`.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path, PurePosixPath

from planner.errors import InputError

__all__ = ["MAX_FILE_BYTES", "PathRefused", "confine", "read_confined"]

MAX_FILE_BYTES = 256 << 20
"""Largest referenced file read (a site's DEM is the big one), bytes."""


class PathRefused(InputError):
    """A path in a request that the server will not read.

    Attributes:
        field: where the path was given (e.g. ``site.map``).
        path: the path as given.
    """

    def __init__(self, field: str, path: str, why: str) -> None:
        self.field = field
        self.path = path
        super().__init__(
            f"{field}: path {path!r} refused: {why}",
            "give a path relative to the server's --data-root, inside it, or inline the content",
        )


def confine(text: str, data_root: Path | None, field: str) -> Path:
    """The resolved path of ``text`` inside ``data_root`` (relative paths are relative to it).

    Nothing is opened; only the path's components are looked up to resolve symlinks.

    Raises:
        PathRefused: no data root, an empty path, a ``..`` component, a NUL byte, or a resolved
            path outside the data root (absolute, or through a symlink); or no such file.
    """
    if data_root is None:
        raise PathRefused(field, text, "this server has no --data-root, so it reads no files")
    if not text or "\x00" in text:
        raise PathRefused(field, text, "empty or malformed path")
    parts = PurePosixPath(text.replace("\\", "/")).parts
    if ".." in parts:
        raise PathRefused(field, text, "'..' is not allowed")
    root = data_root.resolve()
    candidate = Path(text) if Path(text).is_absolute() else root / text
    try:
        resolved = candidate.resolve(strict=True)
    except FileNotFoundError:
        # say nothing about what exists outside the root
        lexical = Path(os.path.normpath(candidate))
        if not lexical.is_relative_to(root):
            raise PathRefused(field, text, "it is outside the data root") from None
        raise PathRefused(field, text, "no such file in the data root") from None
    except (OSError, RuntimeError) as exc:  # a symlink loop, a permission problem
        raise PathRefused(field, text, f"cannot be resolved ({type(exc).__name__})") from None
    if not resolved.is_relative_to(root):
        raise PathRefused(field, text, "it is outside the data root (absolute, or a symlink out)")
    return resolved


def read_confined(text: str, data_root: Path | None, field: str) -> tuple[Path, bytes]:
    """``(resolved path, content)`` of a regular file inside the data root (:func:`confine`).

    Raises:
        PathRefused: as :func:`confine`; not a regular file; larger than MAX_FILE_BYTES.
    """
    path = confine(text, data_root, field)
    st = os.stat(path)
    if not stat.S_ISREG(st.st_mode):
        raise PathRefused(field, text, "not a regular file")
    if st.st_size > MAX_FILE_BYTES:
        raise PathRefused(field, text, f"larger than {MAX_FILE_BYTES >> 20} MiB")
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    try:
        # the file opened is the one checked (not swapped for another since)
        st2 = os.fstat(fd)
        if (st2.st_dev, st2.st_ino) != (st.st_dev, st.st_ino) or not stat.S_ISREG(st2.st_mode):
            raise PathRefused(field, text, "the file changed while it was being opened")
        with os.fdopen(fd, "rb", closefd=True) as fh:
            fd = -1
            data = fh.read(MAX_FILE_BYTES + 1)
    finally:
        if fd >= 0:
            os.close(fd)
    if len(data) > MAX_FILE_BYTES:
        raise PathRefused(field, text, f"larger than {MAX_FILE_BYTES >> 20} MiB")
    return path, data
