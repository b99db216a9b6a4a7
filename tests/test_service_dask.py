"""``planner serve --scheduler``: mission jobs run on a Dask cluster (a local one, loopback)
and come back as the same plan as a local job."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
import yaml
from service_support import MISSIONS, REPO, Server, wait_job

distributed = pytest.importorskip("distributed")


def test_mission_on_a_dask_cluster(tmp_path: Path) -> None:
    doc = yaml.safe_load((MISSIONS / "auger_3x3.yaml").read_text())
    doc["name"] = "small_on_dask"
    doc["points"] = doc["points"][:1]
    body = yaml.safe_dump(doc).encode()
    root = tmp_path / "data"
    shutil.copytree(MISSIONS / "sites", root / "sites")
    os.environ.setdefault("PYTHONPATH", str(REPO))
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        worker_dashboard_address=None,
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        server = Server(tmp_path, root, tmp_path / "state", extra=["--scheduler", address])
        server.start()
        try:
            with server.client() as c:
                r = c.post("/v1/missions", content=body, headers={"content-type": "text/yaml"})
                assert r.status_code == 202, r.text
                job = wait_job(c, r.json()["id"], 600)
                assert job["state"] == "done", job
                assert job["feasible"] is True
                plan = c.get(f"/v1/jobs/{job['id']}/plan.json").json()
                assert plan["mission"] == "small_on_dask" and len(plan["samples"]) == 1
                assert c.get(f"/v1/jobs/{job['id']}/report.html").status_code == 200
                names = c.get(f"/v1/jobs/{job['id']}/trajectories/").json()["trajectories"]
                csvs = [n for n in names if n.endswith(".csv")]
                ros = [n for n in names if n.endswith(".ros.yaml")]
                assert len(csvs) == len(plan["moves"]) + len(plan["legs"])
                assert len(ros) == len(plan["moves"])  # each arm move also as ROS 2 YAML
                # the plan is the one a local worker makes
                from planner.service.planning import run_mission
                from planner.service.staging import stage_mission, write_staged

                staged = stage_mission(body, "yaml", root)
                write_staged(staged.files, tmp_path / "local" / "input")
                run_mission(tmp_path / "local" / "input", tmp_path / "local" / "attempt")
                local = json.loads((tmp_path / "local/attempt/out/plan.json").read_text())
                local.pop("stage_time_s")
                plan.pop("stage_time_s")
                assert plan == local
        finally:
            server.stop()
