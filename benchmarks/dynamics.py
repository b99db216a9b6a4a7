"""Speed of the arm models: closed forms (CasADi) and kinematics against pinocchio, same process.

Prints calls per second and the ratio to pinocchio's RNEA through ``RigidBody`` (the baseline),
for the trailer arm on a fixed set of random states. Run: ``.venv/bin/python
benchmarks/bench_dynamics.py``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from planner.dynamics import (
    RigidBody,
    casadi_dynamics,
    forward_kinematics,
    inverse_kinematics,
    jacobian,
    tool_positions,
)
from planner.machines import load_arm


def _rate(fn: Callable[[int], object], n: int) -> float:
    fn(0)  # warm up
    t0 = time.perf_counter()
    for k in range(n):
        fn(k)
    return n / (time.perf_counter() - t0)


def main() -> None:
    arm = load_arm("trailer_arm")
    rb = RigidBody(arm)
    cf = casadi_dynamics(arm)
    rng = np.random.default_rng(0)
    n = 2000
    Q = rng.uniform(-0.7, 0.7, size=(n, 3))
    Q[:, 0] = rng.uniform(0.05, 0.7, n)
    QD, QDD = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    P = tool_positions(arm, Q)
    model, data = rb.pinocchio_model, rb.pinocchio_model.createData()
    tau_batch = cf.tau.map(n)

    base = _rate(lambda k: rb.rnea(Q[k], QD[k], QDD[k]), n)
    rows = [
        ("RigidBody.rnea (baseline)", base),
        ("pinocchio.rnea raw", _rate(lambda k: pin.rnea(model, data, Q[k], QD[k], QDD[k]), n)),
        ("casadi tau Function, one call", _rate(lambda k: cf.tau(Q[k], QD[k], QDD[k]), n)),
        (
            "casadi tau.map(2000), per state",
            n * _rate(lambda k: tau_batch(Q.T, QD.T, QDD.T), 20),
        ),
        ("forward_kinematics", _rate(lambda k: forward_kinematics(arm, Q[k]), n)),
        ("tool_positions (T,3) batch, per state", n * _rate(lambda k: tool_positions(arm, Q), 50)),
        ("jacobian (5.31)", _rate(lambda k: jacobian(arm, Q[k]), n)),
        ("inverse_kinematics (5.14-5.27)", _rate(lambda k: inverse_kinematics(arm, P[k]), n)),
    ]
    print(f"{'operation':42s} {'calls/s':>12s} {'× baseline':>11s}")
    for name, rate in rows:
        print(f"{name:42s} {rate:12.0f} {rate / base:11.2f}")


if __name__ == "__main__":
    main()
