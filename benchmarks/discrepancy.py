"""Speed of the joint simulators and of the discrepancy workflow, as the user's command runs it.

Prints the plant simulator's speed (simulated seconds per wall second) and the wall time of
``planner discrepancy`` on: a generated data set like those in ``shared/datasets/joint_logs``
(13 runs, 40 s of 1 kHz logs), the shared ones when present, and the shared EMPS logs
(``missions/joint_logs/emps.yaml``, closed loop, 2 × 24.8 s) when present — each as seconds and as
a ratio to one nominal simulation of the same data measured in this process. Budgets: a data set
≤ 60 s, EMPS ≤ 120 s (issue 12). The first call of the process includes the compiled kernels'
cache load (cold); the rest are warm.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from planner.ident.description import LogSet, load_logset
from planner.ident.example import make_example_dataset
from planner.ident.models import read_model_file
from planner.ident.plant import PlantParams, simulate_plant
from planner.ident.verdict import diagnose_logset

BUDGET_S = 60.0
BUDGET_EMPS_S = 120.0
ROOT = Path(__file__).resolve().parents[1]


def _sim_speed() -> None:
    p = PlantParams(
        mass=95.0, coulomb_pos=20.0, coulomb_neg=20.0, viscous_pos=200.0, viscous_neg=200.0
    )
    force = np.where(np.arange(8000) % 2000 < 1000, 60.0, -60.0)
    simulate_plant(p, 1e-3, force_cmd=force)  # load the compiled cache
    reps = 50
    t0 = time.perf_counter()
    for _ in range(reps):
        simulate_plant(p, 1e-3, force_cmd=force)
    wall = (time.perf_counter() - t0) / reps
    print(f"plant simulator, rigid, open loop: {8.0 / wall:,.0f} simulated s per wall s")


def _baseline(ls: LogSet) -> float:
    p = PlantParams(
        mass=1.0,
        coulomb_pos=0.0,
        coulomb_neg=0.0,
        viscous_pos=1.0,
        viscous_neg=1.0,
        back_emf_damping=ls.back_emf_damping,
    )
    t0 = time.perf_counter()
    for r in ls.runs:
        simulate_plant(p, r.dt_s, force_cmd=r.force)
    return time.perf_counter() - t0


def _diagnose(path: Path, budget: float, score: Path | None = None) -> bool:
    t0 = time.perf_counter()
    ls = load_logset(path)
    ref = read_model_file(score, ls.back_emf_damping) if score is not None else None
    res = diagnose_logset(ls, score_model=ref)
    wall = time.perf_counter() - t0
    base = _baseline(ls)
    ok = wall <= budget
    ref_txt = f", published model {res.reference_gap:.4g}" if res.reference_gap is not None else ""
    print(
        f"discrepancy {path.name}: {wall:.1f} s (= {wall / base:,.0f} × one nominal simulation "
        f"of the data, {base * 1e3:.1f} ms); verdict {res.verdict}, test gap "
        f"{res.gap_before:.4g} → {res.gap_after:.4g} {res.gap_unit} (floor "
        f"{res.noise_floor:.3g}{ref_txt}); {'OK' if ok else 'OVER'} the {budget:.0f} s budget"
    )
    return ok


def main() -> int:
    _sim_speed()
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        made = make_example_dataset(
            Path(tmp) / "generated_ripple", "forearm", "position_ripple", seed=42
        )
        ok &= _diagnose(made.path, BUDGET_S)
    shared = Path(os.environ.get("PLANNER_SHARED_DIR", ROOT.parent / "shared"))
    for name in ("forearm_example", "upper_arm_example"):
        path = shared / "datasets" / "joint_logs" / name
        if path.is_dir():
            ok &= _diagnose(path, BUDGET_S)
    if (shared / "datasets" / "real" / "emps" / "DATA_EMPS.mat").is_file():
        emps = ROOT / "missions" / "joint_logs"
        ok &= _diagnose(emps / "emps.yaml", BUDGET_EMPS_S, emps / "emps_published.yaml")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
