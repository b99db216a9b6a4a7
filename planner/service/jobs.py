"""The durable job table: SQLite (stdlib ``sqlite3``) under ``--state``, and each job's folder.

Layout of the state folder::

    jobs.sqlite3                  the table below (WAL journal, synchronous=FULL)
    jobs/<id>/input/              the staged inputs (planner.service.staging), written before
                                  the row exists: a job is accepted once its row is committed
    jobs/<id>/attempt-<n>/        one attempt: out/ (plan.json, plan.geojson, report.html,
                                  trajectories/) and outcome.json, written last (its commit mark)
    jobs/<id>/result/             the committed attempt, renamed from attempt-<n>

Schema (``schema_version`` 1 in ``meta``)::

    CREATE TABLE jobs (
      id          TEXT PRIMARY KEY,     -- 32 hex digits (uuid4)
      state       TEXT NOT NULL,        -- queued | running | done | failed | cancelled
      digest      TEXT NOT NULL,        -- SHA-256 of the staged inputs (identical submissions)
      name        TEXT NOT NULL,        -- the mission's name
      created_s   REAL NOT NULL,        -- Unix time accepted, s
      started_s   REAL,                 -- Unix time the last attempt started, s
      finished_s  REAL,                 -- Unix time it finished, s
      attempts    INTEGER NOT NULL,     -- attempts started (a restart re-runs a running job)
      progress    REAL NOT NULL,        -- 0..1, coarse (the planner's stages)
      stage       TEXT NOT NULL,        -- what it is doing ("queued", "routing", ...)
      error       TEXT,                 -- failed: why; cancelled: by whom
      feasible    INTEGER,              -- done: 1 feasible, 0 not (an answer, not an error)
      verified    INTEGER,              -- done: every move and leg passed its simulation
      total_duration_s REAL,            -- done: the mission's duration, s
      binding     TEXT,                 -- done: the binding constraint
      summary     TEXT,                 -- done: one line (the CLI's verdict)
      worker      TEXT                  -- pid of the local worker, or the Dask key
    );
    CREATE INDEX jobs_by_state ON jobs (state, created_s);
    CREATE INDEX jobs_by_digest ON jobs (digest);

Transitions: queued → running → done | failed; queued | running → cancelled; running →
queued on a restart (at most ``max_attempts`` attempts, then failed with the reason).
"""

from __future__ import annotations

import json
import shutil
import sqlite3
import threading
import time
import uuid
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from pydantic import JsonValue

from planner.errors import PlannerError

__all__ = [
    "ACTIVE",
    "FINISHED",
    "Job",
    "JobStore",
    "QueueFull",
    "read_outcome",
    "set_progress",
]

SCHEMA_VERSION = 1
ACTIVE = ("queued", "running")
FINISHED = ("done", "failed", "cancelled")
OUTCOME = "outcome.json"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS jobs (
  id TEXT PRIMARY KEY,
  state TEXT NOT NULL CHECK (state IN ('queued','running','done','failed','cancelled')),
  digest TEXT NOT NULL,
  name TEXT NOT NULL,
  created_s REAL NOT NULL,
  started_s REAL,
  finished_s REAL,
  attempts INTEGER NOT NULL DEFAULT 0,
  progress REAL NOT NULL DEFAULT 0,
  stage TEXT NOT NULL DEFAULT 'queued',
  error TEXT,
  feasible INTEGER,
  verified INTEGER,
  total_duration_s REAL,
  binding TEXT,
  summary TEXT,
  worker TEXT
);
CREATE INDEX IF NOT EXISTS jobs_by_state ON jobs (state, created_s);
CREATE INDEX IF NOT EXISTS jobs_by_digest ON jobs (digest);
"""


class QueueFull(PlannerError):
    """As many jobs are queued or running as the server accepts (HTTP 429)."""

    exit_code = 2


@dataclass(frozen=True)
class Job:
    """One row of the job table (see the module docstring for the fields)."""

    id: str
    state: str
    digest: str
    name: str
    created_s: float
    started_s: float | None
    finished_s: float | None
    attempts: int
    progress: float
    stage: str
    error: str | None
    feasible: bool | None
    verified: bool | None
    total_duration_s: float | None
    binding: str | None
    summary: str | None
    worker: str | None

    def to_json(self) -> dict[str, JsonValue]:
        """The job as the API answers it."""
        return {
            "id": self.id,
            "state": self.state,
            "name": self.name,
            "created_s": self.created_s,
            "started_s": self.started_s,
            "finished_s": self.finished_s,
            "attempts": self.attempts,
            "progress": self.progress,
            "stage": self.stage,
            "error": self.error,
            "feasible": self.feasible,
            "verified": self.verified,
            "total_duration_s": self.total_duration_s,
            "binding_constraint": self.binding,
            "summary": self.summary,
        }


def _job(row: sqlite3.Row) -> Job:
    d = dict(row)
    for k in ("feasible", "verified"):
        d[k] = None if d[k] is None else bool(d[k])
    return Job(**d)


def _connect(path: Path) -> sqlite3.Connection:
    con = sqlite3.connect(path, timeout=30.0, isolation_level=None, check_same_thread=False)
    con.row_factory = sqlite3.Row
    con.execute("PRAGMA journal_mode=WAL")
    con.execute("PRAGMA synchronous=FULL")
    con.execute("PRAGMA busy_timeout=30000")
    return con


def set_progress(db_path: Path, job_id: str, attempt: int, progress: float, stage: str) -> None:
    """Record a running attempt's progress (called from the worker process; a stale attempt,
    a cancelled or finished job is left alone)."""
    con = _connect(db_path)
    try:
        con.execute(
            "UPDATE jobs SET progress=?, stage=? WHERE id=? AND attempts=? AND state='running'",
            (float(progress), stage, job_id, attempt),
        )
    finally:
        con.close()


def read_outcome(folder: Path) -> dict[str, JsonValue] | None:
    """The ``outcome.json`` of an attempt or result folder (None if absent or unreadable)."""
    try:
        data: JsonValue = json.loads((folder / OUTCOME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


class JobStore:
    """The job table and the job folders under ``state_dir``."""

    def __init__(self, state_dir: Path) -> None:
        self.state_dir = Path(state_dir)
        self.jobs_dir = self.state_dir / "jobs"
        self.jobs_dir.mkdir(parents=True, exist_ok=True)
        self.db_path = self.state_dir / "jobs.sqlite3"
        self._lock = threading.RLock()
        self._con = _connect(self.db_path)
        self._con.executescript(_SCHEMA)
        self._con.execute(
            "INSERT OR IGNORE INTO meta (key, value) VALUES ('schema_version', ?)",
            (str(SCHEMA_VERSION),),
        )

    # ------------------------------------------------------------------ plumbing

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        with self._lock:
            self._con.execute("BEGIN IMMEDIATE")
            try:
                yield self._con
            except BaseException:
                self._con.execute("ROLLBACK")
                raise
            self._con.execute("COMMIT")

    def close(self) -> None:
        """Close the database connection."""
        with self._lock:
            self._con.close()

    def folder(self, job_id: str) -> Path:
        """The job's folder."""
        return self.jobs_dir / job_id

    def input_dir(self, job_id: str) -> Path:
        """The job's staged inputs."""
        return self.folder(job_id) / "input"

    def attempt_dir(self, job_id: str, attempt: int) -> Path:
        """The folder of one attempt."""
        return self.folder(job_id) / f"attempt-{attempt}"

    def result_dir(self, job_id: str) -> Path:
        """The committed result (exists once the job is done)."""
        return self.folder(job_id) / "result"

    # ------------------------------------------------------------------ reading

    def get(self, job_id: str) -> Job | None:
        """The job, or None."""
        with self._lock:
            row = self._con.execute("SELECT * FROM jobs WHERE id=?", (job_id,)).fetchone()
        return None if row is None else _job(row)

    def list_jobs(self, limit: int = 100, state: str | None = None) -> list[Job]:
        """The newest jobs first."""
        with self._lock:
            if state is None:
                rows = self._con.execute(
                    "SELECT * FROM jobs ORDER BY created_s DESC, rowid DESC LIMIT ?", (limit,)
                ).fetchall()
            else:
                rows = self._con.execute(
                    "SELECT * FROM jobs WHERE state=? ORDER BY created_s DESC, rowid DESC LIMIT ?",
                    (state, limit),
                ).fetchall()
        return [_job(r) for r in rows]

    def count(self, states: tuple[str, ...] = ACTIVE) -> int:
        """Jobs in ``states``."""
        marks = ",".join("?" for _ in states)
        with self._lock:
            row = self._con.execute(
                f"SELECT COUNT(*) FROM jobs WHERE state IN ({marks})", states
            ).fetchone()
        return int(row[0])

    # ------------------------------------------------------------------ writing

    def submit(
        self, files: Mapping[str, bytes], digest: str, name: str, max_active: int, reuse: bool
    ) -> tuple[Job, bool]:
        """Accept a job: ``(job, True)`` when new; ``(existing job, False)`` when ``reuse`` and
        an identical submission is queued, running or done.

        The inputs are written (and synced) before the row is committed, so an accepted job
        always has them.

        Raises:
            QueueFull: ``max_active`` jobs are already queued or running.
        """
        from planner.service.staging import write_staged

        if reuse:
            hit = self._identical(digest)
            if hit is not None:
                return hit, False
        if self.count() >= max_active:
            raise QueueFull(
                f"{max_active} jobs are queued or running, the most this server accepts",
                "retry later (see Retry-After), or start the server with a larger --max-queue",
            )
        job_id = uuid.uuid4().hex
        staging = self.folder(job_id) / ".input.part"
        write_staged(files, staging)
        _sync_tree(staging)
        staging.rename(self.input_dir(job_id))
        with self._tx() as c:
            if reuse:
                row = c.execute(
                    "SELECT * FROM jobs WHERE digest=? AND state IN ('queued','running','done') "
                    "ORDER BY created_s DESC LIMIT 1",
                    (digest,),
                ).fetchone()
                if row is not None:
                    shutil.rmtree(self.folder(job_id), ignore_errors=True)
                    return _job(row), False
            n = c.execute(
                "SELECT COUNT(*) FROM jobs WHERE state IN ('queued','running')"
            ).fetchone()[0]
            if int(n) >= max_active:
                shutil.rmtree(self.folder(job_id), ignore_errors=True)
                raise QueueFull(
                    f"{max_active} jobs are queued or running, the most this server accepts",
                    "retry later, or start the server with a larger --max-queue",
                )
            c.execute(
                "INSERT INTO jobs (id, state, digest, name, created_s) VALUES (?,?,?,?,?)",
                (job_id, "queued", digest, name, time.time()),
            )
        job = self.get(job_id)
        assert job is not None  # just inserted
        return job, True

    def _identical(self, digest: str) -> Job | None:
        with self._lock:
            rows = self._con.execute(
                "SELECT * FROM jobs WHERE digest=? AND state IN ('queued','running','done') "
                "ORDER BY created_s DESC",
                (digest,),
            ).fetchall()
        for r in rows:
            j = _job(r)
            if j.state != "done" or (self.result_dir(j.id) / OUTCOME).is_file():
                return j
        return None

    def claim(self, worker: str = "") -> Job | None:
        """Start the oldest queued job: running, one more attempt. None when none is queued."""
        with self._tx() as c:
            row = c.execute(
                "SELECT id FROM jobs WHERE state='queued' ORDER BY created_s, rowid LIMIT 1"
            ).fetchone()
            if row is None:
                return None
            c.execute(
                "UPDATE jobs SET state='running', attempts=attempts+1, started_s=?, "
                "progress=0, stage='starting', worker=? WHERE id=?",
                (time.time(), worker, row["id"]),
            )
        return self.get(str(row["id"]))

    def set_worker(self, job_id: str, worker: str) -> None:
        """Record which process (or Dask task) runs the job."""
        with self._tx() as c:
            c.execute("UPDATE jobs SET worker=? WHERE id=?", (worker, job_id))

    def commit_attempt(self, job_id: str, attempt: int) -> Job | None:
        """Make an attempt whose ``outcome.json`` exists the job's result: rename its folder to
        ``result/`` and mark the job done (or failed, when the outcome is an error). Safe to
        repeat after a crash at any point. None if the job is gone or no longer this attempt's.
        """
        src = self.attempt_dir(job_id, attempt)
        dst = self.result_dir(job_id)
        with self._tx() as c:
            row = c.execute("SELECT * FROM jobs WHERE id=?", (job_id,)).fetchone()
            if row is None or row["state"] != "running" or int(row["attempts"]) != attempt:
                return None
            if not dst.exists():
                if read_outcome(src) is None:
                    return None
                src.rename(dst)
            out = read_outcome(dst) or {}
            err = out.get("error")
            c.execute(
                "UPDATE jobs SET state=?, finished_s=?, progress=1, stage=?, error=?, "
                "feasible=?, verified=?, total_duration_s=?, binding=?, summary=? WHERE id=?",
                (
                    "failed" if err else "done",
                    time.time(),
                    "failed" if err else "done",
                    err,
                    _bool(out.get("feasible")),
                    _bool(out.get("verified")),
                    out.get("total_duration_s"),
                    out.get("binding_constraint"),
                    out.get("summary"),
                    job_id,
                ),
            )
        self._drop_attempts(job_id)
        return self.get(job_id)

    def fail(self, job_id: str, reason: str, attempt: int | None = None) -> Job | None:
        """Mark a queued or running job failed with ``reason`` (only that attempt, if given)."""
        with self._tx() as c:
            q = "UPDATE jobs SET state='failed', finished_s=?, stage='failed', error=? WHERE id=?"
            args: tuple[float | str | int, ...] = (time.time(), reason[:4000], job_id)
            q += " AND state IN ('queued','running')"
            if attempt is not None:
                q += " AND attempts=?"
                args = (*args, attempt)
            c.execute(q, args)
        return self.get(job_id)

    def cancel(self, job_id: str) -> tuple[str, Job] | None:
        """Cancel a queued or running job: ``(state before, job)``; None if unknown."""
        with self._tx() as c:
            row = c.execute("SELECT state FROM jobs WHERE id=?", (job_id,)).fetchone()
            if row is None:
                return None
            before = str(row["state"])
            if before in ACTIVE:
                c.execute(
                    "UPDATE jobs SET state='cancelled', finished_s=?, stage='cancelled', "
                    "error='cancelled by a DELETE request' WHERE id=?",
                    (time.time(), job_id),
                )
        job = self.get(job_id)
        assert job is not None
        return before, job

    def recover(self, max_attempts: int) -> list[tuple[str, str]]:
        """At start-up: finish what a stopped server left. A running job whose last attempt
        committed its outcome is finalised from it; else it is queued again, or failed with the
        reason once it has been started ``max_attempts`` times. Returns ``(id, what)`` pairs."""
        done: list[tuple[str, str]] = []
        for job in self.list_jobs(limit=1_000_000, state="running"):
            src = self.attempt_dir(job.id, job.attempts)
            if self.result_dir(job.id).exists() or read_outcome(src) is not None:
                self.commit_attempt(job.id, job.attempts)
                done.append((job.id, "finalised from its committed outcome"))
            elif job.attempts >= max_attempts:
                self.fail(
                    job.id,
                    f"the server stopped while this job ran, {job.attempts} times (the last "
                    "attempt left no result); not retried again: submit it again to retry",
                )
                done.append((job.id, "failed"))
            else:
                with self._tx() as c:
                    c.execute(
                        "UPDATE jobs SET state='queued', stage='queued (re-run after a server "
                        "restart)', progress=0, worker=NULL WHERE id=? AND state='running'",
                        (job.id,),
                    )
                done.append((job.id, "queued again"))
            self._drop_attempts(job.id)
        # folders of submissions that were never accepted (no row): ours, half written
        with self._lock:
            ids = {str(r[0]) for r in self._con.execute("SELECT id FROM jobs").fetchall()}
        for d in self.jobs_dir.iterdir():
            if d.is_dir() and d.name not in ids and len(d.name) == 32:
                shutil.rmtree(d, ignore_errors=True)
        return done

    def _drop_attempts(self, job_id: str) -> None:
        folder = self.folder(job_id)
        if not folder.is_dir():
            return
        for d in folder.glob("attempt-*"):
            shutil.rmtree(d, ignore_errors=True)


def _bool(v: JsonValue) -> int | None:
    return None if v is None else int(bool(v))


def _sync_tree(folder: Path) -> None:
    import os

    for p in sorted(folder.rglob("*"), reverse=True):
        if p.is_file():
            fd = os.open(p, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
