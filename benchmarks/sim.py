"""Speed of the coupled arm simulator (planner.sim.arm) under tracking control at 1 kHz.

Prints, for the trailer arm and the auger arm (the auger arm also drilling against the soil
load of the bundled mission, a ``TabulatedLoad``), simulated seconds per wall second of
``ArmSimulator.track`` on a smooth move with both engines — the compiled kernel
(``engine="compiled"``, numba, closed-form rigid body) and the Python reference
(``engine="python"``, one pinocchio ABA per substep) — their ratio, and the largest difference
between the two runs' joint positions (relative; they must agree to rounding). Best of a few
repeats after one warm-up run (the kernel's compilation, or loading it from numba's cache, is
not counted), so that the load of other processes on a shared machine inflates the figures as
little as possible; both engines are timed in the same process, so the ratio is the figure to
trust.

Run: ``.venv/bin/python benchmarks/sim.py``
"""

from __future__ import annotations

import math
import time

import numpy as np

from planner.machines import load_arm
from planner.mission.drilling import LoadSpec
from planner.sim import ArmReference, ArmSimulator, SimResult

CASES = {
    "trailer_arm": ("trailer_arm", None, [0.2, -0.3, 0.4], [0.35, 0.3, -0.5], 2.5),
    "auger_arm": ("auger_arm", None, [0.05, 0.05, 0.0], [0.3, 0.25, 20.0], 2.5),
    "auger_drill": (
        "auger_arm",
        (1.7, 44.5, 0.295),
        [0.1, 0.297, 0.0],
        [0.1, 0.28, 6 * math.pi],
        3.0,
    ),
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


def best_wall_s(sim: ArmSimulator, ref: ArmReference) -> tuple[float, SimResult]:
    """Best wall time of ``sim.track(ref)`` over REPEATS (after a warm-up run), s."""
    res = sim.track(ref)
    best = float("inf")
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        res = sim.track(ref)
        best = min(best, time.perf_counter() - t0)
    return best, res


def main() -> None:
    print(
        f"{'case':<12} {'dt_s':>8} {'sim s':>6} {'compiled sim s/wall s':>22} "
        f"{'python sim s/wall s':>20} {'ratio':>7} {'max |dq| rel':>13} {'err mm':>7}"
    )
    for case, (name, soil, qa, qb, dur) in CASES.items():
        arm = load_arm(name)
        load = None
        if soil is not None:
            load = LoadSpec(torque_Nm=soil[0], thrust_N=soil[1], surface_q=soil[2]).external_load(3)
        ref = quintic(np.array(qa), np.array(qb), dur)
        fast = ArmSimulator(arm, external_load=load, engine="compiled")
        slow = ArmSimulator(arm, external_load=load, engine="python")
        wall_f, res_f = best_wall_s(fast, ref)
        wall_p, res_p = best_wall_s(slow, ref)
        simulated = float(res_f.time_s[-1] - res_f.time_s[0])
        dq = float(np.max(np.abs(res_f.q - res_p.q)) / np.max(np.abs(res_p.q)))
        print(
            f"{case:<12} {fast.dt_s:>8.2e} {simulated:>6.2f} {simulated / wall_f:>22.0f} "
            f"{simulated / wall_p:>20.1f} {wall_p / wall_f:>7.1f} {dq:>13.1e} "
            f"{1e3 * res_f.max_tool_error_m:>7.3f}"
        )


if __name__ == "__main__":
    main()
