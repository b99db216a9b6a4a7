"""Running studies (planner.batch.runner, store): failures and dead workers, resume after a
kill, a changed study, Dask, the workers' warm-up."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from batch_helpers import OUTCOME, TESTS, drill_study, same_table, write_study
from typer.testing import CliRunner

from planner.batch import (
    load_study,
    run_study,
)
from planner.batch.runner import WORKER_DIED
from planner.cli.main import app


def test_pool_records_failures_and_dead_workers(tmp_path: Path) -> None:
    """A case that raises is a row with its error; a case that kills its worker twice is a row
    with that error; neither stops the study; the others are the in-process results."""
    data = drill_study(
        4,
        axes=[
            {"path": "case.fail_above_Nm", "values": [12.0]},
            {"path": "case.kill_above_Nm", "values": [18.0]},
        ],
    )
    p = write_study(tmp_path, "s.yaml", data)
    study, path = load_study(p)
    pool = run_study(study, path, tmp_path / "pool", workers=2, progress=False).table
    torque = pool["soil_torque_Nm"]
    killed = pool[torque > 18.0]
    assert len(killed) == 2 and (killed["error"] == WORKER_DIED).all()
    raised = pool[(torque > 12.0) & (torque <= 18.0)]
    assert len(raised) == 2 and raised["error"].str.startswith("ValueError: refusing").all()
    ok = pool[torque <= 12.0]
    assert ok["error"].isna().all() and len(ok) == 4
    # the rows that worked are the in-process results of the plain drilling case
    ref = write_study(
        tmp_path,
        "ref.yaml",
        {**drill_study(4), "case_function": "planner.batch.cases:auger_drill_case"},
    )
    inline = run_study(*load_study(ref), tmp_path / "inline", workers=0, progress=False).table
    cols = ["gear_ratio", "soil_torque_Nm", *OUTCOME]
    same_table(ok[cols], inline[inline["soil_torque_Nm"] <= 12.0][cols])
    html = (tmp_path / "pool" / "summary.html").read_text(encoding="utf-8")
    assert html.count("data:image/png;base64,") == 3


def _batch_cmd(study: Path, out: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "planner.cli.main",
        "batch",
        str(study),
        "--out",
        str(out),
        "--no-progress",
        *extra,
    ]


def test_resume_after_sigkill_gives_the_uninterrupted_table(tmp_path: Path) -> None:
    data = drill_study(15, axes=[{"path": "case.delay_s", "values": [0.1]}])
    p = write_study(tmp_path, "slow.yaml", data)
    study, path = load_study(p)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": f"{TESTS}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.Popen(
        _batch_cmd(p, out, "--workers", "1"),
        env=env,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 60
        while not list((out / "parts").glob("part-*.parquet")):
            assert proc.poll() is None, "the study ended before it could be interrupted"
            assert time.monotonic() < deadline
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the study and its workers, mid-run
        proc.wait()
    assert not (out / "results.parquet").exists()
    n_before = len(pd.concat(pd.read_parquet(f) for f in (out / "parts").glob("part-*.parquet")))
    assert 0 < n_before < 30
    res = subprocess.run(
        [*_batch_cmd(p, out, "--workers", "2"), "--json"], env=env, capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    assert info["skipped"] == n_before and info["computed"] == 30 - n_before
    resumed = pd.read_parquet(out / "results.parquet")
    whole = run_study(study, path, tmp_path / "whole", workers=0, progress=False).table
    same_table(resumed, whole)
    assert resumed["case_id"].is_unique and len(resumed) == 30


def test_changed_study_is_refused_unless_forced(tmp_path: Path) -> None:
    p = write_study(tmp_path, "s.yaml", drill_study(2))
    out = tmp_path / "out"
    runner = CliRunner()
    assert runner.invoke(app, ["batch", str(p), "--out", str(out), "--workers", "0"]).exit_code == 0
    data = drill_study(3)  # a changed study: 1, 10.5, 20 N·m instead of 1, 20
    write_study(tmp_path, "s.yaml", data)
    res = runner.invoke(app, ["batch", str(p), "--out", str(out), "--workers", "0"])
    assert res.exit_code == 2 and "different version" in res.output and "--force" in res.output
    res = runner.invoke(
        app, ["batch", str(p), "--out", str(out), "--workers", "0", "--force", "--json"]
    )
    assert res.exit_code == 0, res.output
    info = json.loads(res.output)
    assert info["cases"] == 6 and info["skipped"] == 4 and info["computed"] == 2


def test_dask_local_cluster_gives_the_pool_results(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    p = write_study(
        tmp_path, "s.yaml", drill_study(6, axes=[{"path": "case.fail_above_Nm", "values": [15.0]}])
    )
    study, path = load_study(p)
    pool = run_study(study, path, tmp_path / "pool", workers=2, progress=False).table
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        run = run_study(
            study, path, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False
        )
    assert run.backend.startswith("dask:")
    same_table(run.table, pool)
    assert run.table["error"].notna().sum() == 4  # 16.2 and 20 N·m at both ratios


def test_worker_warm_up_plans_its_move_and_route() -> None:
    """The fork server's warm-up (planner.batch.warm) really runs: it raises here if the stack
    could not plan its move or route (in the fork server a failure only costs time)."""
    from planner.batch import warm
    from planner.batch.runner import _mp_context

    warm.warm_up()
    if sys.platform.startswith("linux"):
        assert warm.tune_malloc()
    ctx = _mp_context("planner.batch.cases:mission_case")
    assert ctx.get_start_method() in ("forkserver", "spawn")
