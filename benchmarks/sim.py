"""Speed of the coupled arm simulator (planner.sim.arm) under tracking control at 1 kHz.

Prints, for the trailer arm and the auger arm, simulated seconds per wall second of
``ArmSimulator.track`` on a smooth move, and the same run's cost as a multiple of a baseline
measured in the same process: one bare ``pinocchio.aba`` call per integration substep (the
least a pinocchio-based integrator of this model must do). Best of a few repeats, so that the
load of other processes on a shared machine inflates the figures as little as possible.

Run: ``.venv/bin/python benchmarks/sim.py``
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from planner.machines import load_arm
from planner.sim.arm import ArmReference, ArmSimulator

MOVES = {
    "trailer_arm": (np.array([0.2, -0.3, 0.4]), np.array([0.35, 0.3, -0.5]), 2.5),
    "auger_arm": (np.array([0.05, 0.05, 0.0]), np.array([0.3, 0.25, 20.0]), 2.5),
}
REPEATS = 3


def quintic(qa: np.ndarray, qb: np.ndarray, duration_s: float) -> ArmReference:
    """A rest-to-rest quintic from qa to qb (n,), m|rad, sampled at 1 kHz."""
    t = np.arange(0.0, duration_s + 5e-4, 1e-3)
    s = t / duration_s
    p = 10 * s**3 - 15 * s**4 + 6 * s**5
    pd = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration_s
    pdd = (60 * s - 180 * s**2 + 120 * s**3) / duration_s**2
    d = qb - qa
    return ArmReference(t, qa + np.outer(p, d), np.outer(pd, d), np.outer(pdd, d))


def aba_baseline_s(sim: ArmSimulator, calls: int) -> float:
    """Wall time of ``calls`` bare pinocchio ABA calls on this arm, s (best of REPEATS)."""
    model = sim.rigid_body.pinocchio_model
    data = model.createData()
    q = np.full(sim.dof, 0.1)
    v = np.full(sim.dof, 0.01)
    tau = np.full(sim.dof, 1.0)
    best = float("inf")
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        for _ in range(calls):
            pin.aba(model, data, q, v, tau)
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    print(
        f"{'arm':<12} {'dt_s':>8} {'sim s':>7} {'wall s':>8} {'sim s/wall s':>13} "
        f"{'x ABA-per-substep':>18} {'max err mm':>11}"
    )
    for name, (qa, qb, dur) in MOVES.items():
        sim = ArmSimulator(load_arm(name))
        ref = quintic(qa, qb, dur)
        best = float("inf")
        res = None
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            res = sim.track(ref)
            best = min(best, time.perf_counter() - t0)
        assert res is not None
        simulated = float(res.time_s[-1] - res.time_s[0])
        substeps = round(simulated / sim.dt_s)
        base = aba_baseline_s(sim, substeps)
        print(
            f"{name:<12} {sim.dt_s:>8.2e} {simulated:>7.2f} {best:>8.3f} {simulated / best:>13.1f} "
            f"{best / base:>18.1f} {1e3 * res.max_tool_error_m:>11.3f}"
        )


if __name__ == "__main__":
    main()
