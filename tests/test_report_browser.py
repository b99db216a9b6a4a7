"""report.html in a real browser: headless Chromium loads the report of the bundled mission and
the page itself reports (through a probe script added to a copy) that the map, the Gantt chart
and the motor plot are decoded, shown and not blank, and that nothing went to the console.

Needs Chromium (Debian: ``apt-get install chromium``); skips with that message without it.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

_BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def _browser() -> str | None:
    env = os.environ.get("PLANNER_CHROMIUM")
    if env:
        return env
    return next((p for p in (shutil.which(b) for b in _BROWSERS) if p), None)


BROWSER = _browser()
pytestmark = pytest.mark.skipif(
    BROWSER is None,
    reason="Chromium not found: install it (Debian/Ubuntu: sudo apt-get install chromium) or set "
    "PLANNER_CHROMIUM to the browser's path",
)

# Runs in the page: records errors and console.error, then on load writes what it sees into
# <pre id="planner-probe"> for --dump-dom. "drawn": the image has more than a few colours.
PROBE = """<script>
window.__errors = [];
window.addEventListener('error', e => window.__errors.push(String(e.message || e.type)), true);
const _ce = console.error;
console.error = (...a) => { window.__errors.push(a.join(' ')); _ce(...a); };
window.addEventListener('load', () => {
  const imgs = Array.from(document.images).map(i => {
    let colours = 0;
    try {
      const c = document.createElement('canvas');
      c.width = Math.min(i.naturalWidth, 400); c.height = Math.min(i.naturalHeight, 300);
      const g = c.getContext('2d'); g.drawImage(i, 0, 0, c.width, c.height);
      const d = g.getImageData(0, 0, c.width, c.height).data; const seen = new Set();
      for (let k = 0; k < d.length && seen.size < 64; k += 16)
        seen.add(d[k] << 16 | d[k + 1] << 8 | d[k + 2]);
      colours = seen.size;
    } catch (e) { window.__errors.push('probe: ' + e); }
    const r = i.getBoundingClientRect();
    return {alt: i.alt, decoded: i.complete && i.naturalWidth > 0, width: r.width,
            height: r.height, colours: colours};
  });
  const pre = document.createElement('pre'); pre.id = 'planner-probe';
  pre.textContent = JSON.stringify({imgs: imgs, errors: window.__errors,
    tables: document.querySelectorAll('table').length, title: document.title});
  document.body.appendChild(pre);
});
</script>"""


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plan") / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run(
        [sys.executable, "-m", "planner.cli.main", "plan", "missions/auger_3x3.yaml", "--out",
         str(out), "--no-progress"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    return out / "report.html"


def _render(page: Path, profile: Path) -> tuple[str, str]:
    assert BROWSER is not None
    cmd = [
        BROWSER,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
        "--enable-logging=stderr",
        "--v=0",
        "--virtual-time-budget=10000",
        "--dump-dom",
        page.as_uri(),
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    return res.stdout, res.stderr


def test_report_draws_map_gantt_and_motor_plot_without_console_errors(
    report: Path, tmp_path: Path
) -> None:
    html = report.read_text(encoding="utf-8")
    # Self-contained: nothing fetched from the network.
    assert not re.search(r"""(src|href)\s*=\s*['"]https?:""", html)
    page = tmp_path / "probe.html"
    page.write_text(html.replace("<head>", "<head>" + PROBE, 1), encoding="utf-8")
    dom, log = _render(page, tmp_path / "profile")
    m = re.search(r'<pre id="planner-probe">(.*?)</pre>', dom, re.S)
    assert m, "the probe did not run: " + dom[:500]
    seen = json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    assert seen["errors"] == []
    by_alt = {i["alt"]: i for i in seen["imgs"]}
    for alt in ("Map", "Timeline", "Joint voltages and currents"):
        img = by_alt.get(alt)
        assert img is not None, f"no {alt!r} image in the report: {sorted(by_alt)}"
        assert img["decoded"], f"{alt}: not decoded"
        assert img["width"] > 200 and img["height"] > 100, f"{alt}: not shown ({img})"
        assert img["colours"] > 8, f"{alt}: blank ({img['colours']} colours)"
    assert seen["tables"] >= 3
    # Chromium prints the page's console messages and failed loads on stderr.
    bad = [
        ln
        for ln in log.splitlines()
        if re.search(r"CONSOLE|Uncaught|net::ERR_|Not allowed to load", ln)
    ]
    assert bad == [], bad
