"""``planner plan MISSION.yaml --out DIR``, ``planner check MISSION.yaml`` and ``planner demo``."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from planner.cli.common import EXIT_INFEASIBLE, JsonOption, cli_errors, emit_json, is_stdout, say
from planner.cli.progress import StageProgress
from planner.data import example_mission
from planner.mission.loading import load_mission
from planner.mission.merit import figures_of_merit_of
from planner.mission.messages import naming_mission_file
from planner.mission.prepare import prepare_mission
from planner.mission.reach import comms_unreachable
from planner.mission.report_writer import ReportWriter
from planner.outputs import check_output_dir
from planner.procs import import_when_forked, stop_workers_on_signals

if TYPE_CHECKING:  # planning is imported where a command plans: `planner check` plans nothing
    from planner.mission.plan import MissionPlan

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
    if not plan.feasible and plan.violations:  # the headline names the cause
        verdict = f"NOT feasible: {plan.violations[0].message}"
    wall = plan.stage_time_s.get("total")
    lines = [
        f"{plan.mission.name}: {verdict}; {plan.total_duration_s:.0f} s "
        f"({plan.total_duration_s / 60.0:.1f} min), {len(plan.trips)} trips, "
        f"{len(plan.samples)} samples; binding: {plan.binding_constraint} ({plan.binding_where})",
    ]
    lines.insert(1, figures_of_merit_of(plan).headline())
    if wall is not None:
        lines.append(
            f"planned in {wall:.1f} s ({plan.cache.get('misses', 0)} distinct arm moves, "
            f"{plan.cache.get('hits', 0)} reused)"
        )
    # "time_budget": the search stopped on the wall clock, so the leg may differ run to run
    capped = [leg.index for leg in plan.legs if leg.route and leg.route.stopped_by == "time_budget"]
    if capped:  # the plan may then depend on the machine's load
        lines.append(
            f"note: the route search of leg(s) {', '.join(map(str, capped))} stopped on the "
            "wall-clock cap planning.route_time_budget_s, not on its iteration cap: "
            "these legs can differ from run to run (remove the cap to make them repeatable)"
        )
    for v in plan.violations[:10]:
        lines.append(f"  {v.constraint} at {v.where}: {v.message}")
    if len(plan.violations) > 10:
        lines.append(f"  ... {len(plan.violations) - 10} more in plan.json")
    lines.append(
        f"wrote {out}/plan.json, {out}/plan.geojson, {out}/trajectories/; report: {out}/report.html"
    )
    return "\n".join(lines)


def summary_json(plan: MissionPlan, out: Path) -> dict[str, object]:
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
    force: bool = False,
) -> MissionPlan:
    """Plan the bundled auger mission (``missions/auger_3x3.yaml``), write its outputs to
    ``out_dir``, the report's figures as PNG to ``figures`` (default ``out_dir/figures``) and
    print a short summary (feasible, total time, trips, samples, the report)."""
    from planner.mission.figures import write_figures
    from planner.mission.kept_moves import KeptCsvs, KeptMoves
    from planner.mission.outputs import write_outputs
    from planner.mission.plan import plan_mission

    mission = load_mission(example_mission(DEMO_MISSION))
    check_output_dir(Path(out_dir), "plan", force)  # refused before planning, not after
    kept, csvs = KeptMoves.default(), KeptCsvs.default()
    with stop_workers_on_signals():
        plan = plan_mission(mission, workers=workers, keeper=kept)
        write_outputs(plan, Path(out_dir), force=force, kept_csvs=csvs)
    for cache in (kept, csvs):
        if cache is not None:
            cache.evict()
    pngs = write_figures(plan, figures if figures is not None else Path(out_dir) / "figures")
    emit_json({**summary_json(plan, Path(out_dir)), "figures": [str(p) for p in pngs]}, json_out)
    say(_summary(plan, Path(out_dir)), json_out)
    say(f"figures: {', '.join(str(p) for p in pngs)}", json_out)
    return plan


_WORKERS_HELP = "processes routing legs and planning arm moves (default: one per CPU, ≤ 4)"
_OUT_HELP = (
    "output folder: new, empty, or an earlier plan output (only the files planner wrote there "
    "are replaced)"
)
_FORCE_HELP = "write into a non-empty folder that is not a plan output (no file in it is removed)"


def register(app: typer.Typer) -> None:
    """Add ``plan``, ``check`` and ``demo`` to ``app``."""

    @app.command("plan")
    @cli_errors
    def plan_cmd(
        mission_file: Annotated[Path, typer.Argument(help="mission YAML file")],
        out: Annotated[Path, typer.Option("--out", help=_OUT_HELP)],
        seed: Annotated[int | None, typer.Option("--seed", help="override planning.seed")] = None,
        no_report: Annotated[bool, typer.Option("--no-report", help="skip report.html")] = False,
        workers: Annotated[int | None, typer.Option("--workers", help=_WORKERS_HELP)] = None,
        json_out: JsonOption = None,
        no_progress: Annotated[
            bool, typer.Option("--no-progress", help="no progress display on stderr")
        ] = False,
        force: Annotated[bool, typer.Option("--force", help=_FORCE_HELP)] = False,
    ) -> None:
        """Plan a mission: plan.json, trajectories/ and report.html in OUT.

        Exit 0 feasible, 1 not feasible (plan.json says where and why), 2 bad input.
        """
        overrides = {"planning.seed": seed} if seed is not None else None
        check_output_dir(out, "plan", force)  # refused before planning, not after
        show = not no_progress and not is_stdout(json_out)
        writer: ReportWriter | None = None
        try:
            with naming_mission_file(mission_file), stop_workers_on_signals():
                if not no_report:  # forked first: it imports matplotlib on the idle core
                    writer = ReportWriter.start()
                    if writer is None:  # else imported in this process while the workers plan
                        import_when_forked("planner.mission.report")
                from planner.mission.kept_moves import KeptCsvs, KeptMoves
                from planner.mission.outputs import write_outputs
                from planner.mission.plan import plan_mission

                kept = KeptMoves.default()  # the arm moves of earlier plans, and this plan's
                csvs = KeptCsvs.default()
                mission = load_mission(mission_file, overrides)
                with StageProgress(mission.name, enabled=show) as bar:
                    plan = plan_mission(mission, progress=bar, workers=workers, keeper=kept)
                    bar("writing outputs")
                    write_outputs(
                        plan,
                        out,
                        report=not no_report,
                        force=force,
                        forked=True,
                        kept_csvs=csvs,
                        report_writer=writer,
                    )
        except KeyboardInterrupt:  # Ctrl-C: the workers are stopped, nothing half written
            typer.echo(f"interrupted: nothing half written in {out}", err=True)
            raise typer.Exit(130) from None
        finally:
            if writer is not None:  # (it has ended, unless planning stopped first)
                writer.stop()
        for cache in (kept, csvs):
            if cache is not None:
                cache.evict()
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
        with naming_mission_file(mission_file):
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
        far = comms_unreachable(prep)
        for u in far:
            typer.echo(f"warning: {u.message}", err=True)
        if no_stop:
            say(f"warning: no valid vehicle stop for points {', '.join(no_stop)}", err=True)
        if no_stop or far:
            raise typer.Exit(EXIT_INFEASIBLE)

    @app.command("demo")
    @cli_errors
    def demo_cmd(
        out: Annotated[Path, typer.Option("--out", help=_OUT_HELP)] = DEMO_OUT,
        workers: Annotated[int | None, typer.Option("--workers", help=_WORKERS_HELP)] = None,
        figures: Annotated[
            Path | None,
            typer.Option("--figures", help="folder for the PNG figures (default OUT/figures)"),
        ] = None,
        json_out: JsonOption = None,
        force: Annotated[bool, typer.Option("--force", help=_FORCE_HELP)] = False,
    ) -> None:
        """Plan the bundled 9-sample auger mission into out/demo/ and summarise it."""
        plan = demo_mission(out, workers, figures, json_out, force)
        if not plan.feasible:
            raise typer.Exit(EXIT_INFEASIBLE)
