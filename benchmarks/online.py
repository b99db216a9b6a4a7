"""Benchmark of the 1 kHz online step (issue 16): ``OnlineMotion.step`` against raw ruckig.

For each arm, seeded random moves from moving states are run to the target at 1 kHz. The loop
feeds back a *measured* state: the last set point plus tracking error and sensor noise
(position: one encoder count of Gaussian error, quantised to the encoder; velocity and
acceleration: Gaussian, 0.5 % of the joint's limits), and, on 0.2 % of the steps, a disturbance
of 20 counts and 10 % of the velocity limit, beyond the tracking tolerance. Printed, as medians
of interleaved rounds in this process:

- ``OnlineMotion.step`` with that measured feedback (target: median ≤ 3 µs, p99 ≤ 20 µs), with
  the share of steps that re-planned, recovered, or re-derived the limits;
- the same in this thread's CPU time (``time.thread_time``, less the clock's own cost): the
  tail without the time other processes held the core, which on a shared machine sets the
  wall-clock p99;
- the same with exact feedback (the returned set point passed back);
- the same with ``resync_counts = resync_fraction = 0``: re-planning from every measured state;
- the baseline: raw ruckig (``Ruckig.update``) on the very states the wrapper was given,
  re-planning from each (what a loop that calls ruckig directly with its measurements does), and
  the continuing raw call (ruckig sampling its plan, the floor of any wrapper).

The measured-feedback loop also runs, interleaved in each round, on ``OnlineMotion`` as it was
at git revision ``--against`` (default :data:`BASELINE_REV`, the code before its output was
reused; its ``online*.py`` loaded from git beside the current ones): same seeds, so the same
states when the set points agree, which is printed (the largest difference between the two
runs' states; 0 means the same numerics).

Usage: ``python benchmarks/online.py [--rounds 5] [--moves 6] [--against REV|none]``.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import gc
import importlib.util
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from ruckig import InputParameter, OutputParameter, Ruckig

from planner.dynamics import ActuatorSet
from planner.machines.loader import load_arm
from planner.machines.schema import ArmModel
from planner.trajectory.online import OnlineMotion


@dataclass
class Run:
    """Step times (µs) of one configuration, and what the steps did."""

    times_us: list[float]
    # The states passed to each step, as numpy arrays (n,) in four lists: arrays are not
    # tracked by Python's cyclic GC, so recording them adds no collections to the timed calls
    # (a tuple of lists per step made the GC run every ~140 steps, inside the timed call).
    q: list[np.ndarray]
    qd: list[np.ndarray]
    qdd: list[np.ndarray]
    goal: list[np.ndarray]
    # What each step did (one of CATEGORIES), classified after the timed call from the output
    # and the public counters.
    kind: list[str] = field(default_factory=list)
    resyncs: int = 0
    recoveries: int = 0
    refreshes: int = 0
    steps: int = 0
    gc_collections: int = 0  # collections (any generation) during the run


# The steps of a run, by what they did: following the plan (the common case), re-planning
# from the measured state, deriving the next region's limits, applying them (ruckig
# re-plans), and the first step of a move (new target, limits, plan).
CATEGORIES = ("follow", "re-plan", "derive limits", "apply limits", "first of a move")


def _moves(arm: ArmModel, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    lo = np.maximum([j.lower.v for j in arm.joints], -6.0)
    hi = np.minimum([j.upper.v for j in arm.joints], 6.0)
    return [(rng.uniform(lo, hi), rng.uniform(lo, hi)) for _ in range(count)]


# The code the figures were first measured against in session 6: OnlineMotion before
# its output was reused (three new arrays per step), the default of --against.
BASELINE_REV = "dd9e0a0"


def online_at(rev: str) -> type[OnlineMotion]:
    """``OnlineMotion`` as it was at git revision ``rev``, imported beside the current one.

    Every ``planner/trajectory/online*.py`` of ``rev`` that differs from the current file is
    loaded under a private name (``_online_at_rev_<stem>``), the others' imports pointing
    at those; the identical ones (e.g. the compiled kernel) are the current modules.

    Raises:
        RuntimeError: no git, or ``rev`` is not in this clone.
    """
    root = Path(__file__).resolve().parent.parent
    pkg = "planner/trajectory"

    def git(*args: str) -> str:
        try:
            done = subprocess.run(
                ["git", *args], cwd=root, check=True, capture_output=True, text=True
            )
        except (OSError, subprocess.CalledProcessError) as exc:
            raise RuntimeError(f"git {' '.join(args)} failed: {exc}") from exc
        return done.stdout

    names = [
        Path(p).stem
        for p in git("ls-tree", "--name-only", f"{rev}:{pkg}").split()
        if p.startswith("online") and p.endswith(".py")
    ]
    sources = {stem: git("show", f"{rev}:{pkg}/{stem}.py") for stem in names}
    changed = {
        stem
        for stem, src in sources.items()
        if not (root / pkg / f"{stem}.py").is_file()
        or (root / pkg / f"{stem}.py").read_text() != src
    }
    changed.add("online")  # (always: the class to compare)
    tmp = Path(tempfile.mkdtemp(prefix="online_at_"))
    atexit.register(shutil.rmtree, tmp, True)  # our own copies, removed at exit
    sys.path.insert(0, str(tmp))
    for stem in changed:
        src = sources[stem]
        for other in changed:
            src = src.replace(
                f"from planner.trajectory import {other} as", f"import _online_at_rev_{other} as"
            ).replace(f"planner.trajectory.{other} ", f"_online_at_rev_{other} ")
        (tmp / f"_online_at_rev_{stem}.py").write_text(src)
    spec = importlib.util.spec_from_file_location(
        "_online_at_rev_online", tmp / "_online_at_rev_online.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["_online_at_rev_online"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    cls: type[OnlineMotion] = module.OnlineMotion
    return cls


def run_loop(
    arm: ArmModel,
    moves: list[tuple[np.ndarray, np.ndarray]],
    feedback: str,
    seed: int,
    max_steps: int = 20_000,
    motion: type[OnlineMotion] = OnlineMotion,
    cpu: bool = False,
    **kw: float,
) -> Run:
    """Every move to its target (at most ``max_steps`` steps each); ``feedback`` is "measured"
    or "exact"; ``motion`` the class to run (the current one, or :func:`online_at`'s)."""
    om = motion(arm, **kw)
    count = 2.0 * np.pi / (ActuatorSet(arm).counts_per_rev * ActuatorSet(arm).n)
    rng = np.random.default_rng(seed)
    run = Run([], [], [], [], [])
    clock, offset_us = time.perf_counter, 0.0
    if cpu:  # this thread's CPU time (not the time other processes held the core), less
        # the clock's own cost (a pair of calls back to back, ≈ 0.3 µs: a system call)
        clock = time.thread_time
        pairs = []
        for _ in range(2000):
            t0 = clock()
            pairs.append(clock() - t0)
        offset_us = 1e6 * statistics.median(pairs)
    gc0 = sum(st["collections"] for st in gc.get_stats())
    for q0, goal in moves:
        lim = om.limits_at(q0)
        v_span = np.maximum(lim.v_max, -lim.v_min)
        a_span = np.maximum(lim.a_max, -lim.a_min)
        q = q0.copy()
        qd = rng.uniform(0.3 * lim.v_min, 0.3 * lim.v_max)
        qdd = np.zeros(arm.dof)
        derived = False
        for k in range(max_steps):
            if feedback == "measured":
                kick = rng.random() < 0.002
                q_m = np.round((q + rng.normal(0.0, count) + kick * 20 * count) / count) * count
                q_m = np.clip(q_m, om.lower, om.upper)
                qd_m = qd + rng.normal(0.0, 0.005 * v_span) + kick * 0.1 * v_span
                qdd_m = qdd + rng.normal(0.0, 0.005 * a_span)
            else:  # the returned set point itself (the arrays the step overwrites in place)
                q_m, qd_m, qdd_m = q, qd, qdd
            # the states as given, kept (copies: the step may overwrite what it returned)
            rec = (q_m.copy(), qd_m.copy(), qdd_m.copy()) if feedback == "exact" else None
            refreshes = om.refreshes
            t0 = clock()
            o = om.step(q_m, qd_m, qdd_m, goal)
            run.times_us.append(1e6 * (clock() - t0) - offset_us)
            if k == 0:
                kind = "first of a move"
            elif o.resynced:
                kind = "re-plan"
            elif derived:  # limits derived at the last step are applied at this one
                kind = "apply limits"
            elif om.refreshes != refreshes:  # (a rare refresh applied at once counts here)
                kind = "derive limits"
            else:
                kind = "follow"
            derived = kind == "derive limits"
            run.kind.append(kind)
            if rec is not None:
                q_m, qd_m, qdd_m = rec
            run.q.append(q_m)
            run.qd.append(qd_m)
            run.qdd.append(qdd_m)
            run.goal.append(goal)
            run.steps += 1
            q, qd, qdd = o.q, o.qd, o.qdd
            if o.finished:
                break
    run.resyncs, run.recoveries, run.refreshes = om.resyncs, om.recoveries, om.refreshes
    run.gc_collections = sum(st["collections"] for st in gc.get_stats()) - gc0
    return run


def raw_ruckig_us(arm: ArmModel, states: Run) -> tuple[list[float], list[float]]:
    """Raw ``Ruckig.update`` on the same states, under the limits at each move's start:
    (re-planning from each state, continuing along its own plan), µs per call."""
    om = OnlineMotion(arm)
    rk = Ruckig(arm.dof, om.dt_s)
    inp, out = InputParameter(arm.dof), OutputParameter(arm.dof)
    inp.min_position, inp.max_position = om.lower.tolist(), om.upper.tolist()
    replan, cont = [], []
    clock = time.perf_counter
    goal_prev = None
    for q_a, qd_a, qdd_a, goal_a in zip(states.q, states.qd, states.qdd, states.goal, strict=True):
        q, qd, qdd, goal = q_a.tolist(), qd_a.tolist(), qdd_a.tolist(), goal_a.tolist()
        if goal != goal_prev:
            lim = om.limits_at(np.array(q))
            inp.max_velocity, inp.min_velocity = lim.v_max.tolist(), lim.v_min.tolist()
            inp.max_acceleration, inp.min_acceleration = lim.a_max.tolist(), lim.a_min.tolist()
            inp.max_jerk = lim.j_max.tolist()
            inp.target_position = goal
            goal_prev = goal
        t0 = clock()
        inp.current_position, inp.current_velocity, inp.current_acceleration = q, qd, qdd
        with contextlib.suppress(RuntimeError):
            rk.update(inp, out)
        replan.append(1e6 * (clock() - t0))
        t0 = clock()
        out.pass_to_input(inp)
        rk.update(inp, out)
        cont.append(1e6 * (clock() - t0))
    return replan, cont


def _p(xs: list[float], q: float) -> float:
    return float(np.percentile(xs, q))


def _state_gap(a: Run, b: Run) -> float:
    """Largest difference between two runs' states (inf when they took different numbers of
    steps)."""
    if a.steps != b.steps:
        return float("inf")
    return max(
        float(np.max(np.abs(np.asarray(x) - np.asarray(y))))
        for x, y in ((a.q, b.q), (a.qd, b.qd), (a.qdd, b.qdd))
    )


def bench_arm(
    name: str, rounds: int, n_moves: int, before: tuple[str, type[OnlineMotion]] | None = None
) -> None:
    arm = load_arm(name)
    moves = _moves(arm, n_moves, 7)
    rows: dict[str, list[tuple[float, float]]] = {}
    info: dict[str, Run] = {}
    gap = 0.0
    for r in range(rounds):  # interleaved: every configuration once per round
        runs: dict[str, Run] = {}
        if before is not None:
            runs[f"measured feedback, code at {before[0]}"] = run_loop(
                arm, moves, "measured", r, motion=before[1]
            )
            runs[f"measured, CPU time, code at {before[0]}"] = run_loop(
                arm, moves, "measured", r, motion=before[1], cpu=True
            )
        runs |= {
            "measured feedback": run_loop(arm, moves, "measured", r),
            "measured feedback, thread CPU time": run_loop(arm, moves, "measured", r, cpu=True),
            "exact feedback": run_loop(arm, moves, "exact", r),
            "measured, re-plan every step": run_loop(
                arm, moves, "measured", r, 2000, resync_counts=0.0, resync_fraction=0.0
            ),
        }
        replan, cont = raw_ruckig_us(arm, runs["measured feedback"])
        if before is not None:
            gap = max(
                gap,
                _state_gap(
                    runs[f"measured feedback, code at {before[0]}"], runs["measured feedback"]
                ),
            )
        for k, run in runs.items():
            rows.setdefault(k, []).append((statistics.median(run.times_us), _p(run.times_us, 99)))
            info[k] = run
        rows.setdefault("raw ruckig, re-planning from each state", []).append(
            (statistics.median(replan), _p(replan, 99))
        )
        rows.setdefault("raw ruckig, continuing its plan", []).append(
            (statistics.median(cont), _p(cont, 99))
        )
    print(f"\n== {name}: {n_moves} moves, {rounds} interleaved rounds ==")
    if before is not None:
        print(
            f"  states of the measured loop, code at {before[0]} against the current code: "
            f"largest difference {gap:.3g}"
        )
    med_now = statistics.median(m for m, _ in rows["measured feedback"])
    p99_now = statistics.median(p for _, p in rows["measured feedback"])
    verdict = "met" if med_now <= 3.0 and p99_now <= 20.0 else "NOT met"
    headline = (
        f"  OnlineMotion.step, measured feedback: median {med_now:.2f} µs, p99 {p99_now:.1f} µs "
        f"(target ≤ 3 / ≤ 20 µs: {verdict})"
    )
    if before is not None:
        key = f"measured feedback, code at {before[0]}"
        med_b = statistics.median(m for m, _ in rows[key])
        p99_b = statistics.median(p for _, p in rows[key])
        headline += (
            f"; code at {before[0]}: {med_b:.2f} µs, p99 {p99_b:.1f} µs "
            f"({med_b / med_now:.2f}× the current median)"
        )
    cpu = rows["measured feedback, thread CPU time"]
    headline += (
        f"\n  the same in this thread's CPU time (preemption by other processes left out): "
        f"median {statistics.median(m for m, _ in cpu):.2f} µs, "
        f"p99 {statistics.median(p for _, p in cpu):.1f} µs"
    )
    if before is not None:
        cpu_b = rows[f"measured, CPU time, code at {before[0]}"]
        headline += (
            f"; code at {before[0]}: median {statistics.median(m for m, _ in cpu_b):.2f} µs, "
            f"p99 {statistics.median(p for _, p in cpu_b):.1f} µs"
        )
    print(headline)
    base = statistics.median(m for m, _ in rows["raw ruckig, re-planning from each state"])
    for k, vals in rows.items():
        med = statistics.median(m for m, _ in vals)
        p99 = statistics.median(p for _, p in vals)
        extra = ""
        if k in info:
            run = info[k]
            extra = (
                f"; re-planned {100 * run.resyncs / run.steps:.1f} %, limits re-derived "
                f"{100 * run.refreshes / run.steps:.1f} %, "
                f"recovered {run.recoveries} of {run.steps} steps"
            )
        target = " (target ≤ 3 µs, p99 ≤ 20 µs)" if k == "measured feedback" else ""
        print(
            f"  {k:42s} median {med:5.2f} µs, p99 {p99:6.2f} µs, "
            f"{med / base:4.2f}× raw re-planning{target}{extra}"
        )
    run = info["measured feedback"]
    times = np.asarray(run.times_us)
    kinds = np.asarray(run.kind)
    p99_all = _p(run.times_us, 99)
    print(
        f"  measured feedback, last round, by step kind (GC ran {run.gc_collections}× in the "
        f"run; steps above the p99 {p99_all:.1f} µs: {int(np.sum(times > p99_all))}):"
    )
    for kind in CATEGORIES:
        t = times[kinds == kind]
        if t.size:
            print(
                f"    {kind:16s} {100 * t.size / times.size:6.2f} % of steps, median "
                f"{np.median(t):6.2f} µs, p90 {np.percentile(t, 90):6.1f} µs, above the p99 "
                f"{int(np.sum(t > p99_all))}"
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--moves", type=int, default=6)
    ap.add_argument(
        "--against",
        metavar="REV",
        default=BASELINE_REV,
        help=f"also time OnlineMotion as it was at this git revision (default {BASELINE_REV}; "
        "'none' for no such baseline)",
    )
    args = ap.parse_args()
    before = None
    if args.against != "none":
        try:
            before = (args.against, online_at(args.against))
        except RuntimeError as exc:  # no git, or a shallow clone: raw ruckig stays the baseline
            print(f"(no baseline code at {args.against}: {exc})")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    for name in ("trailer_arm", "auger_arm"):
        bench_arm(name, args.rounds, args.moves, before)
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
