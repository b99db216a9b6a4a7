"""``planner plan MISSION.yaml --out DIR``, ``planner check MISSION.yaml`` and ``planner demo``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from planner.cli.common import EXIT_INFEASIBLE, JsonOption, cli_errors, emit_json, is_stdout, say
from planner.cli.progress import StageProgress
from planner.data import example_mission
from planner.mission import MissionPlan, load_mission, plan_mission, prepare_mission, write_outputs
from planner.mission.merit import figures_of_merit_of

__all__ = ["DEMO_MISSION", "DEMO_OUT", "demo_mission", "register", "summary_json"]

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
    lines.insert(1, figures_of_merit_of(plan).headline())
    for v in plan.violations[:10]:
        lines.append(f"  {v.constraint} at {v.where}: {v.message}")
    if len(plan.violations) > 10:
        lines.append(f"  ... {len(plan.violations) - 10} more in plan.json")
    lines.append(
        f"wrote {out}/plan.json, {out}/plan.geojson, {out}/trajectories/; report: {out}/report.html"
    )
    return "\n".join(lines)


def summary_json(plan: MissionPlan, out: Path) -> dict[str, Any]:
    """The ``--json`` document of ``plan``/``demo``: the verdict and headline numbers (SI);
    the whole plan is in ``OUT/plan.json``."""
    return {
        "mission": plan.mission.name,
        "feasible": plan.feasible,
        "verified": plan.verified,
        "total_duration_s": plan.total_duration_s,
        "trips": len(plan.trips),
        "samples": len(plan.samples),
        "binding_constraint": plan.binding_constraint,
        "binding_where": plan.binding_where,
        "violations": len(plan.violations),
        "planning_time_s": plan.stage_time_s.get("total"),
        "figures_of_merit": plan.figures_of_merit().model_dump(mode="json"),
        "out": str(out),
        "plan_json": str(out / "plan.json"),
    }


def demo_mission(
    out_dir: Path = DEMO_OUT,
    workers: int | None = None,
    figures: Path | None = None,
    json_out: Path | None = None,
) -> MissionPlan:
    """Plan the bundled auger mission (``missions/auger_3x3.yaml``), write its outputs to
    ``out_dir``, the report's figures as PNG to ``figures`` (default ``out_dir/figures``) and
    print a short summary (feasible, total time, trips, samples, the report)."""
    from planner.mission.figures import write_figures

    mission = load_mission(example_mission(DEMO_MISSION))
    plan = plan_mission(mission, workers=workers)
    write_outputs(plan, Path(out_dir))
    pngs = write_figures(plan, figures if figures is not None else Path(out_dir) / "figures")
    emit_json({**summary_json(plan, Path(out_dir)), "figures": [str(p) for p in pngs]}, json_out)
    say(_summary(plan, Path(out_dir)), json_out)
    say(f"figures: {', '.join(str(p) for p in pngs)}", json_out)
    return plan


_WORKERS_HELP = "processes planning arm moves, this one included (default: one per CPU, ≤ 4)"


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
        json_out: JsonOption = None,
        no_progress: Annotated[
            bool, typer.Option("--no-progress", help="no progress display on stderr")
        ] = False,
    ) -> None:
        """Plan a mission: plan.json, trajectories/ and report.html in OUT.

        Exit 0 feasible, 1 not feasible (plan.json says where and why), 2 bad input.
        """
        overrides = {"planning.seed": seed} if seed is not None else None
        mission = load_mission(mission_file, overrides)
        show = not no_progress and not is_stdout(json_out)
        with StageProgress(mission.name, enabled=show) as bar:
            plan = plan_mission(mission, progress=bar, workers=workers)
            bar("writing outputs")
            write_outputs(plan, out, report=not no_report)
        emit_json(summary_json(plan, out), json_out)
        say(_summary(plan, out), json_out)
        if not plan.feasible:
            raise typer.Exit(EXIT_INFEASIBLE)

    @app.command("check")
    @cli_errors
    def check_cmd(
        mission_file: Annotated[Path, typer.Argument(help="mission YAML file")],
        json_out: JsonOption = None,
    ) -> None:
        """Validate a mission file (schema, site, points, machines) without planning."""
        mission = load_mission(mission_file)
        prep = prepare_mission(mission)
        no_stop = [s.point_id for s in prep.stops if not s.candidates]
        emit_json(
            {
                "file": str(mission_file),
                "valid": True,
                "mission": mission.name,
                "mode": mission.mode,
                "points": len(mission.points),
                "arm": prep.arm.name,
                "vehicle": prep.vehicle.name,
                "points_without_stop": no_stop,
            },
            json_out,
        )
        say(
            f"{mission_file}: valid {mission.mode} mission '{mission.name}', "
            f"{len(mission.points)} points, arm {prep.arm.name}, vehicle {prep.vehicle.name}",
            json_out,
        )
        if no_stop:
            say(f"warning: no valid vehicle stop for points {', '.join(no_stop)}", err=True)
            raise typer.Exit(EXIT_INFEASIBLE)

    @app.command("demo")
    @cli_errors
    def demo_cmd(
        out: Annotated[Path, typer.Option("--out", help="output folder")] = DEMO_OUT,
        workers: Annotated[int | None, typer.Option("--workers", help=_WORKERS_HELP)] = None,
        figures: Annotated[
            Path | None,
            typer.Option("--figures", help="folder for the PNG figures (default OUT/figures)"),
        ] = None,
        json_out: JsonOption = None,
    ) -> None:
        """Plan the bundled 9-sample auger mission into out/demo/ and summarise it."""
        plan = demo_mission(out, workers, figures, json_out)
        if not plan.feasible:
            raise typer.Exit(EXIT_INFEASIBLE)
