"""``planner plan MISSION.yaml --out DIR``, ``planner check MISSION.yaml`` and ``planner demo``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from planner.cli.common import EXIT_INFEASIBLE, cli_errors
from planner.machines import repo_root
from planner.mission import load_mission, plan_mission, prepare_mission, write_outputs
from planner.mission.plan import MissionPlan

__all__ = ["DEMO_MISSION", "DEMO_OUT", "demo_mission", "register"]

DEMO_MISSION = "auger_3x3.yaml"
"""The bundled mission ``planner demo`` plans (in ``missions/``)."""
DEMO_OUT = Path("out") / "demo"
"""Where ``planner demo`` writes (relative to the working directory)."""


def _summary(plan: MissionPlan, out: Path) -> str:
    verdict = (
        "feasible, verified"
        if plan.verified
        else ("feasible, NOT fully verified" if plan.feasible else "NOT feasible")
    )
    wall = plan.stage_time_s.get("total", float("nan"))
    lines = [
        f"{plan.mission.name}: {verdict}; {plan.total_duration_s:.0f} s "
        f"({plan.total_duration_s / 60.0:.1f} min), {len(plan.trips)} trips, "
        f"{len(plan.samples)} samples; binding: {plan.binding_constraint} ({plan.binding_where})",
        f"planned in {wall:.1f} s ({plan.cache.get('misses', 0)} distinct arm moves, "
        f"{plan.cache.get('hits', 0)} reused)",
    ]
    for v in plan.violations[:10]:
        lines.append(f"  {v['constraint']} at {v['where']}: {v['message']}")
    if len(plan.violations) > 10:
        lines.append(f"  ... {len(plan.violations) - 10} more in plan.json")
    lines.append(f"wrote {out}/plan.json, {out}/trajectories/; report: {out}/report.html")
    return "\n".join(lines)


def demo_mission(out_dir: Path = DEMO_OUT, workers: int | None = None) -> MissionPlan:
    """Plan the bundled auger mission (``missions/auger_3x3.yaml``), write its outputs to
    ``out_dir`` and print a short summary (feasible, total time, trips, samples, the report)."""
    mission = load_mission(repo_root() / "missions" / DEMO_MISSION)
    plan = plan_mission(mission, workers=workers)
    write_outputs(plan, Path(out_dir))
    typer.echo(_summary(plan, Path(out_dir)))
    return plan


_WORKERS_HELP = "processes routing legs and planning arm moves (default: one per CPU, ≤ 4)"


def register(app: typer.Typer) -> None:
    """Add ``plan``, ``check`` and ``demo`` to ``app``."""

    @app.command("plan")
    @cli_errors
    def plan_cmd(
        mission_file: Annotated[Path, typer.Argument(help="mission YAML file")],
        out: Annotated[Path, typer.Option("--out", help="output folder (replaced whole)")],
        seed: Annotated[int | None, typer.Option("--seed", help="override planning.seed")] = None,
        no_report: Annotated[bool, typer.Option("--no-report", help="skip report.html")] = False,
        workers: Annotated[int | None, typer.Option("--workers", help=_WORKERS_HELP)] = None,
    ) -> None:
        """Plan a mission: plan.json, trajectories/ and report.html in OUT.

        Exit 0 feasible, 1 not feasible (plan.json says where and why), 2 bad input.
        """
        overrides = {"planning.seed": seed} if seed is not None else None
        mission = load_mission(mission_file, overrides)
        plan = plan_mission(mission, workers=workers)
        write_outputs(plan, out, report=not no_report)
        typer.echo(_summary(plan, out))
        if not plan.feasible:
            raise typer.Exit(EXIT_INFEASIBLE)

    @app.command("check")
    @cli_errors
    def check_cmd(
        mission_file: Annotated[Path, typer.Argument(help="mission YAML file")],
    ) -> None:
        """Validate a mission file (schema, site, points, machines) without planning."""
        mission = load_mission(mission_file)
        prep = prepare_mission(mission)
        no_stop = [s.point_id for s in prep.stops if not s.candidates]
        typer.echo(
            f"{mission_file}: valid {mission.mode} mission '{mission.name}', "
            f"{len(mission.points)} points, arm {prep.arm.name}, vehicle {prep.vehicle.name}"
        )
        if no_stop:
            typer.echo(f"warning: no valid vehicle stop for points {', '.join(no_stop)}", err=True)
            raise typer.Exit(EXIT_INFEASIBLE)

    @app.command("demo")
    @cli_errors
    def demo_cmd(
        out: Annotated[Path, typer.Option("--out", help="output folder")] = DEMO_OUT,
        workers: Annotated[int | None, typer.Option("--workers", help=_WORKERS_HELP)] = None,
    ) -> None:
        """Plan the bundled 9-sample auger mission into out/demo/ and summarise it."""
        plan = demo_mission(out, workers)
        if not plan.feasible:
            raise typer.Exit(EXIT_INFEASIBLE)
