"""Benchmark of the 1 kHz online step (issue 16): ``OnlineMotion.step`` against raw ruckig.

For each arm, seeded random moves from moving states are run to the target at 1 kHz. The loop
feeds back a *measured* state: the last set point plus tracking error and sensor noise
(position: one encoder count of Gaussian error, quantised to the encoder; velocity and
acceleration: Gaussian, 0.5 % of the joint's limits), and, on 0.2 % of the steps, a disturbance
of 20 counts and 10 % of the velocity limit, beyond the tracking tolerance. Printed, as medians
of interleaved rounds in this process:

- ``OnlineMotion.step`` with that measured feedback (target: median ≤ 3 µs, p99 ≤ 20 µs), with
  the share of steps that re-planned, recovered, or re-derived the limits;
- the same with exact feedback (the returned set point passed back);
- the same with ``resync_counts = resync_fraction = 0``: re-planning from every measured state;
- the baseline: raw ruckig (``Ruckig.update``) on the very states the wrapper was given,
  re-planning from each (what a loop that calls ruckig directly with its measurements does), and
  the continuing raw call (ruckig sampling its plan, the floor of any wrapper).

Usage: ``python benchmarks/online.py [--rounds 5] [--moves 6]``.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import time
from dataclasses import dataclass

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
    resyncs: int = 0
    recoveries: int = 0
    refreshes: int = 0
    steps: int = 0


def _moves(arm: ArmModel, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    lo = np.maximum([j.lower.v for j in arm.joints], -6.0)
    hi = np.minimum([j.upper.v for j in arm.joints], 6.0)
    return [(rng.uniform(lo, hi), rng.uniform(lo, hi)) for _ in range(count)]


def run_loop(
    arm: ArmModel,
    moves: list[tuple[np.ndarray, np.ndarray]],
    feedback: str,
    seed: int,
    max_steps: int = 20_000,
    **kw: float,
) -> Run:
    """Every move to its target (at most ``max_steps`` steps each); ``feedback`` is "measured"
    or "exact"."""
    om = OnlineMotion(arm, **kw)
    count = 2.0 * np.pi / (ActuatorSet(arm).counts_per_rev * ActuatorSet(arm).n)
    rng = np.random.default_rng(seed)
    run = Run([], [], [], [], [])
    clock = time.perf_counter
    for q0, goal in moves:
        lim = om.limits_at(q0)
        v_span = np.maximum(lim.v_max, -lim.v_min)
        a_span = np.maximum(lim.a_max, -lim.a_min)
        q = q0.copy()
        qd = rng.uniform(0.3 * lim.v_min, 0.3 * lim.v_max)
        qdd = np.zeros(arm.dof)
        for _ in range(max_steps):
            if feedback == "measured":
                kick = rng.random() < 0.002
                q_m = np.round((q + rng.normal(0.0, count) + kick * 20 * count) / count) * count
                q_m = np.clip(q_m, om.lower, om.upper)
                qd_m = qd + rng.normal(0.0, 0.005 * v_span) + kick * 0.1 * v_span
                qdd_m = qdd + rng.normal(0.0, 0.005 * a_span)
            else:
                q_m, qd_m, qdd_m = q, qd, qdd
            t0 = clock()
            o = om.step(q_m, qd_m, qdd_m, goal)
            run.times_us.append(1e6 * (clock() - t0))
            run.q.append(q_m)
            run.qd.append(qd_m)
            run.qdd.append(qdd_m)
            run.goal.append(goal)
            run.steps += 1
            q, qd, qdd = o.q, o.qd, o.qdd
            if o.finished:
                break
    run.resyncs, run.recoveries, run.refreshes = om.resyncs, om.recoveries, om.refreshes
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


def bench_arm(name: str, rounds: int, n_moves: int) -> None:
    arm = load_arm(name)
    moves = _moves(arm, n_moves, 7)
    rows: dict[str, list[tuple[float, float]]] = {}
    info: dict[str, Run] = {}
    for r in range(rounds):  # interleaved: every configuration once per round
        runs = {
            "measured feedback": run_loop(arm, moves, "measured", r),
            "exact feedback": run_loop(arm, moves, "exact", r),
            "measured, re-plan every step": run_loop(
                arm, moves, "measured", r, 2000, resync_counts=0.0, resync_fraction=0.0
            ),
        }
        replan, cont = raw_ruckig_us(arm, runs["measured feedback"])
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--moves", type=int, default=6)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    for name in ("trailer_arm", "auger_arm"):
        bench_arm(name, args.rounds, args.moves)


if __name__ == "__main__":
    main()
