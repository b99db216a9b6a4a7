"""Batch studies: throughput with 1 and 2 local workers, per-case overhead of the pool and of
Dask against planning in this process, and the time of a 1,000-case study on this machine.

    python benchmarks/batch.py [--mission-cases N] [--full]

- Throughput: the bundled closed-form screen ``missions/studies/auger_drill_screen.yaml`` (120
  cases) and the first N cases of the bundled mission study
  ``missions/studies/auger_motor_vs_soil.yaml`` (each plans and verifies a 3-sample mission),
  with 1 and 2 workers; the speed-up is the ratio of the two wall times.
- Overhead: the same N mission cases in this process (the baseline: ``evaluate_case`` in a
  loop), in a 1-worker pool and on a 1-worker Dask ``LocalCluster`` (processes); overhead =
  wall time over the baseline's, minus 1, including the start of the workers.
- 1,000 cases: projected from the 2-worker mission throughput (``--full`` runs a 1,000-case
  Latin-hypercube version of the mission study for real).

Every figure is a ratio against a baseline run in the same process; absolute times depend on
the machine's load.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from planner.batch.runner import run_cases_inline, run_study
from planner.batch.study import Study, expand_cases, load_study, resolve_case_function
from planner.machines import repo_root

STUDIES = repo_root() / "missions" / "studies"


def _wall(study: Study, path: Path, workers: int, cases: list, scheduler: object = None) -> float:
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
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission-cases", type=int, default=8, help="mission cases to time")
    ap.add_argument("--full", action="store_true", help="run a 1,000-case study for real")
    args = ap.parse_args()

    screen, screen_path = load_study(STUDIES / "auger_drill_screen.yaml")
    sc = expand_cases(screen, screen_path)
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
    resolve_case_function(mission.case_function)  # imports outside the timing, as a worker does
    t0 = time.perf_counter()
    rows = run_cases_inline(mission.case_function, mc)
    t_inline = time.perf_counter() - t0
    bad = [r["error"] for r in rows if r["error"]]
    if bad:
        print(f"warning: {len(bad)} mission cases failed: {bad[0]}")
    per_case = t_inline / n
    print(f"mission study, {n} cases in this process: {per_case:.2f} s per case (baseline)")
    tp1 = _wall(mission, mission_path, 1, mc)
    tp2 = _wall(mission, mission_path, 2, mc)
    print(
        f"mission study: 1 worker {n / tp1 * 60:.1f} cases/min, 2 workers "
        f"{n / tp2 * 60:.1f} cases/min, speed-up {tp1 / tp2:.2f}x (target >= 1.7x on 2 cores)"
    )
    print(
        f"pool overhead (1 worker, incl. start): {tp1 / t_inline - 1:+.1%} per case "
        f"({(tp1 - t_inline) / n:+.2f} s) against in-process (target <= 10 %); a 1-worker pool "
        f"starts and runs a first small case in {t_start:.2f} s"
    )
    try:
        from distributed import LocalCluster
    except ImportError:
        print("dask: not installed (pip install 'planner[distributed]'); skipped")
    else:
        with LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster:
            td = _wall(mission, mission_path, 0, mc, scheduler=cluster.scheduler_address)
        print(
            f"dask overhead (1 worker, warm cluster): {td / t_inline - 1:+.1%} per case "
            f"({(td - t_inline) / n:+.2f} s) against in-process (target <= 10 %)"
        )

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
