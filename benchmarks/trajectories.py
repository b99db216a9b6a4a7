"""Benchmark: time-optimal arm moves under the DC-motor limits.

On seeded random moves per arm across the joint ranges it prints:

- toppra compute time (N = 100 grid points, all √x-convexification iterations, toppra's passes
  compiled: ``solve_toppra``'s default engine), median, and as ratios to baselines measured in
  this process: the same solve through toppra's own TOPPRA class and seidel solver
  (``engine="toppra"``), and stock toppra with velocity and acceleration limits only (what
  TOTG-style planners do) on the same paths and grid;
- the share of toppra plans (and OCP plans) verified by forward simulation;
- toppra duration / OCP duration (median, max), both for ``plan_move``'s toppra (with its
  path-shape search) and for the plain straight line, under the same limits; OCP compute time;
- a ruckig online step (median, µs; ``benchmarks/online.py`` has the full comparison);
- Drake's TOPP-RA (``pydrake.multibody.optimization.Toppra``, optional: ``pip install
  drake``) on the same straight-line paths and grid, with the joint speed limits and the
  motors' peak torques only, on the exported URDF (``planner.dynamics.urdf``): its compute
  time against our motor-model toppra (target: ours ≥ 3× faster), and the voltage its plans
  would need under the full motor model;
- ``plan_move`` as the user calls it (path-shape search + verification), median ms, against
  the straight-line solve in the same run (target ≤ 20 ms);
- the same moves planned with constant peak-torque limits and no back-EMF: the voltage they
  would need, against V_max.

Usage: ``python benchmarks/trajectories.py [--moves 20] [--no-ocp] [--no-verify]``. Timings on a
shared machine are inflated by other load; the ratios are the figures to compare.
"""

from __future__ import annotations

import argparse
import logging
import statistics
import time
from typing import Any, cast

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
)
from planner.trajectory.verify import feedback_reserve_A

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


def drake_toppra_s(
    arm: ArmModel, q0: np.ndarray, q1: np.ndarray, act: ActuatorSet
) -> tuple[float, float, np.ndarray] | None:
    """Drake's TOPP-RA on the straight line q0 → q1 (N = GRID) with joint speed and peak
    torque limits: (wall time s, duration s, time grid (K,)) or None without pydrake."""
    try:
        from pydrake.multibody.optimization import Toppra
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import MultibodyPlant
        from pydrake.trajectories import PiecewisePolynomial
    except ImportError:
        return None
    from planner.dynamics.urdf import arm_urdf

    # Drake warns (through Python logging) about every URDF friction and gear-ratio tag it
    # ignores, on every parse: once is enough to know, and the limits here are explicit.
    logging.getLogger("drake").setLevel(logging.ERROR)
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(arm_urdf(arm), "urdf")
    plant.Finalize()
    line = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.column_stack([q0, q1]))
    tau = act.Km * act.I_peak_A * act.n * act.efficiency  # joint side, N|N·m
    v = act.joint_speed_limit()
    t0 = time.perf_counter()
    # Any: pydrake's bundled stubs type numpy arguments in a form mypy rejects
    tp: Any = Toppra(line, plant, cast(Any, np.linspace(0.0, 1.0, GRID + 1)))
    tp.AddJointVelocityLimit(-v, v)
    tp.AddJointTorqueLimit(-tau, tau)
    s_of_t = tp.SolvePathParameterization()
    wall = time.perf_counter() - t0
    if s_of_t is None:
        return wall, float("nan"), np.zeros(0)
    return wall, float(s_of_t.end_time()), np.linspace(0.0, s_of_t.end_time(), 400)


def median(xs: list[float]) -> float:
    return statistics.median(xs) if xs else float("nan")


def bench_arm(name: str, moves: int, seed: int, with_ocp: bool, verify: bool) -> None:
    arm = load_arm(name)
    rb, act = RigidBody(arm), ActuatorSet(arm)
    # Baseline acceleration limit: peak torque over the motor-side inertia, no load.
    alim = act.Km * act.I_peak_A / (act.J_motor_kg_m2 * act.n)
    t_ours, t_base, t_shape, t_ocp, naive_v = [], [], [], [], []
    t_ref: list[float] = []  # the same solve through toppra's own TOPPRA class and solver
    t_drake: list[float] = []
    t_move: list[float] = []
    r_best, r_line = [], []
    n_ver, n_ocp_ver, n_shaped = 0, 0, 0
    for q0, q1 in random_moves(arm, moves, seed):
        # The limits plan_move plans to (2 % current headroom + the PD's one-count reserve),
        # shared by toppra and the OCP so that the ratio compares like with like.
        reserve = feedback_reserve_A(arm, None, np.vstack([q0, q1]))
        limits = PlanningLimits.from_actuators(act, 0.0, 0.02, feedback_current_A=reserve)
        path = joint_path(arm, q0, q1, None, limits.speed)
        t_base.append(stock_toppra_s(path, limits.speed, alim))
        t0 = time.perf_counter()
        solve_toppra(rb, act, path, limits, GRID)
        t_ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        solve_toppra(rb, act, path, limits, GRID, engine="toppra")
        t_ref.append(time.perf_counter() - t0)
        bare = PlanningLimits.from_actuators(act)
        naive = solve_toppra(rb, act, path, bare, GRID, voltage_rows=False)
        smp = sample_profile(path, naive, 2000.0)
        v, _ = inverse_model(rb, act, smp.time_s, smp.q, smp.qd, smp.qdd)
        naive_v.append(float(np.max(np.abs(v) / act.V_max_V)))
        dk = drake_toppra_s(arm, q0, q1, act)
        if dk is not None:
            t_drake.append(dk[0])
        t0 = time.perf_counter()
        plan_move(arm, q0, q1, verify=verify)
        t_move.append(time.perf_counter() - t0)
        method = "compare" if with_ocp else "toppra"
        res = plan_move(arm, q0, q1, method=method, verify=verify)
        info = res.extra["path"]
        n_shaped += int(info["shape"] == "shaped")
        t_shape.append(float(info.get("search_time_s", 0.0)))
        if verify:
            n_ver += int(res.extra.get("toppra_verified", res.verified))
        if with_ocp:
            t_ocp.append(float(res.extra["ocp_compute_time_s"]))
            r_best.append(float(res.extra["toppra_over_ocp"]))
            r_line.append(float(res.extra["straight_line_over_ocp"]))
            n_ocp_ver += int(bool(res.extra.get("ocp_verified", False)))
    print(f"\n== {name}: {moves} seeded random moves, N = {GRID} ==")
    mo, mb = median(t_ours), median(t_base)
    mr = median(t_ref)
    print(
        f"toppra straight line (motor model, √x iterations, compiled passes): median "
        f"{1e3 * mo:.2f} ms (target ≤ 15 ms); the same through toppra's own TOPPRA class "
        f"{1e3 * mr:.2f} ms ({mr / mo:.1f}× slower); stock toppra v/a limits baseline "
        f"{1e3 * mb:.2f} ms; ratio {mo / mb:.2f}×"
    )
    print(
        f"path-shape search (plan_move default): chosen in {n_shaped}/{moves} moves; "
        f"search median {1e3 * median(t_shape):.0f} ms, max {1e3 * max(t_shape):.0f} ms "
        f"({median(t_shape) / mo:.1f}× the straight-line solve)"
    )
    mm = median(t_move)
    print(
        f"plan_move (path-shape search{' + verification' if verify else ''}), as called: "
        f"median {1e3 * mm:.1f} ms (target ≤ 20 ms), max {1e3 * max(t_move):.0f} ms; "
        f"{mm / mo:.1f}× the straight-line solve of this run"
    )
    if t_drake:
        md = median(t_drake)
        print(
            f"Drake TOPP-RA (speed + peak torque limits, URDF export, N = {GRID}): median "
            f"{1e3 * md:.1f} ms; ours (full motor model) {1e3 * mo:.2f} ms -> ours "
            f"{md / mo:.1f}× faster (target ≥ 3×); through toppra's own class "
            f"{md / mr:.1f}×"
        )
    else:
        print("Drake TOPP-RA comparison skipped: pydrake not installed (pip install drake)")
    if verify:
        print(f"toppra plans verified by simulation: {n_ver}/{moves} ({100 * n_ver / moves:.0f} %)")
    if with_ocp and r_best:
        for label, rs in (("toppra (plan_move)", r_best), ("toppra straight line", r_line)):
            slower = sum(r < 1.0 - 1e-3 for r in rs)
            print(
                f"{label} / OCP duration: median {median(rs):.4f} (target ≤ 1.03), "
                f"max {max(rs):.4f} (target ≤ 1.10), min {min(rs):.4f}; "
                f"OCP slower than toppra (by > 0.1 %) in {slower}/{len(rs)}"
            )
        mt = median(t_ocp)
        print(f"OCP compute: median {mt:.3f} s (target ≤ 1 s), {mt / mo:.0f}× toppra")
        if verify:
            print(
                f"OCP plans verified by simulation: {n_ocp_ver}/{len(r_best)} "
                f"({100 * n_ocp_ver / len(r_best):.0f} %)"
            )
    print(
        "constant peak-torque plan, no back-EMF: needs "
        f"median {median(naive_v):.2f}×, max {max(naive_v):.2f}× V_max "
        f"(= {median(naive_v) * act.V_max_V[0]:.0f} V median, "
        f"{max(naive_v) * act.V_max_V[0]:.0f} V max, against {act.V_max_V[0]:.0f} V)"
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
