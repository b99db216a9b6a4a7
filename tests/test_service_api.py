"""``planner serve`` against a real server (uvicorn on 127.0.0.1, a free port, httpx): the
answers equal the CLI's, the token, the confinement of paths, the body limit, the status codes.
One server for the whole module; every wait is bounded."""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
import yaml
from service_support import MISSIONS, REPO, TOKEN, Server, comparable_plan, wait_job

from planner.cli.common import write_json

YAML = {"content-type": "application/x-yaml"}


@pytest.fixture(scope="module")
def env(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    base = tmp_path_factory.mktemp("service")
    root = base / "data"
    shutil.copytree(MISSIONS / "sites", root / "sites")
    shutil.copy(MISSIONS / "auger_3x3.yaml", root / "auger_3x3.yaml")
    outside = base / "outside"
    outside.mkdir()
    shutil.copy(MISSIONS / "sites" / "hanford_200w.geojson", outside / "secret.geojson")
    (outside / "secret_arm.yaml").write_text("kind: arm\nname: SECRET-CONTENT\n")
    os.mkfifo(outside / "pipe.geojson")  # a reader would block here: "nothing read" is testable
    (root / "link.geojson").symlink_to(outside / "secret.geojson")
    (root / "pipe_link.geojson").symlink_to(outside / "pipe.geojson")
    (root / "sites_out").symlink_to(outside, target_is_directory=True)
    os.mkfifo(root / "inside_pipe.geojson")
    work = base / "work"
    work.mkdir()
    server = Server(work, root, base / "state").start()
    # the CLI plans the same mission meanwhile (the reference for plan.json)
    cli_out = base / "cli"
    cli = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "planner.cli.main",
            "plan",
            str(root / "auger_3x3.yaml"),
            "--out",
            str(cli_out),
        ],
        env={**os.environ, "PYTHONPATH": str(REPO)},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    with server.client() as client:
        r = client.post(
            "/v1/missions", content=(root / "auger_3x3.yaml").read_bytes(), headers=YAML
        )
        assert r.status_code == 202, r.text
        yield {
            "server": server,
            "client": client,
            "root": root,
            "outside": outside,
            "cli": cli,
            "cli_out": cli_out,
            "job": r.json(),
        }
    server.stop()
    if cli.poll() is None:
        cli.kill()
        cli.wait(30)


def _mission(**changes: Any) -> bytes:
    doc = yaml.safe_load((MISSIONS / "auger_3x3.yaml").read_text())
    for k, v in changes.items():
        node = doc
        parts = k.split(".")
        for p in parts[:-1]:
            node = node[p]
        node[parts[-1]] = v
    return yaml.safe_dump(doc).encode()


def _no_reader(fifo: Path) -> bool:
    # opening a FIFO for writing without blocking fails with ENXIO while nobody reads it
    try:
        fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
    except OSError as exc:
        return exc.errno == errno.ENXIO
    os.close(fd)
    return False


# --------------------------------------------------------------------------- authentication


def test_healthz_needs_no_token(env: dict[str, Any]) -> None:
    r = httpx.get(f"{env['server'].url}/healthz", timeout=10)
    assert r.status_code == 200 and r.json()["status"] == "ok"
    # the page and the API description carry no data: public
    for path in ("/", "/static/app.js", "/docs", "/openapi.json"):
        assert httpx.get(f"{env['server'].url}{path}", timeout=10).status_code == 200, path
    spec = httpx.get(f"{env['server'].url}/openapi.json", timeout=10).json()
    assert {"/v1/trajectory", "/v1/missions", "/v1/jobs/{job_id}"} <= set(spec["paths"])


@pytest.mark.parametrize(
    "headers",
    [
        {},
        {"Authorization": "Bearer wrong"},
        {"Authorization": f"Bearer {TOKEN}x"},
        {"Authorization": f"Basic {TOKEN}"},
        {"Authorization": TOKEN},
    ],
)
def test_token_required(env: dict[str, Any], headers: dict[str, str]) -> None:
    url = env["server"].url
    for method, path, body in (
        ("GET", "/v1/jobs", None),
        ("GET", f"/v1/jobs/{env['job']['id']}", None),
        ("GET", f"/v1/jobs/{env['job']['id']}/plan.json", None),
        ("POST", "/v1/missions", _mission()),
        ("POST", "/v1/trajectory", b"{}"),
        ("POST", "/v1/route", b"{}"),
        ("POST", "/v1/check", _mission()),
        ("GET", "/v1/models/auger_arm", None),
        ("DELETE", f"/v1/jobs/{env['job']['id']}", None),
        ("GET", "/v1/nonexistent", None),
    ):
        r = httpx.request(method, url + path, content=body, headers=headers, timeout=30)
        assert r.status_code == 401, (method, path, r.status_code)
        assert r.headers["www-authenticate"].startswith("Bearer")
        assert "error" in r.json()
    # the job was not cancelled by the refused DELETE
    assert env["client"].get(f"/v1/jobs/{env['job']['id']}").json()["state"] != "cancelled"


# --------------------------------------------------------------------------- the same answers


def test_mission_plan_equals_cli(env: dict[str, Any]) -> None:
    client = env["client"]
    job = wait_job(client, env["job"]["id"], 600)
    assert job["state"] == "done", job
    assert job["feasible"] is True and job["attempts"] == 1
    _, err = env["cli"].communicate(timeout=600)
    assert env["cli"].returncode == 0, err
    http_plan = client.get(f"/v1/jobs/{job['id']}/plan.json").json()
    cli_plan = json.loads((env["cli_out"] / "plan.json").read_text())
    assert comparable_plan(http_plan) == comparable_plan(cli_plan)
    assert job["total_duration_s"] == pytest.approx(cli_plan["total_duration_s"])
    # the other outputs
    names = client.get(f"/v1/jobs/{job['id']}/trajectories/").json()["trajectories"]
    assert sorted(names) == sorted(p.name for p in (env["cli_out"] / "trajectories").iterdir())
    csv = client.get(f"/v1/jobs/{job['id']}/trajectories/{names[-1]}")
    assert csv.status_code == 200
    assert csv.content == (env["cli_out"] / "trajectories" / names[-1]).read_bytes()
    report = client.get(f"/v1/jobs/{job['id']}/report.html")
    assert report.status_code == 200 and "<html" in report.text.lower()
    geo = client.get(f"/v1/jobs/{job['id']}/plan.geojson").json()
    kinds = [f["properties"]["layer"] for f in geo["features"]]  # planner.gis layers
    assert kinds.count("sample") == 9 and kinds.count("leg") == len(cli_plan["legs"])
    # an identical document is answered from the stored result
    again = client.post("/v1/missions", content=_mission(), headers=YAML)
    assert again.status_code == 200 and again.json()["reused"] is True
    assert again.json()["id"] == job["id"]
    ids = [j["id"] for j in client.get("/v1/jobs").json()["jobs"]]
    assert ids.count(job["id"]) == 1
    # finished: cancelling is a conflict
    assert client.delete(f"/v1/jobs/{job['id']}").status_code == 409


def test_trajectory_equals_library(env: dict[str, Any]) -> None:
    from planner.machines import load_arm
    from planner.trajectory.request import answer_move

    body = {"robot": "auger_arm", "from": "0.1,0.1,0", "to": [0.2, 0.15, 1.0]}
    r = env["client"].post("/v1/trajectory", json=body)
    assert r.status_code == 200, r.text
    doc = r.json()
    ref = answer_move(load_arm("auger_arm"), [0.1, 0.1, 0.0], [0.2, 0.15, 1.0]).document
    ref = json.loads(write_json(ref, None))
    clock = {"compute_time_s", "verify_time_s", "path"}
    assert {k: v for k, v in doc.items() if k not in clock | {"trajectory"}} == {
        k: v for k, v in ref.items() if k not in clock
    }
    tr = doc["trajectory"]
    assert len(tr["time_s"]) == doc["samples"] and len(tr["q"][0]) == 3
    assert tr["q"][0] == pytest.approx(doc["q_start"]) and tr["q"][-1] == pytest.approx(
        doc["q_end"]
    )
    # a goal out of reach is an answer, not an HTTP error; a bad request is 422 / 400
    far = env["client"].post(
        "/v1/trajectory", json={**body, "to": None, "to_tool": [9.0, 9.0, 9.0], "samples": False}
    )
    assert far.status_code in (200, 422) and "Traceback" not in far.text
    assert env["client"].post("/v1/trajectory", json={**body, "to": [1, 2]}).status_code == 422
    assert env["client"].post("/v1/trajectory", json={**body, "grid_points": 2}).status_code == 422
    bad = env["client"].post("/v1/trajectory", json={**body, "robot": "no_such_arm"})
    assert bad.status_code == 422 and "no_such_arm" in bad.json()["error"]


def test_route_equals_library(env: dict[str, Any]) -> None:
    from planner.machines import load_vehicle
    from planner.routing.route import GeoPose, plan_route, prepare_site
    from planner.routing.site import load_site

    a, b = (-119.6271752, 46.5538615, 90.0), (-119.6262, 46.55455, 45.0)
    body = {
        "site": "sites/hanford_200w.geojson",
        "terrain": "sites/hanford_200w_dem.asc",
        "from": list(a),
        "to": ",".join(map(str, b)),
        "iterations": 300,
        "time_budget_s": 60,
    }
    r = env["client"].post("/v1/route", json=body)
    assert r.status_code == 200, r.text
    ctx = prepare_site(
        load_site(env["root"] / body["site"]), terrain_path=env["root"] / body["terrain"]
    )
    ref = plan_route(
        ctx,
        GeoPose(*a),
        GeoPose(*b),
        load_vehicle("guide_vehicle"),
        max_iterations=300,
        time_budget_s=60,
    ).to_json()
    ref = json.loads(write_json(ref, None))
    clock = {"compute_time_s", "first_solution_s"}
    got = r.json()
    assert got["stopped_by"] == "iterations" or got["stopped_by"] == ref["stopped_by"]
    assert {k: v for k, v in got.items() if k not in clock} == {
        k: v for k, v in ref.items() if k not in clock
    }


def test_check_and_models(env: dict[str, Any]) -> None:
    c = env["client"]
    r = c.post("/v1/check", content=_mission(), headers=YAML)
    assert r.status_code == 200, r.text
    assert r.json()["valid"] is True and r.json()["points"] == 9
    m = c.get("/v1/models/auger_arm")
    assert m.status_code == 200 and m.json()["name"] == "auger_arm"
    assert "joints" in m.json()
    assert c.get("/v1/models/guide_vehicle").json()["kind"] == "vehicle"
    assert c.get("/v1/models/auger_arm?full=true").json()["joints"][0]["motor"]
    assert c.get("/v1/models/no_such_model").status_code == 404
    # the site map and the DEM inline, instead of paths: the same answer
    sites = MISSIONS / "sites"
    inline = _mission(
        **{
            "site.map": json.loads((sites / "hanford_200w.geojson").read_text()),
            "site.terrain": {
                "esri_ascii": (sites / "hanford_200w_dem.asc").read_text(),
                "prj": (sites / "hanford_200w_dem.prj").read_text(),
            },
        }
    )
    r2 = c.post("/v1/check", content=inline, headers=YAML)
    assert r2.status_code == 200, r2.text
    assert r2.json() == r.json()


# --------------------------------------------------------------------------- bad input


def test_bad_documents(env: dict[str, Any]) -> None:
    c = env["client"]
    r = c.post("/v1/missions", content=b"name: [unclosed\n", headers=YAML)
    assert r.status_code == 400 and "line" in r.json()["error"]
    r = c.post("/v1/missions", content=b"- a list\n", headers=YAML)
    assert r.status_code == 400
    r = c.post("/v1/missions", content=b"{not json", headers={"content-type": "application/json"})
    assert r.status_code == 400
    r = c.post("/v1/missions", content=_mission(colour="blue"))
    assert r.status_code == 422 and "colour" in r.json()["error"]
    r = c.post("/v1/missions", content=_mission(**{"points": "none"}))
    assert r.status_code == 422 and "points" in r.json()["error"]
    # unsafe YAML tags are refused, never constructed
    marker = env["outside"] / "made_by_yaml"
    evil = f'name: !!python/object/apply:os.system ["touch {marker}"]\n'.encode()
    r = c.post("/v1/missions", content=evil, headers=YAML)
    assert r.status_code == 400 and not marker.exists()
    for r in (c.get("/v1/jobs/" + "0" * 32), c.get("/v1/jobs/nope"), c.delete("/v1/jobs/nope")):
        assert r.status_code == 404
    r = c.get(f"/v1/jobs/{env['job']['id']}/trajectories/..%2F..%2Finput%2Fmission.yaml")
    assert r.status_code in (400, 404)
    for r in (c.post("/v1/trajectory", content=b"{]"), c.post("/v1/route", json={"x": 1})):
        assert r.status_code == 422 and "Traceback" not in r.text


@pytest.mark.parametrize(
    "where",
    [
        "../outside/secret.geojson",
        "ABS",
        "link.geojson",
        "sites_out/secret.geojson",
        "../outside/pipe.geojson",
        "ABSPIPE",
        "pipe_link.geojson",
        "sites/../link.geojson",
        "inside_pipe.geojson",
    ],
)
def test_paths_confined(env: dict[str, Any], where: str) -> None:
    outside: Path = env["outside"]
    path = {"ABS": str(outside / "secret.geojson"), "ABSPIPE": str(outside / "pipe.geojson")}.get(
        where, where
    )
    c = env["client"]
    n_jobs = len(c.get("/v1/jobs").json()["jobs"])
    answers = [
        c.post("/v1/missions", content=_mission(**{"site.map": path}), headers=YAML, timeout=20),
        c.post(
            "/v1/missions", content=_mission(**{"site.terrain": path}), headers=YAML, timeout=20
        ),
        c.post("/v1/check", content=_mission(**{"machines.arm": path}), headers=YAML, timeout=20),
        c.post("/v1/route", json={"site": path, "from": [0, 0, 0], "to": [0, 0, 0]}, timeout=20),
        c.post(
            "/v1/trajectory", json={"robot": path, "from": [0, 0, 0], "to": [0, 0, 0]}, timeout=20
        ),
    ]
    for r in answers:
        assert r.status_code == 400, (where, r.status_code, r.text)
        assert "refused" in r.json()["error"]
        assert "SECRET" not in r.text and "FeatureCollection" not in r.text
    assert len(c.get("/v1/jobs").json()["jobs"]) == n_jobs  # nothing accepted
    assert _no_reader(outside / "pipe.geojson") and _no_reader(env["root"] / "inside_pipe.geojson")


def test_model_path_outside(env: dict[str, Any]) -> None:
    c = env["client"]
    for name in ("..%2Foutside%2Fsecret_arm.yaml", "sites_out/secret_arm.yaml"):
        r = c.get(f"/v1/models/{name}")
        assert r.status_code in (400, 404) and "SECRET" not in r.text


def test_body_limit(env: dict[str, Any]) -> None:
    c = env["client"]
    big = b"# padding\n" * 1_100_000  # 11 MB
    r = c.post("/v1/missions", content=big, headers=YAML)
    assert r.status_code == 413
    assert "larger than" in r.json()["error"]

    def chunks() -> Iterator[bytes]:  # no Content-Length: measured while it streams
        for _ in range(110):
            yield b"#" * 100_000 + b"\n"

    r = c.post("/v1/trajectory", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413


def test_no_cors_by_default(env: dict[str, Any]) -> None:
    c = env["client"]
    r = c.options(
        "/v1/jobs",
        headers={"Origin": "http://evil.example", "Access-Control-Request-Method": "GET"},
    )
    assert "access-control-allow-origin" not in r.headers
    r = c.get("/v1/jobs", headers={"Origin": "http://evil.example"})
    assert "access-control-allow-origin" not in r.headers


def test_cancel_a_running_job(env: dict[str, Any]) -> None:
    c = env["client"]
    r = c.post("/v1/missions", content=_mission(**{"planning.seed": 7}), headers=YAML)
    assert r.status_code == 202, r.text
    jid = r.json()["id"]
    d = c.delete(f"/v1/jobs/{jid}")
    assert d.status_code == 200 and d.json()["state"] == "cancelled"
    assert wait_job(c, jid, 30)["state"] == "cancelled"
    assert c.get(f"/v1/jobs/{jid}/plan.json").status_code == 409
    assert c.delete(f"/v1/jobs/{jid}").status_code == 409


def test_concurrent_trajectories(env: dict[str, Any]) -> None:
    c = env["client"]
    errors: list[str] = []

    def one(k: int) -> None:
        body = {
            "robot": "auger_arm",
            "from": [0.1, 0.1, 0.0],
            "to": [0.2, 0.12 + 0.002 * k, 1.0],
            "samples": False,
            "verify": False,
        }
        r = c.post("/v1/trajectory", json=body)
        if r.status_code != 200 or not r.json()["feasible"]:
            errors.append(f"{r.status_code} {r.text[:200]}")

    threads = [threading.Thread(target=one, args=(k,)) for k in range(12)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=300)
    assert not errors
