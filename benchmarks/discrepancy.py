"""Speed of the joint simulator and of the discrepancy workflow.

Prints the simulator's speed in simulated seconds per wall second, and the time to diagnose a
data set like those in ``shared/datasets/joint_logs`` (13 runs, 40 s of 1 kHz logs) — a
generated one always, the shared ones when present — as seconds and as a ratio to one nominal
simulation of the same data set measured in this process. Target: each diagnosis ≤ 60 s.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from planner.ident import read_dataset
from planner.ident.discrepancy import diagnose_dataset, simulate_run
from planner.ident.example import make_example_dataset
from planner.machines import load_arm
from planner.sim.joint import JointParams, simulate_joint

BUDGET_S = 60.0


def _sim_speed(p: JointParams, label: str) -> None:
    volts = np.where(np.arange(8000) % 2000 < 1000, 9.0, -9.0)
    simulate_joint(p, volts, 1e-3)  # compile / load the cache
    reps = 50
    t0 = time.perf_counter()
    for _ in range(reps):
        simulate_joint(p, volts, 1e-3)
    wall = (time.perf_counter() - t0) / reps
    print(f"joint simulator, {label}: {8.0 / wall:,.0f} simulated s per wall s")


def _diagnose(path: Path, arm_joint: JointParams | None) -> bool:
    ds = read_dataset(path)
    t0 = time.perf_counter()
    for run in ds.runs:
        simulate_run(arm_joint or JointParams.from_arm(load_arm("trailer_arm"), ds.joint), run)
    baseline = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = diagnose_dataset(ds, arm_joint)
    wall = time.perf_counter() - t0
    ok = wall <= BUDGET_S
    print(
        f"discrepancy {path.name}: {wall:.1f} s (= {wall / baseline:,.0f} × one nominal simulation "
        f"of the data set, {baseline * 1e3:.1f} ms); found {res.missing_effect}, gap "
        f"{res.gap_before:.4f} → {res.gap_after:.4f} rad; "
        f"{'OK' if ok else 'OVER'} the {BUDGET_S:.0f} s budget"
    )
    return ok


def main() -> int:
    arm = load_arm("trailer_arm")
    forearm = JointParams.from_arm(arm, "forearm")
    _sim_speed(forearm, "nominal forearm, 4 substeps")
    stiff = forearm.replace(
        effects={"joint_compliance": {"stiffness_Nm_per_rad": 20.0, "damping_Nm_s_per_rad": 0.01}}
    )
    _sim_speed(stiff, f"forearm with joint_compliance, {stiff.substeps_for(1e-3)} substeps")
    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        made = make_example_dataset(
            Path(tmp) / "generated_ripple", "forearm", "position_ripple", seed=42
        )
        ok &= _diagnose(made.path, forearm)
    shared = Path(
        os.environ.get("PLANNER_SHARED_DIR", Path(__file__).resolve().parents[2] / "shared")
    )
    for name in ("forearm_example", "upper_arm_example"):
        path = shared / "datasets" / "joint_logs" / name
        if path.is_dir():
            joint = read_dataset(path).joint
            ok &= _diagnose(path, JointParams.from_arm(arm, joint))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
