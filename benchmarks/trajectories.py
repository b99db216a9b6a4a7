"""Benchmark of issue 3: time-optimal arm moves under the DC-motor limits.

On seeded random moves per arm across the joint ranges it prints:

- toppra compute time (N = 100 grid points, all √x-convexification iterations), median, and as a
  ratio to a baseline measured in this process: stock toppra with velocity and acceleration
  limits only (what TOTG-style planners do) on the same paths and grid;
- the share of toppra plans (and OCP plans) verified by forward simulation;
- toppra duration / OCP duration (median, max) and OCP compute time (median);
- a ruckig online step (median, µs);
- the same moves planned with constant peak-torque limits and no back-EMF: the voltage they
  would need, against V_max.

Usage: ``python benchmarks/trajectories.py [--moves 20] [--no-ocp] [--no-verify]``. Timings on a
shared machine are inflated by other load; the ratios are the figures to compare.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import toppra
import toppra.algorithm as algo
import toppra.constraint as constraint

from planner.dynamics import ActuatorSet, RigidBody
from planner.machines.loader import load_arm
from planner.machines.schema import ArmModel
from planner.trajectory import (
    PlanningLimits,
    inverse_model,
    joint_path,
    plan_move,
    sample_profile,
    solve_toppra,
    verify_trajectory,
)
from planner.trajectory.result import JointTrajectory

GRID = 100


def random_moves(arm: ArmModel, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """``count`` start/goal pairs uniform over the joint ranges (continuous joints: ±6 rad)."""
    rng = np.random.default_rng(seed)
    cont = np.array([j.continuous for j in arm.joints])
    lo = np.where(cont, -6.0, [j.lower.v for j in arm.joints])
    hi = np.where(cont, 6.0, [j.upper.v for j in arm.joints])
    return [
        (lo + (hi - lo) * rng.random(arm.dof), lo + (hi - lo) * rng.random(arm.dof))
        for _ in range(count)
    ]


def stock_toppra_s(path: object, vlim: np.ndarray, alim: np.ndarray) -> float:
    """Wall time of a plain toppra solve with velocity + acceleration limits (the baseline)."""
    pc_v = constraint.JointVelocityConstraint(np.column_stack([-vlim, vlim]))
    pc_a = constraint.JointAccelerationConstraint(np.column_stack([-alim, alim]))
    grid = np.linspace(0.0, path.path_interval[1], GRID + 1)  # type: ignore[attr-defined]
    t0 = time.perf_counter()
    inst = algo.TOPPRA([pc_v, pc_a], path, gridpoints=grid, solver_wrapper="seidel")
    inst.compute_parameterization(0.0, 0.0)
    return time.perf_counter() - t0


def median(xs: list[float]) -> float:
    return statistics.median(xs) if xs else float("nan")


def bench_arm(name: str, moves: int, seed: int, with_ocp: bool, verify: bool) -> None:
    arm = load_arm(name)
    rb, act = RigidBody(arm), ActuatorSet(arm)
    limits = PlanningLimits.from_actuators(act)
    # Baseline acceleration limit: peak torque over the motor-side inertia, no load.
    alim = act.Km * act.I_peak_A / (act.J_motor_kg_m2 * act.n)
    t_ours, t_base, ratios, t_ocp, naive_v = [], [], [], [], []
    n_ver, n_ocp_ver, n_ocp = 0, 0, 0
    for q0, q1 in random_moves(arm, moves, seed):
        path = joint_path(arm, q0, q1, None, limits.speed)
        t_base.append(stock_toppra_s(path, limits.speed, alim))
        t0 = time.perf_counter()
        sol = solve_toppra(rb, act, path, limits, GRID)
        t_ours.append(time.perf_counter() - t0)
        naive = solve_toppra(rb, act, path, limits, GRID, voltage_rows=False)
        smp = sample_profile(path, naive, 2000.0)
        v, _ = inverse_model(rb, act, smp.time_s, smp.q, smp.qd, smp.qdd)
        naive_v.append(float(np.max(np.abs(v) / act.V_max_V)))
        if verify:
            res = plan_move(arm, q0, q1)
            n_ver += int(res.verified)
            warm = res.trajectory
        else:
            warm = None
        if with_ocp:
            from planner.trajectory.ocp import solve_ocp

            t0 = time.perf_counter()
            o = solve_ocp(arm, q0, q1, warm_start=warm)
            t_ocp.append(time.perf_counter() - t0)
            ratios.append(sol.duration_s / o.duration_s)
            n_ocp += 1
            if verify:
                t, q, qd, qdd = o.sample(1000.0)
                vo, io = inverse_model(rb, act, t, q, qd, qdd)
                tr = JointTrajectory(time_s=t, q=q, qd=qd, qdd=qdd, voltage_V=vo, current_A=io)
                n_ocp_ver += int(verify_trajectory(arm, tr).verified)
    print(f"\n== {name}: {moves} seeded random moves, N = {GRID} ==")
    mo, mb = median(t_ours), median(t_base)
    print(
        f"toppra (motor model, √x iterations): median {1e3 * mo:.1f} ms (target ≤ 15 ms); "
        f"stock toppra v/a limits baseline {1e3 * mb:.1f} ms; ratio {mo / mb:.2f}×"
    )
    if verify:
        print(f"toppra plans verified by simulation: {n_ver}/{moves} ({100 * n_ver / moves:.0f} %)")
    if with_ocp and ratios:
        slower = sum(r < 1.0 - 1e-3 for r in ratios)
        print(
            f"toppra / OCP duration: median {median(ratios):.4f} (target ≤ 1.03), "
            f"max {max(ratios):.4f} (target ≤ 1.10), min {min(ratios):.4f}; "
            f"OCP slower than toppra in {slower}/{n_ocp}"
        )
        mt = median(t_ocp)
        print(f"OCP compute: median {mt:.3f} s (target ≤ 1 s), {mt / mo:.0f}× toppra")
        if verify:
            print(f"OCP plans verified by simulation: {n_ocp_ver}/{n_ocp}")
    print(
        "constant peak-torque plan, no back-EMF: needs "
        f"median {median(naive_v):.2f}×, max {max(naive_v):.2f}× V_max "
        f"(= {median(naive_v) * act.V_max_V[0]:.0f} V median against {act.V_max_V[0]:.0f} V)"
    )


def bench_ruckig(name: str, calls: int = 2000) -> None:
    try:
        from planner.trajectory.online import OnlineMotion
    except ImportError:
        print(f"ruckig ({name}): planner.trajectory.online not available")
        return
    arm = load_arm(name)
    om = OnlineMotion(arm)
    ((q0, q1),) = random_moves(arm, 1, 99)
    q, qd, qdd = q0, np.zeros(arm.dof), np.zeros(arm.dof)
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        out = om.step(q, qd, qdd, q1)
        times.append(time.perf_counter() - t0)
        q, qd, qdd = out.q, out.qd, out.qdd
        if out.finished:
            q, qd, qdd = q0, np.zeros(arm.dof), np.zeros(arm.dof)
    # Baseline in this process: a numpy 3×3 matrix-vector product through Python.
    M, v = np.eye(3), np.ones(3)
    tb = []
    for _ in range(calls):
        t0 = time.perf_counter()
        M @ v
        tb.append(time.perf_counter() - t0)
    m = median(times)
    print(
        f"ruckig OnlineMotion.step ({name}): median {1e6 * m:.1f} µs (target ≤ 50 µs), "
        f"{m / median(tb):.0f}× a numpy 3×3 mat-vec"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moves", type=int, default=20)
    ap.add_argument("--no-ocp", action="store_true")
    ap.add_argument("--no-verify", action="store_true")
    args = ap.parse_args()
    ver = getattr(toppra, "__version__", "0.6")
    print(f"toppra {ver}; timings on a shared 2-core machine")
    for seed, name in enumerate(("trailer_arm", "auger_arm")):
        bench_arm(name, args.moves, 100 + seed, not args.no_ocp, not args.no_verify)
        bench_ruckig(name)


if __name__ == "__main__":
    main()
