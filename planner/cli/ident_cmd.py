"""``planner identify`` and ``planner discrepancy``: joint models from logs."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
import yaml
from rich.console import Console
from rich.table import Table

from planner.cli.common import cli_errors, write_json
from planner.errors import InputError, ModelFileError
from planner.ident.chapter7 import Chapter7Result, identify_chapter7, table_rows
from planner.ident.discrepancy import (
    DiscrepancyResult,
    corrected_model_document,
    diagnose_dataset,
    load_check,
    simulate_run,
)
from planner.ident.logs import JointDataset, read_dataset
from planner.machines import load_arm, repo_root
from planner.sim.joint import JointParams

__all__ = ["demo_dataset_dir", "demo_identification", "register"]


def demo_dataset_dir() -> Path:
    """The bundled example data set (made by our simulator, forearm, no hidden effect)."""
    return repo_root() / "missions" / "joint_logs" / "trailer_forearm"


def _print_table(res: Chapter7Result, title: str, console: Console) -> None:
    table = Table(title=title)
    for col in ("parameter", "symbol", "SI", "oz-in"):
        table.add_column(col)
    for row in table_rows(res):
        table.add_row(*row)
    console.print(table)
    used = [s for s in res.steps if s.used]
    console.print(
        f"dead band V_A: +{res.dead_band_pos_V:.4f} V / {res.dead_band_neg_V:.4f} V; "
        f"slopes {res.slope_pos_V_s_per_rad:.5f} / {res.slope_neg_V_s_per_rad:.5f} V·s/rad; "
        f"{len(used)} of {len(res.steps)} step runs used"
    )
    for s in res.steps:
        if not s.used:
            console.print(f"  not used: {s.run}: {s.note}")


def demo_identification(console: Console | None = None) -> Chapter7Result:
    """Identify the bundled example data set by the chapter-7 method and print the table."""
    con = console or Console(width=120)
    ds = read_dataset(demo_dataset_dir())
    res = identify_chapter7(ds)
    _print_table(res, f"Table 7.1-style identification: {ds.joint} ({ds.path.name})", con)
    return res


def _nominal_model(ds: JointDataset, arm: str) -> tuple[JointParams | None, str]:
    try:
        model = load_arm(arm)
    except ModelFileError as exc:
        raise InputError(f"--arm {arm}: {exc}") from exc
    if ds.joint not in [j.name for j in model.joints]:
        return None, f"{model.name} has no joint {ds.joint!r}: started from chapter 7 alone"
    return JointParams.from_arm(model, ds.joint), f"nominal start: {model.name}.{ds.joint}"


def _print_discrepancy(res: DiscrepancyResult, console: Console) -> None:
    console.print(f"[bold]{res.joint}[/bold] ({res.dataset})")
    reg = Table(title="Where the nominal model disagrees (velocity residual by regime)")
    for col in ("regime", "samples", "residual share", "RMS rad/s"):
        reg.add_column(col)
    for r in res.regimes:
        reg.add_row(
            r.regime,
            f"{100 * r.share_of_samples:.1f} %",
            f"{100 * r.share_of_residual:.1f} %",
            f"{r.rms_velocity_residual_rad_per_s:.4g}",
        )
    console.print(reg)
    ind = res.indicators
    console.print(
        "torque residual: by motor angle "
        f"{100 * ind.get('ripple_amplitude_rel', 0.0):.1f} % of friction at "
        f"{ind.get('ripple_cycles_per_rev', 0.0):.0f} cycles/rev "
        f"(peak/median {ind.get('ripple_peak_over_median', 0.0):.1f}); by joint angle "
        f"{100 * ind.get('joint_angle_amplitude_rel', 0.0):.1f} %; low-speed excess "
        f"{100 * ind.get('low_speed_excess_rel', 0.0):.1f} %"
    )
    console.print(f"diagnosis ranking: {', '.join(res.ranking)}")
    cand = Table(
        title=f"Candidates refitted, judged on held-out runs ({', '.join(res.held_out_runs)})"
    )
    for col in ("effect", "params", "held-out gap rad", "fit gap rad", "score"):
        cand.add_column(col)
    cand.add_row("none", "0", f"{res.gap_before:.5f}", "", "0")
    for c in res.candidates:
        cand.add_row(
            c.name, str(c.n_params), f"{c.held_out_gap:.5f}", f"{c.fit_gap:.5f}", f"{c.score:+.3f}"
        )
    console.print(cand)
    console.print(f"[bold]missing effect: {res.missing_effect}[/bold]")
    for name, pars in res.corrected.effects.items():
        console.print(f"  {name}: " + ", ".join(f"{k} = {v:.5g}" for k, v in pars.items()))
    console.print(
        f"gap ({res.gap_metric}): before {res.gap_before:.5f} rad, after {res.gap_after:.5f} rad"
        f" (×{res.gap_after / res.gap_before if res.gap_before else 1.0:.3f}); "
        f"{res.elapsed_s:.1f} s"
    )
    for note in res.notes:
        console.print(f"note: {note}")


def _plot(res: DiscrepancyResult, ds: JointDataset, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    held = [r for r in ds.runs if r.name in res.held_out_runs]
    sims = [(r, simulate_run(res.nominal, r), simulate_run(res.corrected, r)) for r in held]
    run, nom, cor = max(sims, key=lambda s: float(((s[1] - s[0].motor_angle_rad) ** 2).mean()))
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    t = run.time_s
    ax1.plot(t, run.motor_angle_rad, "k.", ms=1.5, label="measured")
    ax1.plot(t, nom, "C0-", lw=1, label="nominal model")
    ax1.plot(t, cor, "C3--", lw=1, label=f"corrected ({res.missing_effect})")
    ax1.set_ylabel("motor angle, rad")
    ax1.legend(loc="best")
    ax1.set_title(f"{ds.joint}: held-out run {run.name}")
    ax2.plot(t, nom - run.motor_angle_rad, "C0-", lw=1, label=f"before (gap {res.gap_before:.4f})")
    ax2.plot(t, cor - run.motor_angle_rad, "C3-", lw=1, label=f"after (gap {res.gap_after:.4f})")
    ax2.set_xlabel("time, s")
    ax2.set_ylabel("residual, rad")
    ax2.legend(loc="best")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def _write_model(res: DiscrepancyResult, ds: JointDataset, arm: str, out: Path) -> None:
    if out.exists():
        raise InputError(
            f"--write-model {out}: file exists", "choose a new file; it is never overwritten"
        )
    doc = corrected_model_document(res, ds, arm if not Path(arm).is_file() else Path(arm).resolve())
    out.parent.mkdir(parents=True, exist_ok=True)
    header = f"# Corrected joint model written by `planner discrepancy {ds.path}`.\n"
    out.write_text(header + yaml.safe_dump(doc, sort_keys=False, allow_unicode=True), "utf-8")
    try:
        load_arm(out)
    except ModelFileError:
        out.unlink()
        raise


def register(app: typer.Typer) -> None:
    """Add ``identify`` and ``discrepancy`` to ``app``."""

    @app.command("identify")
    @cli_errors
    def identify(
        dataset_dir: Annotated[Path, typer.Argument(help="joint-log data set folder")],
        json_out: Annotated[
            Path | None, typer.Option("--json", help="write the table here")
        ] = None,
    ) -> None:
        """Chapter-7 identification: friction and gravity from steady-state step speeds."""
        ds = read_dataset(dataset_dir)
        res = identify_chapter7(ds)
        _print_table(
            res, f"Table 7.1-style identification: {ds.joint} ({ds.path})", Console(width=120)
        )
        if json_out is not None:
            doc = {"dataset": str(ds.path), **res.to_json()}
            write_json(doc, json_out)

    @app.command("discrepancy")
    @cli_errors
    def discrepancy(
        dataset_dir: Annotated[Path, typer.Argument(help="joint-log data set folder")],
        json_out: Annotated[Path, typer.Option("--json", help="write the result here")],
        plot: Annotated[Path | None, typer.Option("--plot", help="PNG of the responses")] = None,
        write_model: Annotated[
            Path | None, typer.Option("--write-model", help="new arm-model YAML to write")
        ] = None,
        arm: Annotated[
            str, typer.Option("--arm", help="arm model whose joint is the nominal start")
        ] = "trailer_arm",
    ) -> None:
        """Find where the nominal joint model and the logs disagree and name the missing effect."""
        if write_model is not None and write_model.exists():
            raise InputError(
                f"--write-model {write_model}: file exists",
                "choose a new file; it is never overwritten",
            )
        ds = read_dataset(dataset_dir)
        model, note = _nominal_model(ds, arm)
        res = diagnose_dataset(ds, model)
        console = Console(width=120)
        console.print(note)
        _print_discrepancy(res, console)
        doc = res.to_json()
        warnings: list[str] = []
        if model is not None:  # the arm has the joint: compare the fitted load with its links
            check = load_check(res, ds, arm if not Path(arm).is_file() else Path(arm).resolve())
            doc["load_check"] = check.to_json()
            warnings.extend(check.warnings)
        for w in warnings:
            console.print(f"[bold yellow]warning:[/bold yellow] {w}")
        doc["warnings"] = warnings
        if plot is not None:
            _plot(res, ds, plot)
            doc["plot"] = str(plot)
        if write_model is not None:
            _write_model(res, ds, arm, write_model)
            doc["model_file"] = str(write_model)
            console.print(f"wrote {write_model}")
        write_json(doc, json_out)
