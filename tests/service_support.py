"""A real ``planner serve`` for the service tests: uvicorn in a subprocess on 127.0.0.1 with a
free port, called with httpx. Every wait is bounded; all traffic goes to loopback."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx

REPO = Path(__file__).resolve().parents[1]
MISSIONS = REPO / "missions"
TOKEN = "test-token-0123456789abcdef"


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Server:
    """One ``planner serve`` process."""

    def __init__(
        self,
        workdir: Path,
        data_root: Path,
        state: Path,
        token: str | None = TOKEN,
        extra: list[str] | None = None,
    ) -> None:
        self.workdir = workdir
        self.data_root = data_root
        self.state = state
        self.token = token
        self.extra = extra or []
        self.port = 0
        self.proc: subprocess.Popen[bytes] | None = None
        self.log = workdir / "server.log"

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout_s: float = 180.0) -> Server:
        self.port = free_port()
        args = [
            sys.executable,
            "-m",
            "planner.cli.main",
            "serve",
            "--port",
            str(self.port),
            "--data-root",
            str(self.data_root),
            "--state",
            str(self.state),
            *self.extra,
        ]
        if self.token is not None:
            tf = self.workdir / "token"
            tf.write_text(self.token + "\n")
            args += ["--token-file", str(tf)]
        env = {**os.environ, "PYTHONPATH": str(REPO)}
        with self.log.open("ab") as log:
            self.proc = subprocess.Popen(
                args, cwd=self.workdir, env=env, stdout=log, stderr=subprocess.STDOUT
            )
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited: {self.log.read_text()[-3000:]}")
            try:
                r = httpx.get(f"{self.url}/healthz", timeout=1.0)
                if r.status_code == 200 and r.json().get("status") == "ok":
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        self.stop()
        raise RuntimeError(f"server did not start in {timeout_s} s: {self.log.read_text()[-3000:]}")

    def client(self, token: str | None = "default", timeout_s: float = 120.0) -> httpx.Client:
        tok = self.token if token == "default" else token
        headers = {"Authorization": f"Bearer {tok}"} if tok else {}
        return httpx.Client(base_url=self.url, headers=headers, timeout=timeout_s)

    def kill(self) -> None:
        """SIGKILL, as a crash would."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(timeout=30)

    def stop(self) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=30)


def wait_for(pred: Callable[[], Any], timeout_s: float, step_s: float = 0.2) -> Any:
    """``pred()``'s first truthy value, polled until ``timeout_s`` (then AssertionError)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        value = pred()
        if value:
            return value
        time.sleep(step_s)
    raise AssertionError(f"condition not met in {timeout_s} s")


def wait_job(client: httpx.Client, job_id: str, timeout_s: float = 300.0) -> dict[str, Any]:
    """The job once it has finished (done, failed or cancelled)."""

    def finished() -> dict[str, Any] | None:
        j: dict[str, Any] = client.get(f"/v1/jobs/{job_id}").json()
        return j if j["state"] in ("done", "failed", "cancelled") else None

    result: dict[str, Any] = wait_for(finished, timeout_s, 0.3)
    return result


def comparable_plan(doc: dict[str, Any]) -> dict[str, Any]:
    """plan.json without its wall-clock fields."""
    out = dict(doc)
    out.pop("stage_time_s", None)
    return out


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is dead for our purposes
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat.split(") ", 1)[1][0] != "Z"
    except OSError:
        return False
