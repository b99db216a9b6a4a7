"""``planner batch``: run a feasibility study (a parameter sweep) and write its results table."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from planner.cli.common import JsonOption, cli_errors, emit_json, is_stdout, say

__all__ = ["register"]


def register(app: typer.Typer) -> None:
    """Add the command to ``app``."""

    @app.command("batch")
    @cli_errors
    def batch(
        study_file: Annotated[Path, typer.Argument(help="study file (YAML)")],
        out: Annotated[
            Path | None, typer.Option("--out", help="results folder (rerun it to resume)")
        ] = None,
        workers: Annotated[
            int | None,
            typer.Option("--workers", help="local worker processes (default: every core)"),
        ] = None,
        scheduler: Annotated[
            str | None,
            typer.Option("--scheduler", help="Dask scheduler address, e.g. tcp://host:8786"),
        ] = None,
        dry_run: Annotated[
            bool, typer.Option("--dry-run", help="check the study and count its cases only")
        ] = False,
        json_out: JsonOption = None,
        force: Annotated[
            bool,
            typer.Option(
                "--force",
                help="continue a folder started by a changed study (keeps unchanged cases)",
            ),
        ] = False,
        no_progress: Annotated[bool, typer.Option("--no-progress", help="no progress bar")] = False,
    ) -> None:
        """Run every case of a study; results in OUT/results.parquet, plots in OUT/summary.html.

        Exit 0 when every case is recorded (infeasible and failed cases included), 2 for a bad
        study file or folder, 130 when interrupted (rerun the same command to continue).
        """
        # Imported here so that `planner --help` stays fast.
        from planner.batch.loading import load_study
        from planner.batch.runner import run_study
        from planner.batch.study import expand_cases
        from planner.errors import InputError

        study, path = load_study(study_file)
        cases = expand_cases(study, path)
        if dry_run:
            emit_json({"cases": len(cases)}, json_out)
            say(f"{study.name}: {len(cases)} cases", json_out)
            return
        if out is None:
            raise InputError("--out is required", "give the results folder: --out DIR")
        from planner.procs import stop_workers_on_signals

        with stop_workers_on_signals():  # SIGTERM / Ctrl-C: the workers end first
            run = run_study(
                study,
                path,
                out,
                workers=workers,
                scheduler=scheduler,
                force=force,
                progress=not no_progress and not is_stdout(json_out),
                cases=cases,
            )
        summary = {
            "study": study.name,
            "out": str(run.out_dir),
            "cases": run.n_cases,
            "computed": run.n_computed,
            "skipped": run.n_skipped,
            "feasible": run.n_feasible,
            "errors": run.n_errors,
            "elapsed_s": run.elapsed_s,
            "backend": run.backend,
        }
        emit_json(summary, json_out)
        say(
            f"{study.name}: {run.n_cases} cases ({run.n_computed} computed, "
            f"{run.n_skipped} already done): {run.n_feasible} feasible, {run.n_errors} "
            f"errors; {out / 'results.parquet'}, {out / 'summary.html'}",
            json_out,
        )
