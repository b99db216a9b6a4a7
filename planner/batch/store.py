"""The results folder of a study: written as cases finish, so an interrupted study resumes.

Layout of ``DIR``:

- ``study.json``: the study's canonical hash, its content and its case count, written when the
  folder is started; a rerun with a changed study is refused unless forced.
- ``parts/part-<n>.parquet``: finished cases, one file per flush (a few seconds of work or a
  batch of rows), each written to a temporary name, fsync'ed and renamed: a file either holds
  whole rows or does not exist. A process killed at any moment loses at most the rows not yet
  flushed, which the next run computes again.
- ``results.parquet``: the compacted table, one row per case in study order: ``case_id``, the
  parameter columns, ``feasible``, ``total_duration_s``, ``binding_constraint``,
  ``samples_per_hour`` (1/h; NaN for cases that give none), ``error``, ``compute_time_s``.
  Compaction writes it atomically, then removes the parts it holds; rows
  are deduplicated by ``case_id`` on reading, so a crash between the two steps repeats nothing.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from planner.batch.study import Case
from planner.errors import InputError

__all__ = [
    "OUTCOME_COLUMNS",
    "ResultStore",
    "StudyChangedError",
    "read_results",
]

OUTCOME_COLUMNS = (
    "feasible",
    "total_duration_s",
    "binding_constraint",
    "samples_per_hour",
    "error",
    "compute_time_s",
)


class StudyChangedError(InputError):
    """The results folder was started by a different study (or base mission)."""


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # some file systems do not open folders; the rename is still atomic
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_atomic_parquet(df: pd.DataFrame, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    df.to_parquet(tmp, index=False)
    with tmp.open("rb+") as fh:
        os.fsync(fh.fileno())
    tmp.replace(path)
    _fsync_dir(path.parent)


def _rows_frame(rows: list[dict[str, object]], param_columns: list[str]) -> pd.DataFrame:
    cols = ["case_id", *param_columns, *OUTCOME_COLUMNS]
    df = pd.DataFrame(rows, columns=cols)
    df["feasible"] = df["feasible"].astype("boolean")
    df["total_duration_s"] = pd.to_numeric(df["total_duration_s"], errors="coerce").astype(float)
    df["samples_per_hour"] = pd.to_numeric(df["samples_per_hour"], errors="coerce").astype(float)
    df["compute_time_s"] = pd.to_numeric(df["compute_time_s"], errors="coerce").astype(float)
    for c in ("binding_constraint", "error", "case_id"):
        df[c] = df[c].astype("string")
    return df


def read_results(out_dir: Path) -> pd.DataFrame:
    """Every recorded row of a results folder (compacted table and parts), by ``case_id``."""
    frames = []
    main = out_dir / "results.parquet"
    if main.is_file():
        frames.append(pd.read_parquet(main))
    parts = out_dir / "parts"
    if parts.is_dir():
        frames.extend(pd.read_parquet(p) for p in sorted(parts.glob("part-*.parquet")))
    frames = [f for f in frames if len(f)]
    if not frames:
        return pd.DataFrame(columns=["case_id", *OUTCOME_COLUMNS])
    df = pd.concat(frames, ignore_index=True)
    return df.drop_duplicates(subset="case_id", keep="first").reset_index(drop=True)


@dataclass
class ResultStore:
    """Appends finished cases to ``out_dir`` and compacts them (see the module docstring).

    Attributes:
        out_dir: the results folder.
        param_columns: the study's parameter column names, in axis order.
        flush_interval_s: write a part at least this often while rows are pending, s.
        flush_rows: ... or as soon as this many rows are pending.
    """

    out_dir: Path
    param_columns: list[str]
    flush_interval_s: float = 2.0
    flush_rows: int = 500

    def __post_init__(self) -> None:
        self._pending: list[dict[str, object]] = []
        self._last_flush = time.monotonic()
        self._next_part = 0
        self._parts = self.out_dir / "parts"

    # ---------------------------------------------------------------- opening

    def open(
        self, study_hash: str, study_dump: Mapping[str, object], n_cases: int, force: bool
    ) -> None:
        """Start the folder, or check that it belongs to this study.

        Raises:
            StudyChangedError: the folder holds another study's hash and ``force`` is False.
            InputError: ``out_dir`` exists and is not a results folder.
        """
        meta_path = self.out_dir / "study.json"
        if self.out_dir.exists() and not self.out_dir.is_dir():
            raise InputError(f"--out {self.out_dir} is a file", "give a folder")
        if self.out_dir.is_dir() and not meta_path.is_file() and any(self.out_dir.iterdir()):
            raise InputError(
                f"--out {self.out_dir} is not empty and holds no study.json",
                "give a new or empty folder, or the folder of an earlier run of this study",
            )
        if meta_path.is_file():
            try:
                old = json.loads(meta_path.read_text(encoding="utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise InputError(
                    f"--out {self.out_dir}: study.json is not the file batch wrote ({exc})",
                    "give a new folder",
                ) from exc
            if not isinstance(old, dict):
                raise InputError(f"--out {self.out_dir}: study.json is not a study record")
            if old.get("study_hash") != study_hash and not force:
                raise StudyChangedError(
                    f"{self.out_dir} was started by a different version of this study "
                    f"(study or base mission changed: hash {str(old.get('study_hash'))[:12]} "
                    f"there, {study_hash[:12]} now)",
                    "use a new --out folder, or --force to keep the finished cases whose "
                    "parameters are unchanged and compute the rest",
                )
        self._parts.mkdir(parents=True, exist_ok=True)
        # temporary files of a killed run (the store's own names, in its own folder)
        for tmp_left in [
            *self._parts.glob(".part-*.parquet.tmp"),
            self.out_dir / ".results.parquet.tmp",
        ]:
            tmp_left.unlink(missing_ok=True)
        meta = {"study_hash": study_hash, "n_cases": n_cases, "study": dict(study_dump)}
        tmp = meta_path.with_name(".study.json.tmp")
        tmp.write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n", encoding="utf-8")
        tmp.replace(meta_path)
        existing = [int(p.stem.split("-")[1]) for p in self._parts.glob("part-*.parquet")]
        self._next_part = max(existing, default=-1) + 1

    def done_ids(self) -> set[str]:
        """``case_id`` of every recorded case."""
        return set(read_results(self.out_dir)["case_id"].astype(str))

    # ---------------------------------------------------------------- writing

    def add(self, case: Case, outcome: Mapping[str, object]) -> None:
        """Queue one finished case's row; flush if due."""
        row = {"case_id": case.case_id, **case.params}
        row.update({k: outcome.get(k) for k in OUTCOME_COLUMNS})
        self._pending.append(row)
        if (
            len(self._pending) >= self.flush_rows
            or time.monotonic() - self._last_flush >= self.flush_interval_s
        ):
            self.flush()

    def flush(self) -> None:
        """Write the pending rows as a new part file (atomically, fsync'ed)."""
        self._last_flush = time.monotonic()
        if not self._pending:
            return
        df = _rows_frame(self._pending, self.param_columns)
        _write_atomic_parquet(df, self._parts / f"part-{self._next_part:06d}.parquet")
        self._next_part += 1
        self._pending = []

    def compact(self, cases: Iterable[Case]) -> pd.DataFrame:
        """Merge everything recorded into ``results.parquet`` (study order, only this study's
        cases), remove the merged parts, and return the table."""
        self.flush()
        order = {c.case_id: c.index for c in cases}
        parts = sorted(self._parts.glob("part-*.parquet")) if self._parts.is_dir() else []
        df = read_results(self.out_dir)
        df = df[df["case_id"].astype(str).isin(order)]
        df = df.assign(_order=df["case_id"].astype(str).map(order)).sort_values("_order")
        df = df.drop(columns="_order").reset_index(drop=True)
        cols = ["case_id", *self.param_columns, *OUTCOME_COLUMNS]
        df = _rows_frame(df.reindex(columns=cols).to_dict("records"), self.param_columns)
        _write_atomic_parquet(df, self.out_dir / "results.parquet")
        for p in parts:
            p.unlink(missing_ok=True)
        _fsync_dir(self._parts)
        return df
