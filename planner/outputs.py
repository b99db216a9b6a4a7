"""Output folders the tool owns: it never deletes or overwrites a file it did not write.

A folder the tool writes (``planner plan --out DIR`` and the like) holds a marker file,
:data:`MARKER` (``.planner-output.json``), that lists every file and folder the tool wrote
there. Rules:

- ``DIR`` does not exist, or is empty: written.
- ``DIR`` holds a marker (an earlier output of the same kind): the files the marker lists are
  replaced or removed; any other file in it (a note the user added) is kept.
- ``DIR`` is not empty and holds no marker (the mission's own folder, ``.``, a folder of
  something else): refused with exit 2, unless ``force``; with ``force`` the output is added
  beside what is there, and still no existing file is removed.
- ``DIR`` is an existing file: refused.
- A file the output would write that exists and is not the tool's (not in the marker): refused,
  ``force`` or not (naming the file).

Publication is atomic per file, and whole when ``DIR`` is new: everything is written to a
sibling temporary folder ``.DIR.tmp-<pid>-<ns>`` (locked with ``flock`` while its run lives),
then renamed into place (``DIR`` new) or moved in file by file. The marker is written first
with the old and the new files, and again at the end with the new ones, so a run killed
while moving files leaves a folder whose every file of the tool is still listed, and the next
run can remove what it no longer writes. Temporary folders of killed runs (their lock free) are
removed by the next run that writes beside them.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from planner.errors import InputError
from planner.procs import signals_deferred

__all__ = [
    "MARKER",
    "OutputFolderError",
    "PublishedOutput",
    "check_output_dir",
    "clean_stale_temps",
    "publish_dir",
]

MARKER = ".planner-output.json"
"""Name of the marker file in an output folder (JSON: tool, kind, files, folders)."""
_LOCK = ".lock"
_STALE_UNLOCKED_S = 600.0
"""Age after which a temporary folder without a lock (written by versions before the lock) is
taken for a killed run's, s (assumed: no run spends 10 min writing its files)."""


class OutputFolderError(InputError):
    """An output folder the tool may not write (exit 2).

    Attributes:
        path: the folder (or the file in it) at fault.
    """

    def __init__(self, path: Path, message: str, hint: str = "") -> None:
        self.path = str(path)
        super().__init__(f"--out {path}: {message}", hint)


@dataclass(frozen=True)
class PublishedOutput:
    """What :func:`publish_dir` did.

    Attributes:
        path: the output folder.
        files: the files written, relative to ``path`` (POSIX, sorted).
        removed: files of an earlier output that this one no longer writes, removed.
    """

    path: Path
    files: tuple[str, ...]
    removed: tuple[str, ...]


def _read_marker(folder: Path) -> dict[str, object] | None:
    p = folder / MARKER
    if not p.is_file():
        return None
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) and isinstance(data.get("files"), list) else None


def _listed(marker: dict[str, object] | None, key: str) -> list[str]:
    if marker is None:
        return []
    items = marker.get(key)
    return [str(x) for x in items] if isinstance(items, list) else []


def _safe_rel(rel: str) -> bool:
    # a marker is a file on disk: never follow one out of its folder
    p = Path(rel)
    return bool(rel) and not p.is_absolute() and ".." not in p.parts


def check_output_dir(target: Path, kind: str, force: bool = False) -> None:
    """Refuse, before any work, an output folder :func:`publish_dir` would refuse.

    Args:
        target: the output folder.
        kind: what the folder holds (``"plan"``); an earlier output of another kind is foreign.
        force: write into a non-empty folder that is not an earlier output (keeping its files).

    Raises:
        OutputFolderError: ``target`` is a file (or a link to one), or a non-empty folder that
            is not an earlier output of ``kind`` and ``force`` is not set, or holds an output
            of another kind (``force`` or not).
    """
    target = Path(target)
    if target.is_symlink() and not target.is_dir():
        raise OutputFolderError(target, "is a link, not a folder", "give a folder")
    if target.exists() and not target.is_dir():
        raise OutputFolderError(
            target, "is an existing file, not a folder", "give a folder (new or an earlier output)"
        )
    if not target.is_dir():
        return
    marker = _read_marker(target)
    if marker is not None and marker.get("kind") != kind:
        raise OutputFolderError(  # its marker lists another output's files: not merged
            target,
            f"holds a {marker.get('kind')} output, not a {kind} output",
            "give another folder",
        )
    if marker is not None or force:
        return
    entries = sorted(p.name for p in target.iterdir() if not p.name.startswith(_INSIDE))
    if entries:
        shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
        raise OutputFolderError(
            target,
            f"is not empty ({shown}) and is not an earlier {kind} output (no {MARKER})",
            "give a new or empty folder, or --force to add the output beside what is there "
            "(no existing file is removed)",
        )


def clean_stale_temps(target: Path) -> list[Path]:
    """Remove the temporary folders that killed runs left beside ``target``
    (``.NAME.tmp-*``, ``.NAME.old-*``); return them.

    A folder is removed only when it is the tool's: it holds a lock file no live run holds; or
    it is empty and the process named in it (``...tmp-<pid>-<ns>``) is gone (a run killed
    between making the folder and its lock); or (written before the lock existed) it holds only
    the files of an output and is older than 10 min.
    """
    target = _normal(Path(target))
    parent = target.parent
    if not parent.is_dir():
        return []
    removed = []
    candidates = [
        *sorted(parent.glob(f".{target.name}.tmp-*")),
        *sorted(parent.glob(f".{target.name}.old-*")),
        *(sorted(target.glob(f"{_INSIDE}*")) if target.is_dir() else []),
    ]
    for tmp in candidates:
        if tmp.is_symlink() or not tmp.is_dir():
            continue
        if _stale(tmp):
            shutil.rmtree(tmp, ignore_errors=True)
            removed.append(tmp)
    return removed


def _stale(tmp: Path) -> bool:
    lock = tmp / _LOCK
    if lock.is_file():
        try:
            fd = os.open(lock, os.O_RDWR)
        except OSError:
            return False
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            return False  # a live run holds it
        finally:
            os.close(fd)
        return True
    try:
        age = time.time() - tmp.stat().st_mtime
        empty = not any(tmp.iterdir())
    except OSError:
        return False
    if empty and _maker_gone(tmp):
        return True
    known = {"plan.json", "trajectories", "report.html", MARKER}
    return age > _STALE_UNLOCKED_S and all(p.name in known for p in tmp.iterdir())


def _maker_gone(tmp: Path) -> bool:
    """The process whose pid the folder's name holds (``<pid>-<ns>`` at its end, as
    :func:`_make_temp` names it) no longer exists. A name of another form, or a pid that lives
    (perhaps reused), is not gone: the folder is kept."""
    parts = tmp.name.rsplit("-", 2)
    if len(parts) != 3 or not (parts[1].isdigit() and parts[2].isdigit()):
        return False
    pid = int(parts[1])
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:
        return False  # it exists (another user's)
    return False


def _normal(target: Path) -> Path:
    """``target`` absolute with ``.`` and ``..`` resolved (links kept): ``--out .`` is the
    current folder, whose temporary sibling lives in its parent."""
    out = Path(os.path.abspath(target))
    if not out.name:
        raise OutputFolderError(target, "is the root folder", "give a folder below it")
    return out


_INSIDE = ".planner-tmp-"
"""Prefix of the temporary folder made inside an existing output folder whose parent cannot
be written (``--out .`` in a folder whose parent is read-only)."""


@contextlib.contextmanager
def _temp_dir(target: Path) -> Iterator[Path]:
    cleanup = contextlib.ExitStack()
    with cleanup:
        # an interrupt between making the folder and arming its removal would leave it behind
        with signals_deferred():
            tmp = _make_temp(target)
            cleanup.callback(_remove, tmp)
        fd = os.open(tmp / _LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        cleanup.callback(os.close, fd)  # (callbacks run last first: closed, then removed)
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.write(fd, json.dumps({"pid": os.getpid()}).encode())
        yield tmp


def _make_temp(target: Path) -> Path:
    stamp = f"{os.getpid()}-{time.time_ns()}"
    tmp = target.parent / f".{target.name}.tmp-{stamp}"
    try:
        tmp.mkdir()
    except OSError as exc:
        if not target.is_dir():
            raise OutputFolderError(
                target, f"cannot be written: {exc.strerror or exc}", "check the permissions"
            ) from exc
        tmp = target / f"{_INSIDE}{stamp}"  # the same file system: the moves stay renames
        try:
            tmp.mkdir()
        except OSError as exc2:
            raise OutputFolderError(
                target, f"cannot be written: {exc2.strerror or exc2}", "check the permissions"
            ) from exc2
    return tmp


def _remove(tmp: Path) -> None:
    if tmp.is_dir():  # created by this run: the tool's own, safe to remove whole
        shutil.rmtree(tmp, ignore_errors=True)


def _tree(root: Path) -> tuple[list[str], list[str]]:
    files, dirs = [], []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = [d for d in dirnames if not d.startswith(_INSIDE)]
        rel = Path(dirpath).relative_to(root)
        for d in dirnames:
            dirs.append((rel / d).as_posix())
        for f in filenames:
            r = (rel / f).as_posix()
            if r not in (_LOCK, MARKER):
                files.append(r)
    return sorted(files), sorted(dirs)


def _write_marker(folder: Path, kind: str, files: list[str], dirs: list[str]) -> None:
    body = {"tool": "planner", "kind": kind, "files": sorted(files), "folders": sorted(dirs)}
    tmp = folder / f"{MARKER}.tmp-{os.getpid()}"
    tmp.write_text(json.dumps(body, indent=1) + "\n", encoding="utf-8")
    tmp.replace(folder / MARKER)


def publish_dir(
    target: Path, kind: str, write: Callable[[Path], None], force: bool = False
) -> PublishedOutput:
    """Write an output folder through ``write(tmp_folder)`` and publish it at ``target``
    (see the module docstring for the rules).

    ``write`` fills the empty folder it is given; if it raises, nothing at ``target`` changes.

    Raises:
        OutputFolderError: see :func:`check_output_dir`; or a file the output would write
            exists in ``target`` and is not the tool's.
    """
    check_output_dir(Path(target), kind, force)
    target = _normal(Path(target))
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputFolderError(
            target, f"cannot be made: {exc.strerror or exc}", "check the path and permissions"
        ) from exc
    clean_stale_temps(target)
    with _temp_dir(target) as tmp:
        write(tmp)
        files, dirs = _tree(tmp)
        if not target.exists():
            _write_marker(tmp, kind, files, dirs)
            try:
                tmp.rename(target)  # atomic: the whole output appears at once
            except OSError:  # appeared meanwhile: move the files in
                pass
            else:
                (target / _LOCK).unlink(missing_ok=True)
                return PublishedOutput(target, tuple(files), ())
        return _move_in(tmp, target, kind, files, dirs)


def _move_in(
    tmp: Path, target: Path, kind: str, files: list[str], dirs: list[str]
) -> PublishedOutput:
    marker = _read_marker(target)  # of this kind (check_output_dir refused another)
    ours = {f for f in _listed(marker, "files") if _safe_rel(f)}
    our_dirs = {d for d in _listed(marker, "folders") if _safe_rel(d)}
    for rel in [*dirs, *files]:
        dest = target / rel
        is_dir = rel in dirs
        if dest.is_symlink() or (dest.exists() and dest.is_dir() != is_dir):
            raise OutputFolderError(
                dest, "exists and is not what the output writes there", "move it away"
            )
        if not is_dir and dest.exists() and rel not in ours:
            raise OutputFolderError(
                dest,
                "exists and was not written by planner (not in the folder's "
                f"{MARKER}); it is never overwritten",
                "move it away, or give another --out folder",
            )
    # first the union: a run killed while moving files still lists every file of the tool
    _write_marker(target, kind, sorted(ours | set(files)), sorted(our_dirs | set(dirs)))
    for rel in dirs:
        (target / rel).mkdir(exist_ok=True)
    for rel in files:
        os.replace(tmp / rel, target / rel)
    removed = []
    for rel in sorted(ours - set(files)):
        p = target / rel
        if p.is_file() and not p.is_symlink():
            p.unlink()
            removed.append(rel)
    for rel in sorted(our_dirs - set(dirs), key=lambda d: -d.count("/")):
        with contextlib.suppress(OSError):  # not empty: holds a file of the user's, kept
            (target / rel).rmdir()
    _write_marker(target, kind, files, dirs)
    return PublishedOutput(target, tuple(files), tuple(removed))
