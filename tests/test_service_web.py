"""The web page at ``/`` in headless Chromium, driven over the DevTools protocol on a pipe
(``--remote-debugging-pipe``: no extra package, no network): paste the bundled mission, submit
it, see the job finish, open its report."""

from __future__ import annotations

import base64
import contextlib
import json
import os
import select
import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from service_support import MISSIONS, Server

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

pytestmark = pytest.mark.skipif(
    CHROMIUM is None,
    reason="Chromium is not installed: apt-get update && apt-get install -y chromium",
)


class Browser:
    """Headless Chromium with the DevTools protocol on fds 3 (commands in) and 4 (out)."""

    def __init__(self, profile: Path) -> None:
        to_r, self._to_w = os.pipe()
        self._from_r, from_w = os.pipe()

        def fds() -> None:  # in the child: the protocol expects fds 3 and 4
            a, b = os.dup(to_r), os.dup(from_w)
            os.dup2(a, 3)
            os.dup2(b, 4)

        assert CHROMIUM is not None
        self.proc = subprocess.Popen(
            [
                CHROMIUM,
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--disable-dev-shm-usage",
                f"--user-data-dir={profile}",
                "--remote-debugging-pipe",
                "about:blank",
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            close_fds=False,
            preexec_fn=fds,
        )
        os.close(to_r)
        os.close(from_w)
        self._buf = b""
        self._id = 0
        self.session = ""

    def send(
        self, method: str, params: dict[str, Any] | None = None, timeout_s: float = 60.0
    ) -> Any:
        self._id += 1
        msg: dict[str, Any] = {"id": self._id, "method": method, "params": params or {}}
        if self.session:
            msg["sessionId"] = self.session
        os.write(self._to_w, json.dumps(msg).encode() + b"\0")
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            while b"\0" in self._buf:
                raw, self._buf = self._buf.split(b"\0", 1)
                reply = json.loads(raw)
                if reply.get("id") == self._id:
                    if "error" in reply:
                        raise RuntimeError(f"{method}: {reply['error']}")
                    return reply.get("result", {})
            ready, _, _ = select.select([self._from_r], [], [], 0.5)
            if ready:
                chunk = os.read(self._from_r, 1 << 16)
                if not chunk:
                    raise RuntimeError("Chromium closed the DevTools pipe")
                self._buf += chunk
        raise TimeoutError(f"{method}: no answer in {timeout_s} s")

    def eval(self, expression: str, timeout_s: float = 60.0) -> Any:
        r = self.send(
            "Runtime.evaluate",
            {"expression": expression, "awaitPromise": True, "returnByValue": True},
            timeout_s,
        )
        if "exceptionDetails" in r:
            raise RuntimeError(f"page error: {r['exceptionDetails']}")
        return r["result"].get("value")

    def wait(self, expression: str, timeout_s: float) -> Any:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            v = self.eval(expression)
            if v:
                return v
            time.sleep(0.3)
        raise AssertionError(f"not true in {timeout_s} s: {expression}")

    def close(self) -> None:
        with contextlib.suppress(RuntimeError, TimeoutError, OSError):
            self.send("Browser.close", timeout_s=10)
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10)
        os.close(self._to_w)
        os.close(self._from_r)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    base = tmp_path_factory.mktemp("web")
    root = base / "data"
    shutil.copytree(MISSIONS / "sites", root / "sites")
    s = Server(base, root, base / "state").start()
    yield s
    s.stop()


def test_web_page_submit_watch_open_report(server: Server, tmp_path: Path) -> None:
    b = Browser(tmp_path / "profile")
    try:
        target = next(t for t in b.send("Target.getTargets")["targetInfos"] if t["type"] == "page")
        b.session = b.send(
            "Target.attachToTarget", {"targetId": target["targetId"], "flatten": True}
        )["sessionId"]
        b.send("Page.enable")
        b.send("Runtime.enable")
        b.send("Page.navigate", {"url": server.url + "/"})
        b.wait("document.readyState === 'complete' && !!document.getElementById('submit')", 60)
        assert b.eval("document.title").startswith("planner")
        # without the token the page says it cannot list the jobs
        b.wait("document.getElementById('refreshed').textContent.includes('cannot')", 30)
        token = json.dumps(server.token)
        b.eval(
            f"const t = document.getElementById('token'); t.value = {token};"
            "t.dispatchEvent(new Event('change')); true"
        )
        mission = json.dumps((MISSIONS / "auger_3x3.yaml").read_text())
        b.eval(f"document.getElementById('mission').value = {mission}; true")
        b.eval("document.getElementById('submit').click(); true")
        b.wait("document.getElementById('message').textContent.includes('accepted as job')", 60)
        state = b.wait(
            "(() => { const r = document.querySelector('#jobs tbody tr');"
            " return r && ['done', 'failed', 'cancelled'].includes(r.dataset.state)"
            " ? r.dataset.state : ''; })()",
            600,
        )
        assert state == "done"
        assert "feasible" in b.eval("document.querySelector('#jobs tbody tr').textContent")
        b.eval(
            "[...document.querySelectorAll('#jobs tbody tr button')]"
            ".find(x => x.textContent === 'report').click(); true"
        )
        b.wait(
            "!document.getElementById('report-box').hidden &&"
            " document.getElementById('report').src.startsWith('blob:')",
            60,
        )
        text = b.eval("fetch(document.getElementById('report').src).then(r => r.text())")
        assert "<html" in text.lower() and "hanford_200w_auger_3x3" in text
        # the report was loaded into the page's frame (its load event fired)
        job_id = b.eval("document.querySelector('#jobs tbody tr').dataset.id")
        b.wait(f"document.getElementById('report').dataset.loaded === {json.dumps(job_id)}", 60)
        shot = b.send("Page.captureScreenshot", {"format": "png"})["data"]
        (tmp_path / "page.png").write_bytes(base64.b64decode(shot))  # to look at, when needed
        assert (tmp_path / "page.png").stat().st_size > 1000
    finally:
        b.close()
