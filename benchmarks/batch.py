"""Batch studies: throughput with 1 and 2 local workers, per-case overhead of the pool and of
Dask against planning in this process, and the time of a 1,000-case study on this machine.

    python benchmarks/batch.py [--mission-cases N] [--rounds R] [--full]

- Throughput: the bundled closed-form screen ``missions/studies/auger_drill_screen.yaml`` (120
  cases) and the first N cases of the bundled mission study
  ``missions/studies/auger_motor_vs_soil.yaml`` (each plans and verifies a 3-sample mission),
  with 1 and 2 workers; the speed-up is the ratio of the two wall times.
- Overhead: the same N mission cases in this process (the baseline: ``evaluate_case`` in a
  loop, after the same warm-up a worker gets), in a 1-worker pool and on a 1-worker Dask
  ``LocalCluster`` (processes, ``--preload planner.batch.warm``); overhead = wall time over the
  baseline's, minus 1, including the start of the workers (not the one-off start of the pool's
  fork server, printed on its own).
- 1,000 cases: projected from the 2-worker mission throughput (``--full`` runs a 1,000-case
  Latin-hypercube version of the mission study for real).

Every figure is a ratio against a baseline run in the same process; absolute times depend on
the machine's load. The mission figures come from ``--rounds`` rounds (default 3) that each run
every configuration back to back; the median over the rounds is printed with its spread.
"""

from __future__ import annotations

import argparse
import importlib
import multiprocessing
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import pandas as pd

from planner.batch.loading import load_study
from planner.batch.runner import run_cases_inline, run_study
from planner.batch.study import Study, expand_cases, resolve_case_function
from planner.machines import repo_root

STUDIES = repo_root() / "missions" / "studies"


def _wall(study: Study, path: Path, workers: int, cases: list, scheduler: object = None) -> float:
    return _timed(study, path, workers, cases, scheduler)[0]


def _timed(
    study: Study, path: Path, workers: int, cases: list, scheduler: object = None
) -> tuple[float, float]:
    """Wall time of the run, and the sum of its cases' own compute times (in the workers)."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run = run_study(
            study,
            path,
            Path(tmp) / "out",
            workers=workers,
            scheduler=scheduler,
            progress=False,
            summary=False,
            cases=cases,
        )
        wall = time.perf_counter() - t0
        assert run.n_computed == len(cases)
        compute = float(
            pd.read_parquet(Path(tmp) / "out" / "results.parquet")["compute_time_s"].sum()
        )
    return wall, compute


def _spin(seconds_hint: float) -> float:
    """Wall time of a fixed pure-Python loop (about ``seconds_hint`` s on this machine), s."""
    t0 = time.perf_counter()
    acc = 0
    for i in range(int(8e6 * seconds_hint)):
        acc += i * i % 7
    return time.perf_counter() - t0


def _spin_together(barrier: Any, out: Any, seconds_hint: float) -> None:
    barrier.wait()  # both loops start together, after both processes have started
    out.put(_spin(seconds_hint))


def _spin_in(processes: int, seconds_hint: float) -> float:
    """Mean wall time of the loop in each of ``processes`` fresh processes running at once."""
    ctx = multiprocessing.get_context("spawn")
    barrier, out = ctx.Barrier(processes), ctx.Queue()
    procs = [
        ctx.Process(target=_spin_together, args=(barrier, out, seconds_hint))
        for _ in range(processes)
    ]
    for p in procs:
        p.start()
    times = [out.get() for _ in procs]
    for p in procs:
        p.join()
    return statistics.mean(times)


def machine_ceiling(seconds_hint: float = 1.0) -> float:
    """How much faster two processes finish a fixed pure-Python job than one, on this machine
    now: 2 × (time alone) / (time of each of two at once), alone measured before and after.
    The most a study of pure-Python cases could show."""
    alone = [_spin_in(1, seconds_hint)]
    both = _spin_in(2, seconds_hint)
    alone.append(_spin_in(1, seconds_hint))
    return 2.0 * statistics.mean(alone) / both


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission-cases", type=int, default=12, help="mission cases to time")
    ap.add_argument("--full", action="store_true", help="run a 1,000-case study for real")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds (median shown)")
    args = ap.parse_args()

    screen, screen_path = load_study(STUDIES / "auger_drill_screen.yaml")
    sc = expand_cases(screen, screen_path)
    # The pool's fork server starts with the first pool of a process and warms up the stack
    # once (planner.batch.warm); it is timed alone, and every pool below forks from it.
    t_server = _wall(screen, screen_path, 1, sc[:1])
    print(f"fork server start (imports + compiled kernels, once per process): {t_server:.2f} s")
    t1 = _wall(screen, screen_path, 1, sc)
    t2 = _wall(screen, screen_path, 2, sc)
    print(
        f"closed-form screen, {len(sc)} cases: 1 worker {len(sc) / t1 * 60:,.0f} cases/min, "
        f"2 workers {len(sc) / t2 * 60:,.0f} cases/min, speed-up {t1 / t2:.2f}x"
    )

    t_start = _wall(screen, screen_path, 1, sc[:1])
    mission, mission_path = load_study(STUDIES / "auger_motor_vs_soil.yaml")
    mc = expand_cases(mission, mission_path)[: args.mission_cases]
    n = len(mc)
    # The baseline is as warm as a worker: the stack imported, the kernels loaded.
    resolve_case_function(mission.case_function)
    importlib.import_module("planner.batch.warm")
    try:
        from distributed import LocalCluster
    except ImportError:
        LocalCluster = None
        print("dask: not installed (pip install 'planner[distributed]'); skipped")
    cluster = None
    if LocalCluster is not None:
        cluster = LocalCluster(
            n_workers=1,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            preload=["planner.batch.warm"],  # as `dask worker --preload planner.batch.warm`
        )
    # The machine's other load comes and goes: each configuration runs once per round, the
    # rounds interleave them, and the best round of each is compared (as timeit does).
    # This machine's speed drifts by ±20 % over seconds (other tenants): each round runs every
    # configuration back to back, figures are ratios within a round, and the median over the
    # rounds is printed with their spread.
    inline, pool1, pool2, dask1 = [], [], [], []
    for _ in range(args.rounds):
        t0 = time.perf_counter()
        rows = run_cases_inline(mission.case_function, mc)
        inline.append(time.perf_counter() - t0)
        bad = [r["error"] for r in rows if r["error"]]
        if bad:
            print(f"warning: {len(bad)} mission cases failed: {bad[0]}")
        pool1.append(_timed(mission, mission_path, 1, mc))
        pool2.append(_wall(mission, mission_path, 2, mc))
        if cluster is not None:
            dask1.append(_timed(mission, mission_path, 0, mc, cluster.scheduler_address))
    if cluster is not None:
        cluster.close()

    def spread(xs: list[float], fmt: str) -> str:
        return f"{statistics.median(xs):{fmt}} (rounds {min(xs):{fmt}} … {max(xs):{fmt}})"

    print(
        f"mission study, {n} cases in this process: "
        f"{spread([t / n for t in inline], '.2f')} s per case (baseline), {args.rounds} rounds"
    )
    speed_up = [p1 / p2 for (p1, _), p2 in zip(pool1, pool2, strict=True)]
    tp2 = statistics.median(pool2)
    print(
        f"mission study: 1 worker {n / statistics.median([p for p, _ in pool1]) * 60:.1f} "
        f"cases/min, 2 workers {n / tp2 * 60:.1f} cases/min, speed-up "
        f"{spread(speed_up, '.2f')}x (target >= 1.7x on 2 cores); this machine's ceiling now "
        f"(two pure-Python processes against one): {machine_ceiling():.2f}x"
    )
    # Overhead against in-process, and the part of it that is the backend's own (start,
    # scheduling, transfer, writing rows: wall time beyond the cases' own compute time).
    for label, runs in (("pool", pool1), ("dask", dask1)):
        if not runs:
            continue
        over = [w / t - 1.0 for (w, _), t in zip(runs, inline, strict=True)]
        own = [w / c - 1.0 for w, c in runs]
        print(
            f"{label} overhead (1 worker, incl. start) against in-process: "
            f"{spread(over, '+.1%')} per case (target <= 10 %); the backend's own share "
            f"(wall beyond the cases' compute): {spread(own, '+.1%')}"
        )
    print(f"a 1-worker pool starts from the fork server and runs a small case in {t_start:.2f} s")

    projected = 1000 * tp2 / n
    print(
        f"1,000-case mission study on this machine (2 workers): projected "
        f"{projected / 60:.0f} min ({projected / 3600:.1f} h)"
    )
    if args.full:
        axes = []
        for a in mission.axes:
            d = a.model_dump(exclude_none=True)
            if a.column == "gear_ratio":
                d = {"path": a.path, "name": a.column, "range": {"low": 20.0, "high": 100.0}}
            elif a.column == "soil_torque_Nm":
                d = {"path": a.path, "name": a.column, "range": {"low": 1.7, "high": 20.0}}
            axes.append(d)
        full = Study.model_validate(
            {
                **mission.model_dump(exclude_none=True),
                "sampling": {"method": "lhs", "n": 1000, "seed": 0},
                "axes": axes,
            }
        )
        cases = expand_cases(full, mission_path)
        tf = _wall(full, mission_path, 2, cases)
        print(f"1,000-case study measured: {len(cases)} distinct cases in {tf / 60:.1f} min")


if __name__ == "__main__":
    main()
