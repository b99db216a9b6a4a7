"""Mission planning speed (issue 16).

1. The bundled 9-sample auger mission (missions/auger_3x3.yaml) planned and fully verified
   (every route and arm move simulated), as ``planner plan`` does (worker processes plan the
   distinct arm moves and route the legs): wall time, the share of the work per stage, and
   the same plan in one process (``workers=1``) as the baseline, with the check that both
   plans are identical.
2. Parallel planning on a 27-sample mission of distinct random points spread over the site:
   2 workers against 1 (target ≥ 1.6×), median of interleaved rounds, plans compared; with the
   site's roadmap edges kept on disk by earlier plans, and cold (the first plan on a site).
3. Growth: 3, 9, 27 and 81 samples of distinct random points across the site's open ground
   (each ≥ 8 m from the others, within the radio range of the base, depths and soils drawn
   from the bundled mission's), planned with the same settings; printed with the ratio of each
   time to the 3-sample one and the fitted growth exponent (time ∝ samples^k).
4. Scale: a 250-sample mission of such points, planned and verified (target ≤ 60 s).

0. The command itself (``--cli``; with ``--cli-only`` nothing else): ``planner plan
   missions/auger_3x3.yaml --out DIR`` in a fresh interpreter, as a user's shell runs it, with
   warm caches (the numba kernels compiled by ``planner warmup``), median of ``--rounds``
   interleaved with ``python -c pass`` (the interpreter's own start) and, with
   ``--old-tree DIR`` (a checkout of the old code, warmed up once), the same command on the old
   code: the ratio old / new is the speed-up of the command. "new, cold edges" is the new code
   with its own cache folder whose roadmap edge memo (``planner.routing.roadmap_cache``), kept
   arm moves and kept move CSVs (``planner.mission.kept_moves``) are removed before each run:
   the first plan of a mission on a site (the distance field kept).

With ``--old-tree DIR`` (without ``--cli-only``) parts 1, 2 and 4 are also run on the old code,
each plan in a fresh interpreter (``--child``, the tree first on the path), interleaved new /
old, ``--rounds`` times (part 4 once: ``--scale-rounds``): wall time, CPU time of all its
processes, the mission time, the driven length and the legs routed, side by side.

Wall times on a shared machine are inflated by the other processes; the CPU times (this
process and the workers' share for the arm moves) say what the planner itself spent.

Run: ``python benchmarks/missions.py [--quick] [--no-growth] [--no-baseline] [--no-scale]
[--rounds 3] [--cli | --cli-only] [--old-tree DIR] [--compare-only] [--scale-rounds 1]``
(``--quick``: growth and scale parts without verification; ``--compare-only``: only the
old / new comparison).
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from planner.machines import repo_root
from planner.mission import Mission, load_mission, plan_mission
from planner.mission.schema import SamplePoint
from planner.routing.site import load_site

STAGES = ("prepare", "schedule", "routing", "arm_moves", "timeline")


def spread_points(mission: Mission, n: int, seed: int = 0, min_gap_m: float = 8.0) -> Mission:
    """``n`` random points as :func:`_random_points`, each with a vehicle stop the router
    accepts (points without one are drawn again), so every grown mission is feasible."""
    from planner.mission import prepare_mission
    from planner.mission.legs import routable_stops
    from planner.routing import prepare_site

    out = _random_points(mission, n, seed, min_gap_m)
    for k in range(1, 20):
        prep = prepare_mission(out)
        stops = routable_stops(prep, prepare_site(prep.site, prep.terrain))
        bad = {st.point_id for st in stops if not st.candidates}
        if not bad:
            return out
        keep = [p for p in out.points if p.id not in bad]
        extra = _random_points(mission, len(bad), seed + 1000 * k, min_gap_m, avoid=keep)
        pts = [p.model_copy(update={"id": f"R{i:03d}"}) for i, p in enumerate(keep + extra.points)]
        out = mission.model_copy(update={"points": pts})
    raise RuntimeError(f"could not place {n} points with routable stops")


def _random_points(
    mission: Mission,
    n: int,
    seed: int,
    min_gap_m: float,
    avoid: list[SamplePoint] | None = None,
) -> Mission:
    """``n`` distinct random points across the site's open ground (open ground 8 m around
    each, ≥ ``min_gap_m`` apart, within 90 % of the radio range of the base), depths and soils
    drawn from the mission's."""
    site = load_site(mission.site.map)
    rng = np.random.default_rng(seed)
    minx, miny, maxx, maxy = site.boundary.bounds
    bx, by = site.frame.to_local(mission.base.lon_deg, mission.base.lat_deg)
    reach = 0.9 * mission.comms.range_m if mission.comms.range_m else math.inf
    xy: list[tuple[float, float]] = []
    for p in avoid or []:
        u, v = site.frame.to_local(p.lon_deg, p.lat_deg)
        xy.append((float(u), float(v)))
    pts: list[SamplePoint] = []
    angles = [k * math.pi / 4.0 for k in range(8)]
    for _ in range(200 * n):
        if len(pts) == n:
            break
        x, y = float(rng.uniform(minx, maxx)), float(rng.uniform(miny, maxy))
        if math.hypot(x - float(bx), y - float(by)) > reach:
            continue
        # open ground around it too (room for the vehicle's stop beside the point)
        ring = [(x + r * math.cos(a), y + r * math.sin(a)) for r in (4.0, 8.0) for a in angles]
        if site.where(x, y) != "open ground" or any(
            site.where(u, v) != "open ground" for u, v in ring
        ):
            continue
        if any(math.hypot(x - u, y - v) < min_gap_m for u, v in xy):
            continue
        src = mission.points[int(rng.integers(len(mission.points)))]
        lon, lat = site.frame.to_lonlat(x, y)
        xy.append((x, y))
        pts.append(
            SamplePoint(
                id=f"R{len(pts):03d}",
                lon_deg=float(lon),
                lat_deg=float(lat),
                depth_m=src.depth_m,
                soil=src.soil,
            )
        )
    if len(pts) < n:
        raise RuntimeError(f"only {len(pts)} of {n} points fit on the site's open ground")
    return mission.model_copy(update={"points": pts})


def _run(mission: Mission, workers: int | None = None) -> tuple[float, float, Any]:
    t0, c0 = time.perf_counter(), time.process_time()
    plan = plan_mission(mission, workers=workers)
    return time.perf_counter() - t0, time.process_time() - c0, plan


def _parallel(m27: Mission, rounds: int) -> None:
    """Part 2, twice: with the roadmap's edges kept on disk by earlier plans of the site (what
    a user's second plan sees), and cold (its own cache folder, the distance field kept, the
    edge memo removed before each run: the first plan on a site, where the workers share the
    pricing of the edges)."""
    cold_cache = Path(tempfile.mkdtemp(prefix="bench-parallel-"))
    before = os.environ.get("PLANNER_CACHE_DIR")
    try:
        for label in ("edge memo kept", "edge memo cold"):
            if label == "edge memo cold":
                os.environ["PLANNER_CACHE_DIR"] = str(cold_cache)
                _run(m27, workers=1)  # its distance field, not timed
            w1, w2 = [], []
            same = True
            for _ in range(rounds):  # interleaved rounds
                if label == "edge memo cold":
                    shutil.rmtree(cold_cache / "roadmap", ignore_errors=True)
                t1, _, p1 = _run(m27, workers=1)
                if label == "edge memo cold":
                    shutil.rmtree(cold_cache / "roadmap", ignore_errors=True)
                t2, _, p2 = _run(m27, workers=2)
                w1.append(t1)
                w2.append(t2)
                same = same and _same(p1, p2) and p1.total_duration_s == p2.total_duration_s
            s1, s2 = statistics.median(w1), statistics.median(w2)
            print(
                f"27 distinct random points, {label}: 1 worker {s1:.2f} s, 2 workers {s2:.2f} s "
                f"(medians of {rounds} interleaved rounds) -> speed-up {s1 / s2:.2f}x (target "
                f">= 1.6x); identical plans: {same}"
            )
    finally:
        if before is None:
            os.environ.pop("PLANNER_CACHE_DIR", None)
        else:
            os.environ["PLANNER_CACHE_DIR"] = before
        shutil.rmtree(cold_cache, ignore_errors=True)


def _stage_table(plan: Any) -> None:
    st = plan.stage_time_s
    cpu = {s: st.get(f"{s}_cpu", st.get(s, 0.0)) for s in STAGES}
    total = sum(cpu.values()) or 1.0
    print("  stage        wall s    CPU s   share of the CPU work")
    for s in STAGES:
        wall = st.get(s, 0.0)
        note = " (summed over the processes that planned them)" if s == "arm_moves" else ""
        print(f"  {s:10s} {wall:8.2f} {cpu[s]:8.2f}   {100.0 * cpu[s] / total:5.1f} %{note}")
    print(f"  after routing, waiting for the arm moves: {st.get('arm_moves_wait', 0.0):.2f} s wall")


def _same(a: Any, b: Any) -> bool:
    if a.total_duration_s != b.total_duration_s or list(a.moves) != list(b.moves):
        return False
    return all(
        np.array_equal(a.moves[k].result.trajectory.q, b.moves[k].result.trajectory.q)
        and np.array_equal(a.moves[k].result.max_current_A, b.moves[k].result.max_current_A)
        for k in a.moves
    )


def _options() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="growth and scale without verification")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds (default 3)")
    ap.add_argument("--cli", action="store_true", help="also time the planner plan command")
    ap.add_argument("--cli-only", action="store_true", help="only time the command")
    ap.add_argument(
        "--old-tree", metavar="DIR", help="a checkout of the old code (interleaved comparison)"
    )
    ap.add_argument("--no-baseline", action="store_true", help="skip the one-process baseline")
    ap.add_argument("--no-growth", action="store_true", help="skip the growth part")
    ap.add_argument("--no-scale", action="store_true", help="skip the 250-sample part")
    ap.add_argument("--compare-only", action="store_true", help="only old / new (--old-tree)")
    ap.add_argument("--scale-rounds", type=int, default=1, help="old / new rounds, 250 points")
    ap.add_argument("--child", metavar="N,SEED,WORKERS", help=argparse.SUPPRESS)
    return ap.parse_args()


def child(spec: str) -> None:
    """Plan one mission in this process and print its figures as one JSON line (``--child``:
    N = 0 is the bundled mission, else N distinct random points drawn with SEED; WORKERS = 0
    the default number)."""
    import json

    n, seed, workers = (int(v) for v in spec.split(","))
    mission = load_mission(repo_root() / "missions" / "auger_3x3.yaml")
    if n:
        mission = spread_points(mission, n, seed=seed)
    importlib.import_module("planner.trajectory.api")  # as part 1: not in the timed plan
    wall, _cpu, plan = _run(mission, workers=workers or None)  # 0: the default
    usage = [resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)]
    routed = [leg for leg in plan.legs if leg.route is not None]
    print(
        json.dumps(
            {
                "wall_s": wall,
                "cpu_all_s": sum(u.ru_utime + u.ru_stime for u in usage),
                "routing_s": plan.stage_time_s.get("routing", math.nan),
                "feasible": plan.feasible,
                "verified": plan.verified,
                "mission_s": plan.total_duration_s,
                "driven_m": sum(leg.length_m for leg in routed if leg.feasible),
                "legs": len(plan.legs),
                "trips": len(plan.trips),
            }
        )
    )


def compare_old(old_tree: Path, rounds: int, scale_rounds: int, scale: bool) -> None:
    """Parts 1, 2 and 4 on this code and on ``old_tree``, interleaved (module docstring)."""
    import json

    new_tree = Path(__file__).resolve().parents[1]
    here = Path(__file__).resolve()
    specs = [("bundled 9 samples, default workers", "0,0,0", rounds)]
    specs += [(f"27 distinct random points, {w} worker(s)", f"27,27,{w}", rounds) for w in (1, 2)]
    if scale:
        specs.append(("250 distinct random points, default workers", "250,250,0", scale_rounds))
    for label, spec, n_rounds in specs:
        runs: dict[str, list[dict[str, Any]]] = {"new": [], "old": []}
        loads = []
        for _ in range(n_rounds):
            for name, tree in (("new", new_tree), ("old", old_tree)):
                loads.append(os.getloadavg()[0])
                env = {**os.environ, "PYTHONPATH": str(tree)}
                res = subprocess.run(
                    [sys.executable, str(here), "--child", spec],
                    cwd=tree,
                    env=env,
                    capture_output=True,
                    check=False,
                )
                if res.returncode != 0:
                    raise SystemExit(f"{name} {spec}: {res.stderr.decode()[-800:]}")
                runs[name].append(json.loads(res.stdout.decode().strip().splitlines()[-1]))
        print(f"{label} (load average {min(loads):.1f}–{max(loads):.1f}, {n_rounds} round(s)):")
        for name, rs in runs.items():
            med = {k: statistics.median(r[k] for r in rs) for k in ("wall_s", "cpu_all_s")}
            r0 = rs[0]
            walls = ", ".join(f"{r['wall_s']:.2f}" for r in rs)
            print(
                f"  {name}: {med['wall_s']:7.2f} s wall, {med['cpu_all_s']:7.2f} s CPU in all "
                f"processes (walls {walls}); mission "
                f"{r0['mission_s']:.1f} s, driven {r0['driven_m']:.0f} m, {r0['legs']} legs, "
                f"{r0['trips']} trips, feasible={r0['feasible']} verified={r0['verified']}"
            )
        w_new = statistics.median(r["wall_s"] for r in runs["new"])
        w_old = statistics.median(r["wall_s"] for r in runs["old"])
        print(f"  speed-up old / new: {w_old / w_new:.2f}x")


def _print_plan(label: str, wall: float, plan: Any) -> None:
    method = plan.schedule.method if plan.schedule else "-"
    bad = [v.where for v in plan.violations][:3]
    print(
        f"  {label}: {wall:7.2f} s, {len(plan.trips)} trips, feasible={plan.feasible} "
        f"verified={plan.verified}, schedule {method}, "
        f"{plan.cache.get('misses', 0)} distinct arm moves" + (f", failed: {bad}" if bad else "")
    )


def _timed(cmd: list[str], tree: Path, cwd: Path, cache: Path | None = None) -> tuple[float, float]:
    """(wall s, CPU s of the command and its children) of one run of ``cmd`` with ``tree``
    first on the path (``cache``: as ``PLANNER_CACHE_DIR``)."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    if cache is not None:
        env["PLANNER_CACHE_DIR"] = str(cache)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(cmd)} failed: {res.stderr.decode()[-800:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def cli_times(rounds: int, old_tree: Path | None) -> None:
    """Part 0 (module docstring): the command's wall time, interleaved with its baselines."""
    py = sys.executable
    new_tree = Path(__file__).resolve().parents[1]  # this checkout (repo_root() is its data)
    out = Path(tempfile.mkdtemp(prefix="bench_cli_"))
    trees = {"new": new_tree, **({"old": old_tree} if old_tree is not None else {})}
    # "new, cold edges": a cache folder of its own whose distance field is kept but whose
    # roadmap edge memo, kept arm moves and kept move CSVs are removed before each run (the
    # first plan of a mission on a site, or after an edit of the planner's code)
    cold = "new, cold edges"
    cold_cache = out / "cache"
    runs: dict[str, list[tuple[float, float]]] = {
        k: [] for k in ("python -c pass", "new", cold, *list(trees)[1:])
    }
    loads = []

    def plan(name: str, tree: Path, cache: Path | None = None) -> tuple[float, float]:
        shutil.rmtree(out / "plan", ignore_errors=True)
        cmd = [py, "-m", "planner.cli.main", "plan", "missions/auger_3x3.yaml"]
        cmd += ["--out", str(out / "plan"), "--no-progress"]
        return _timed(cmd, tree, tree, cache)

    try:
        plan(cold, new_tree, cold_cache)  # its distance field, not timed
        for _ in range(rounds):
            loads.append(os.getloadavg()[0])
            runs["python -c pass"].append(_timed([py, "-c", "pass"], new_tree, new_tree))
            for name, tree in trees.items():
                runs[name].append(plan(name, tree))
            for kept in ("roadmap", "moves", "csv"):
                shutil.rmtree(cold_cache / kept, ignore_errors=True)
            runs[cold].append(plan(cold, new_tree, cold_cache))
    finally:
        shutil.rmtree(out, ignore_errors=True)
    med = {k: statistics.median(w for w, _ in v) for k, v in runs.items()}
    print(
        f"planner plan missions/auger_3x3.yaml --out DIR, warm caches, median of {rounds} "
        f"interleaved rounds (load average {min(loads):.1f}–{max(loads):.1f}):"
    )
    for k, v in runs.items():
        walls = ", ".join(f"{w:.2f}" for w, _ in v)
        cpu = statistics.median(c for _, c in v)
        print(f"  {k:16s} {med[k]:6.2f} s wall (runs: {walls}), {cpu:.2f} s CPU in all processes")
    print(f"  target <= 3 s wall: {'met' if med['new'] <= 3.0 else 'not met'}")
    if "old" in med:
        print(f"  speed-up old / new: {med['old'] / med['new']:.2f}x")


def main() -> None:
    opts = _options()
    if opts.child:
        child(opts.child)
        return
    quick = opts.quick
    rounds = opts.rounds
    path = repo_root() / "missions" / "auger_3x3.yaml"
    mission = load_mission(path)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    if opts.cli or opts.cli_only:
        old = opts.old_tree
        cli_times(rounds, Path(old) if old else None)
        if opts.cli_only:
            return
    if opts.old_tree:
        compare_old(Path(opts.old_tree), rounds, opts.scale_rounds, not opts.no_scale)
        if opts.compare_only:
            return
    # the trajectory stack (toppra, CasADi, matplotlib) is loaded once per process, before the
    # pool forks: loaded here first, so that neither timed plan below pays it
    t0 = time.perf_counter()
    importlib.import_module("planner.trajectory.api")
    print(f"import of the trajectory stack (once per process): {time.perf_counter() - t0:.2f} s")
    wall, cpu, plan = _run(mission)
    print(
        f"bundled 9-sample auger mission, fully verified: {wall:.2f} s wall "
        f"(in-process plan_mission; the command adds its imports and outputs), {cpu:.2f} s CPU "
        f"here + {plan.stage_time_s.get('arm_moves_cpu', 0.0):.2f} s CPU on arm moves in all "
        "processes"
    )
    print(
        f"  feasible={plan.feasible} verified={plan.verified} "
        f"mission time {plan.total_duration_s:.1f} s, cache {plan.cache}"
    )
    _stage_table(plan)
    if not opts.no_baseline:
        wall1, cpu1, plan1 = _run(mission, workers=1)
        print(
            f"  baseline, one process: {wall1:.2f} s wall, {cpu1:.2f} s CPU (arm moves "
            f"{plan1.stage_time_s.get('arm_moves_cpu', 0.0):.2f} s) -> speed-up "
            f"{wall1 / wall:.2f}x; identical plan: {_same(plan, plan1)}"
        )
        m27 = spread_points(mission, 27, seed=27)
        _parallel(m27, rounds)
    growth = mission
    if quick:
        growth = load_mission(path, {"planning.verify": False})
    if not opts.no_growth:
        times = {}
        for n in (3, 9, 27, 81):
            wall_n, _, plan_n = _run(spread_points(growth, n, seed=n))
            times[n] = wall_n
            _print_plan(f"{n:3d} distinct random samples", wall_n, plan_n)
        for n, t in times.items():
            print(f"  growth {n:3d}/3 samples = {n / 3:5.1f}x -> time ratio {t / times[3]:5.2f}x")
        ns = np.log(np.array(list(times)))
        k = float(np.polyfit(ns, np.log(np.array(list(times.values()))), 1)[0])
        print(f"  growth exponent: time ∝ samples^{k:.2f} (fit over 3–81 samples)")
    if not opts.no_scale:
        wall_250, _, plan_250 = _run(spread_points(growth, 250, seed=250))
        _print_plan("250 distinct random samples (target <= 60 s)", wall_250, plan_250)


if __name__ == "__main__":
    main()
