"""Durable jobs: a server killed with SIGKILL during a job and started again loses nothing and
duplicates nothing; the queue is bounded (429). The job table's recovery rules, directly."""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path
from typing import Any

import pytest
import yaml
from service_support import MISSIONS, Server, pid_alive, wait_for, wait_job

from planner.service.jobs import JobStore
from planner.service.staging import digest_of

YAML = {"content-type": "application/x-yaml"}


def _small_mission(seed: int, points: int = 3) -> bytes:
    """The bundled mission cut to its first site (3 points, one trip) or fewer points."""
    doc = yaml.safe_load((MISSIONS / "auger_3x3.yaml").read_text())
    doc["name"] = f"small_seed{seed}"
    doc["points"] = doc["points"][:points]
    doc["planning"] = {"seed": seed}
    return yaml.safe_dump(doc).encode()


def _worker_pid(state: Path, job_id: str) -> int | None:
    con = sqlite3.connect(state / "jobs.sqlite3")
    try:
        row = con.execute("SELECT worker FROM jobs WHERE id=?", (job_id,)).fetchone()
    finally:
        con.close()
    w = row[0] if row else None
    return int(w.split(":", 1)[1]) if isinstance(w, str) and w.startswith("pid:") else None


def test_sigkill_during_a_job_then_restart(tmp_path: Path) -> None:
    root = tmp_path / "data"
    shutil.copytree(MISSIONS / "sites", root / "sites")
    state = tmp_path / "state"
    work = tmp_path / "work"
    work.mkdir()
    extra = ["--workers", "1", "--max-queue", "2", "--sync-workers", "1"]
    s1 = Server(work, root, state, extra=extra).start()
    try:
        with s1.client() as c:
            a = c.post("/v1/missions", content=_small_mission(0), headers=YAML)
            b = c.post("/v1/missions", content=_small_mission(1, 1), headers=YAML)
            assert a.status_code == 202 and b.status_code == 202, (a.text, b.text)
            full = c.post("/v1/missions", content=_small_mission(2), headers=YAML)
            assert full.status_code == 429 and "Retry-After" in full.headers
            a_id, b_id = a.json()["id"], b.json()["id"]

            def running() -> bool:
                j = c.get(f"/v1/jobs/{a_id}").json()
                return j["state"] == "running" and j["progress"] > 0.0

            wait_for(running, 300)
            pid = _worker_pid(state, a_id)
            assert pid is not None and pid_alive(pid)
    finally:
        s1.kill()
    # the job's worker does not outlive the server
    wait_for(lambda: not pid_alive(pid), 30)

    s2 = Server(work, root, state, extra=extra).start()
    try:
        with s2.client() as c:
            ja = wait_job(c, a_id, 900)
            jb = wait_job(c, b_id, 900)
            assert ja["state"] in ("done", "failed"), ja
            if ja["state"] == "done":
                assert ja["attempts"] == 2 and ja["feasible"] is not None
                plan = c.get(f"/v1/jobs/{a_id}/plan.json").json()
                assert [s["id"] for s in plan["samples"]] and plan["mission"] == "small_seed0"
            else:
                assert "server stopped" in ja["error"]
            assert jb["state"] == "done" and jb["attempts"] == 1
            jobs = c.get("/v1/jobs").json()["jobs"]
            assert sorted(j["id"] for j in jobs) == sorted([a_id, b_id])  # none lost, none new
            # an identical document is answered from the stored result, not run again
            again = c.post("/v1/missions", content=_small_mission(1, 1), headers=YAML)
            assert again.status_code == 200 and again.json()["id"] == b_id
            assert len(c.get("/v1/jobs").json()["jobs"]) == 2
        assert not list((state / "jobs" / a_id).glob("attempt-*"))
    finally:
        s2.stop()


# --------------------------------------------------------------------------- the table itself


def _submit(store: JobStore, text: str) -> Any:
    files = {"mission.yaml": text.encode()}
    job, new = store.submit(files, digest_of(files), "m", max_active=10, reuse=True)
    assert new
    return job


def test_recovery_finalises_a_committed_attempt(tmp_path: Path) -> None:
    store = JobStore(tmp_path)
    job = _submit(store, "name: a\n")
    claimed = store.claim("pid:1")
    assert claimed is not None and claimed.id == job.id and claimed.attempts == 1
    att = store.attempt_dir(job.id, 1)
    (att / "out").mkdir(parents=True)
    (att / "out" / "plan.json").write_text("{}")
    (att / "outcome.json").write_text('{"feasible": true, "verified": true, "error": null}')
    store.close()  # the server dies before it records the outcome
    store = JobStore(tmp_path)
    assert store.recover(max_attempts=3) == [(job.id, "finalised from its committed outcome")]
    j = store.get(job.id)
    assert j is not None and j.state == "done" and j.feasible is True and j.attempts == 1
    assert (store.result_dir(job.id) / "out" / "plan.json").is_file()


def test_recovery_requeues_then_fails_with_the_reason(tmp_path: Path) -> None:
    store = JobStore(tmp_path)
    job = _submit(store, "name: b\n")
    for attempt in (1, 2):
        assert store.claim() is not None
        (store.attempt_dir(job.id, attempt) / "out").mkdir(parents=True)  # no outcome: crashed
        assert store.recover(max_attempts=2) == [
            (job.id, "queued again" if attempt == 1 else "failed")
        ]
    j = store.get(job.id)
    assert j is not None and j.state == "failed" and "server stopped" in (j.error or "")
    assert not list(store.folder(job.id).glob("attempt-*"))
    # a failed job is not reused: the same document is a new job
    files = {"mission.yaml": b"name: b\n"}
    again, new = store.submit(files, digest_of(files), "b", max_active=10, reuse=True)
    assert new and again.id != job.id


def test_submission_never_half_accepted(tmp_path: Path) -> None:
    store = JobStore(tmp_path)
    (store.jobs_dir / ("f" * 32)).mkdir()  # inputs written, row never committed (a crash)
    store.recover(max_attempts=3)
    assert not (store.jobs_dir / ("f" * 32)).exists()
    job = _submit(store, "name: c\n")
    assert (store.input_dir(job.id) / "mission.yaml").read_text() == "name: c\n"
    with pytest.raises(Exception, match="queued or running"):
        files = {"mission.yaml": b"name: d\n"}
        store.submit(files, digest_of(files), "d", max_active=1, reuse=True)
