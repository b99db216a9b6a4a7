"""``planner warmup``: compile the numba kernels into their on-disk cache, once, at setup.

The planner's inner loops (the arm simulator's compiled engine, the joint simulator, the
routing validity checks, the toppra path dynamics) are numba functions with ``cache=True``:
compiled on their first call and kept on disk. Compiled inside a user's first ``planner plan``,
they would cost about 45 s there, silently. ``make setup`` (and so ``make demo``/``make test``)
runs this command instead, which plans one sample of each bundled mission (one per operating
mode, so every kernel the mission stage calls is compiled with the types it is called with) in
this process, writes nothing, and prints a line per step. Run again, it only loads the cache
(a few seconds).
"""

from __future__ import annotations

import time

import typer

__all__ = ["register", "warm_up"]

_MISSIONS = ("auger_3x3.yaml", "trailer_ablation.yaml")
"""Bundled missions (in ``missions/``), one per operating mode, cut to one sample each."""


def warm_up(echo: bool = True) -> float:
    """Compile (or load) every numba kernel a mission plan calls; returns the wall time, s."""
    t_all = time.perf_counter()

    def say(msg: str) -> None:
        if echo:
            typer.echo(msg, err=True)

    say("planner warmup: compiling the numba kernels into their cache (once; about a minute)")
    t0 = time.perf_counter()
    from planner.machines import repo_root
    from planner.mission import load_mission, plan_mission

    say(f"  [1/{len(_MISSIONS) + 1}] imports: {time.perf_counter() - t0:.1f} s")
    for k, name in enumerate(_MISSIONS, start=2):
        t0 = time.perf_counter()
        mission = load_mission(repo_root() / "missions" / name)
        one = mission.model_copy(update={"points": list(mission.points[:1])})
        plan_mission(one, workers=1)
        say(
            f"  [{k}/{len(_MISSIONS) + 1}] one sample of {name} ({mission.mode}), planned and "
            f"verified: {time.perf_counter() - t0:.1f} s"
        )
    # The arm level as a controller calls it (the compiled toppra, path-shape search and
    # verification kernels; the online step's limits): one move per bundled arm.
    t0 = time.perf_counter()
    import numpy as np

    from planner.machines.loader import load_arm
    from planner.trajectory import plan_move
    from planner.trajectory.online import OnlineMotion

    for arm_name in ("trailer_arm", "auger_arm"):
        arm = load_arm(arm_name)
        lo = np.array([j.lower.v for j in arm.joints])
        hi = np.array([j.upper.v for j in arm.joints])
        lo, hi = np.maximum(lo, -1.0), np.minimum(hi, 1.0)
        plan_move(arm, lo + 0.2 * (hi - lo), lo + 0.8 * (hi - lo))
        OnlineMotion(arm)
    say(f"  arm moves and the online step: {time.perf_counter() - t0:.1f} s")
    total = time.perf_counter() - t_all
    say(f"planner warmup: done in {total:.1f} s; later runs load the compiled kernels")
    return total


def register(app: typer.Typer) -> None:
    """Add ``warmup`` to ``app``."""

    @app.command("warmup")
    def warmup_cmd() -> None:
        """Compile the numba kernels into their on-disk cache (make setup runs this once)."""
        from planner.cli.common import cli_errors

        cli_errors(warm_up)()
