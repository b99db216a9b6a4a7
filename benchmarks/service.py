"""``planner serve`` under load: warm ``/v1/trajectory`` latency against the same call in this
process, then 50 concurrent trajectory requests while 5 missions run.

Baseline: the library call the endpoint makes (``planner.trajectory.request.answer_move`` and
the CLI's JSON writer), warm, in this process. The server is a real ``planner serve`` on
127.0.0.1 (a free port); all traffic is loopback, every loop is bounded. Prints p50 / p95
latencies, the service's overhead over the baseline, and the errors (expected: zero).

    python benchmarks/service.py            # 5 small missions (3 samples each)
    python benchmarks/service.py --full     # 5 copies of the bundled 9-sample mission
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
MISSIONS = REPO / "missions"
TOKEN = "benchmark-token-0123456789"
MOVES = [([0.1, 0.1, 0.0], [0.2, 0.12 + 0.004 * k, 1.0 + 0.05 * k]) for k in range(10)]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _pct(xs: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(xs), q))


def _mission(seed: int, full: bool) -> bytes:
    doc = yaml.safe_load((MISSIONS / "auger_3x3.yaml").read_text())
    if not full:
        doc["points"] = doc["points"][:3]
    doc["name"] = f"bench_seed{seed}"
    doc["planning"] = {"seed": seed}
    return yaml.safe_dump(doc).encode()


def baseline_call() -> Any:
    """The call the endpoint makes, in this process: ``k -> seconds`` (warmed up once)."""
    import planner.batch.warm  # noqa: F401  (the same warm-up as the server's workers)
    from planner.cli.common import write_json
    from planner.machines import load_arm
    from planner.trajectory.request import answer_move

    arm = load_arm("auger_arm")

    def call(k: int) -> float:
        q0, q1 = MOVES[k % len(MOVES)]
        t = time.perf_counter()
        ans = answer_move(arm, q0, q1)
        write_json(ans.document, None)
        return time.perf_counter() - t

    call(0)
    return call


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--full", action="store_true", help="the bundled 9-sample mission")
    ap.add_argument("--sequential", type=int, default=30, help="warm sequential requests")
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="planner-bench-service-"))
    (tmp / "data").mkdir()
    shutil.copytree(MISSIONS / "sites", tmp / "data" / "sites")
    (tmp / "token").write_text(TOKEN)
    port = _free_port()
    url = f"http://127.0.0.1:{port}"
    cmd = [
        sys.executable, "-m", "planner.cli.main", "serve", "--port", str(port),
        "--data-root", str(tmp / "data"), "--state", str(tmp / "state"),
        "--token-file", str(tmp / "token"), "--workers", "2", "--sync-workers", "2",
        "--log-level", "warning",
    ]  # fmt: skip
    t_start = time.perf_counter()
    log = (tmp / "server.log").open("wb")
    proc = subprocess.Popen(
        cmd, env={**os.environ, "PYTHONPATH": str(REPO)}, stdout=log, stderr=subprocess.STDOUT
    )
    errors: list[str] = []
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            try:
                if httpx.get(f"{url}/healthz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.2)
        else:
            print("server did not start", (tmp / "server.log").read_text()[-2000:])
            return 1
        print(f"server up (workers warm) in {time.perf_counter() - t_start:.1f} s")
        headers = {"Authorization": f"Bearer {TOKEN}"}
        with httpx.Client(base_url=url, headers=headers, timeout=300) as c:
            timing: dict[bool, list[tuple[float, float]]] = {}

            def move(k: int, samples: bool = True) -> float:
                q0, q1 = MOVES[k % len(MOVES)]
                body = {"robot": "auger_arm", "from": q0, "to": q1, "samples": samples}
                t = time.perf_counter()
                r = c.post("/v1/trajectory", json=body)
                dt = time.perf_counter() - t
                if r.status_code != 200 or not r.json().get("feasible"):
                    errors.append(f"trajectory {k}: {r.status_code} {r.text[:200]}")
                # Server-Timing: plan;dur=<worker ms>, server;dur=<server ms>
                parts = dict(
                    p.strip().split(";dur=") for p in r.headers["server-timing"].split(",")
                )
                timing.setdefault(samples, []).append(
                    (float(parts["plan"]) / 1e3, float(parts["server"]) / 1e3)
                )
                return dt

            for k in range(3):  # the first request of each worker
                move(k)
            base_call = baseline_call()
            # interleaved, so that both see the same load on the machine
            seq, seq_ns, base = [], [], []
            for k in range(args.sequential):
                seq.append(move(k))
                seq_ns.append(move(k, samples=False))
                base.append(base_call(k))
            b50, s50, n50 = (
                statistics.median(base),
                statistics.median(seq),
                statistics.median(seq_ns),
            )
            print(
                f"warm /v1/trajectory, one at a time ({args.sequential}): median "
                f"{1e3 * s50:.1f} ms with the 1 kHz samples, {1e3 * n50:.1f} ms without; "
                f"p95 {1e3 * _pct(seq, 95):.1f} ms"
            )
            for smp in (True, False):
                tw = statistics.median(t[0] for t in timing[smp][3:])
                ts = statistics.median(t[1] for t in timing[smp][3:])
                print(
                    f"  {'with' if smp else 'without'} samples: in the worker {1e3 * tw:.1f} ms, "
                    f"in the server {1e3 * ts:.1f} ms (Server-Timing medians)"
                )
            print(
                f"baseline, the same call in this process: median {1e3 * b50:.1f} ms; "
                f"service/baseline {s50 / b50:.2f}x (overhead {1e3 * (s50 - b50):+.1f} ms)"
            )

            # 5 missions at once, then 50 concurrent trajectory requests while they run
            t_m = time.perf_counter()
            jobs = []
            for seed in range(5):
                r = c.post(
                    "/v1/missions?reuse=false",
                    content=_mission(100 + seed, args.full),
                    headers={"content-type": "application/x-yaml"},
                )
                if r.status_code != 202:
                    errors.append(f"mission {seed}: {r.status_code} {r.text[:200]}")
                else:
                    jobs.append(r.json()["id"])
            lat: list[float] = [0.0] * 50
            barrier = threading.Barrier(50)

            def worker(k: int) -> None:
                with httpx.Client(base_url=url, headers=headers, timeout=300) as ck:
                    q0, q1 = MOVES[k % len(MOVES)]
                    body = {"robot": "auger_arm", "from": q0, "to": q1}
                    barrier.wait(timeout=60)
                    t = time.perf_counter()
                    r = ck.post("/v1/trajectory", json=body)
                    lat[k] = time.perf_counter() - t
                    if r.status_code != 200 or not r.json().get("feasible"):
                        errors.append(f"concurrent {k}: {r.status_code} {r.text[:200]}")

            threads = [threading.Thread(target=worker, args=(k,)) for k in range(50)]
            t_c = time.perf_counter()
            for th in threads:
                th.start()
            for th in threads:
                th.join(timeout=600)
            wall = time.perf_counter() - t_c
            print(
                f"50 concurrent /v1/trajectory with 5 missions running: p50 "
                f"{1e3 * _pct(lat, 50):.0f} ms, p95 {1e3 * _pct(lat, 95):.0f} ms, max "
                f"{1e3 * max(lat):.0f} ms; all answered in {wall:.2f} s "
                f"({50 / wall:.1f} moves/s on {os.cpu_count()} cores)"
            )
            deadline = time.monotonic() + 1800
            states: dict[str, dict[str, Any]] = {}
            while time.monotonic() < deadline and len(states) < len(jobs):
                for jid in jobs:
                    if jid not in states:
                        j = c.get(f"/v1/jobs/{jid}").json()
                        if j["state"] in ("done", "failed", "cancelled"):
                            states[jid] = j
                time.sleep(0.5)
            for jid in jobs:
                j = states.get(jid)
                if j is None or j["state"] != "done":
                    errors.append(f"mission job {jid}: {j}")
            spans = [j["finished_s"] - j["started_s"] for j in states.values() if j["started_s"]]
            print(
                f"5 missions ({'9' if args.full else '3'} samples each, 2 at a time): all "
                f"finished in {time.perf_counter() - t_m:.1f} s; per job median "
                f"{statistics.median(spans) if spans else float('nan'):.1f} s"
            )
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=30)
        log.close()
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"errors: {len(errors)}")
    for e in errors[:10]:
        print("  ", e)
    return 1 if errors else 0


if __name__ == "__main__":
    raise SystemExit(main())
