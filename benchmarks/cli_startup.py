"""CLI start-up: wall time of ``planner --help`` and ``planner check missions/auger_3x3.yaml``
as a user's shell runs them (a fresh interpreter each time), median of N, against a bare
``python -c pass`` and ``python -c "import typer"`` run in the same session.

    python benchmarks/cli_startup.py [--runs N]

The target is ≤ 0.5 s for ``--help`` (issue 14). ``check`` loads and validates the mission,
which imports the mission stage: its time is printed beside, with the import share measured by
``-X importtime`` (the top imports are listed, to show where the rest goes).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}


def wall(cmd: list[str], runs: int) -> tuple[float, float, float]:
    """(median, min, max) wall time of ``runs`` runs of ``cmd``, s (output discarded)."""
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        res = subprocess.run(cmd, cwd=ROOT, env=ENV, capture_output=True)
        times.append(time.perf_counter() - t0)
        if res.returncode not in (0, 1):
            raise SystemExit(f"{' '.join(cmd)} failed: {res.stderr.decode()[-500:]}")
    return statistics.median(times), min(times), max(times)


def import_breakdown(args: list[str], top: int = 6) -> tuple[float, list[tuple[float, str]]]:
    """Total import time and the ``top`` heaviest top-level imports of one run, s."""
    res = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "planner.cli.main", *args],
        cwd=ROOT, env=ENV, capture_output=True, text=True,
    )  # fmt: skip
    rows = []
    for line in res.stderr.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        parts = line.split("|")
        try:
            cum = int(parts[1]) * 1e-6
        except ValueError:
            continue
        name = parts[2]
        if not name.startswith("  "):  # top level: no indentation beyond one space
            rows.append((cum, name.strip()))
    rows.sort(reverse=True)
    return sum(c for c, _ in rows), rows[:top]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    a = ap.parse_args()
    py = sys.executable
    cases = [
        ("python -c pass (baseline)", [py, "-c", "pass"]),
        ("python -c 'import typer'", [py, "-c", "import typer"]),
        ("planner --help", [py, "-m", "planner.cli.main", "--help"]),
        ("planner check missions/auger_3x3.yaml",
         [py, "-m", "planner.cli.main", "check", "missions/auger_3x3.yaml"]),
    ]  # fmt: skip
    for _name, cmd in cases:  # warm the OS file cache once, as a user's second run would be
        subprocess.run(cmd, cwd=ROOT, env=ENV, capture_output=True)
    base = None
    print(f"CLI start-up, median of {a.runs} fresh processes (min-max), this machine now:")
    for name, cmd in cases:
        med, lo, hi = wall(cmd, a.runs)
        base = med if base is None else base
        print(f"  {name:42s} {med:6.3f} s ({lo:.3f}-{hi:.3f})  {med / base:5.1f}x baseline")
    for label, args in (("--help", ["--help"]), ("check", ["check", "missions/auger_3x3.yaml"])):
        total, rows = import_breakdown(args)
        heavy = ", ".join(f"{n} {c:.2f} s" for c, n in rows)
        print(f"  imports of {label}: {total:.2f} s; heaviest: {heavy}")


if __name__ == "__main__":
    main()
