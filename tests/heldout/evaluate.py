"""Run ``planner discrepancy`` on a held-out data set and judge its answer against the truth.

The tool is run as a user runs it (the CLI, in a child process, on the description file only);
the truth file is read here, never by the tool.

Judgement (the issue's acceptance, "Held-out logs"):

- the named effect is the hidden one, or one of the answers the data cannot tell apart from it
  (``truth["accepted"]``, justified in README.md, "Equivalences");
- a named physical effect at least halves the test gap: ``gap_after ≤ 0.5·gap_before``;
- ``none`` comes only at the noise floor: ``gap_before ≤ FLOOR_FACTOR·noise_floor``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["FLOOR_FACTOR", "REQUIRED_KEYS", "Judgement", "Outcome", "judge", "run_discrepancy"]

REQUIRED_KEYS = (
    "missing_effect",
    "verdict",
    "noise_floor",
    "gap_before",
    "gap_after",
    "test_runs",
    "per_run",
)
FLOOR_FACTOR = 2.0  # "at the noise floor": assumed, room for the tool's own floor estimate
HALVES = 0.5


@dataclass(frozen=True)
class Outcome:
    """What the CLI did: its exit code, its JSON (or None), its stderr tail, wall time (s)."""

    returncode: int
    result: dict[str, object] | None
    stderr: str
    seconds: float


@dataclass(frozen=True)
class Judgement:
    """The verdict on one case: each check and a one-line reason when one fails."""

    named: str
    named_ok: bool
    gap_ok: bool
    floor_ok: bool
    reason: str

    @property
    def ok(self) -> bool:
        return self.named_ok and self.gap_ok and self.floor_ok


def run_discrepancy(
    description: Path,
    json_out: Path,
    repo: Path,
    python: str | None = None,
    timeout_s: float = 900.0,
) -> Outcome:
    """``planner discrepancy DESCRIPTION --json OUT`` with ``repo`` first on the path."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(repo) + (
        os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else ""
    )
    cmd = [
        python or sys.executable,
        "-m",
        "planner.cli.main",
        "discrepancy",
        str(description.resolve()),
        "--json",
        str(json_out.resolve()),
    ]
    t0 = time.perf_counter()
    try:
        # cwd = repo: ``python -m`` puts the working directory first on the path
        proc = subprocess.run(
            cmd, env=env, cwd=repo, capture_output=True, text=True, timeout=timeout_s, check=False
        )
    except subprocess.TimeoutExpired:
        return Outcome(-1, None, f"timed out after {timeout_s:.0f} s", time.perf_counter() - t0)
    dt = time.perf_counter() - t0
    result = None
    if proc.returncode == 0 and json_out.is_file():
        try:
            result = json.loads(json_out.read_text(encoding="utf-8"))
        except json.JSONDecodeError:
            result = None
    tail = (proc.stderr or proc.stdout or "").strip().splitlines()[-3:]
    return Outcome(proc.returncode, result, " | ".join(tail), dt)


def _num(x: object) -> float:
    return float(x) if isinstance(x, int | float) else float("nan")


def judge(truth: dict[str, object], outcome: Outcome) -> Judgement:
    """Judge one CLI outcome against its truth file (see the module doc)."""
    if outcome.result is None:
        return Judgement(
            "(error)", False, False, False, f"exit {outcome.returncode}: {outcome.stderr}"
        )
    res = outcome.result
    missing = [k for k in REQUIRED_KEYS if k not in res]
    named = str(res.get("missing_effect", "(none given)"))
    accepted = [str(a) for a in truth["accepted"]]  # type: ignore[union-attr]
    named_ok = named in accepted
    before, after, floor = (
        _num(res.get("gap_before")),
        _num(res.get("gap_after")),
        _num(res.get("noise_floor")),
    )
    reasons = []
    if missing:
        reasons.append(f"JSON lacks {missing}")
    if not named_ok:
        reasons.append(f"named {named}, hidden {truth['effect']} (accepted {accepted})")
    if named in ("none", "unexplained"):
        gap_ok = named == "none"  # nothing named: nothing to halve; 'unexplained' is a miss here
    else:
        gap_ok = after <= HALVES * before
        if not gap_ok:
            reasons.append(
                f"gap {before:.3g} → {after:.3g} (ratio {after / before if before else 0:.2f}"
                f" > {HALVES})"
            )
    floor_ok = True
    if named == "none":
        floor_ok = before <= FLOOR_FACTOR * floor
        if not floor_ok:
            reasons.append(
                f"none with gap_before {before:.3g} > {FLOOR_FACTOR}×noise_floor {floor:.3g}"
            )
    if missing:
        floor_ok = False
    return Judgement(named, named_ok, gap_ok, floor_ok, "; ".join(reasons))
