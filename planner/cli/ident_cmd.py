"""``planner identify`` and ``planner discrepancy``: joint models from logs."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer
import yaml
from rich.console import Console
from rich.table import Table

from planner.cli.common import JsonOption, cli_errors, emit_json, is_stdout
from planner.errors import DatasetError, InputError, ModelFileError
from planner.ident.bridge import as_discrepancy_result
from planner.ident.chapter7 import Chapter7Result, identify_chapter7, table_rows
from planner.ident.description import LogSet, load_logset
from planner.ident.discrepancy import (
    DiscrepancyResult,
    corrected_model_document,
    load_check,
    simulate_run,
)
from planner.ident.discrepancy_result import NOMINAL_NAMES
from planner.ident.logs import JointDataset, read_dataset
from planner.ident.models import read_model_file
from planner.ident.verdict import Identification, Verdict, diagnose_logset, identify_logset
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


def _console(json_out: Path | None) -> Console:
    # with --json - the JSON owns stdout: the human summary goes to stderr
    return Console(width=120, stderr=is_stdout(json_out))


def _print_identification(ident: Identification, console: Console) -> None:
    unit_f = "N" if ident.kind == "prismatic" else "N·m"
    unit_v = "N·s/m" if ident.kind == "prismatic" else "N·m·s/rad"
    unit_m = "kg" if ident.kind == "prismatic" else "kg·m²"
    table = Table(title=f"IDIM identification (joint side): {ident.joint} ({ident.dataset})")
    for col in ("parameter", "symmetric", "asymmetric", "unit"):
        table.add_column(col)
    s, a = ident.symmetric, ident.asymmetric
    rows = [
        ("mass / inertia M", s.get("mass"), a.get("mass"), unit_m),
        ("viscous Fv+", s.get("viscous"), a.get("viscous_pos"), unit_v),
        ("viscous Fv−", s.get("viscous"), a.get("viscous_neg"), unit_v),
        ("Coulomb Fc+", s.get("coulomb"), a.get("coulomb_pos"), unit_f),
        ("Coulomb Fc−", s.get("coulomb"), a.get("coulomb_neg"), unit_f),
        ("offset", s.get("offset"), math.nan, unit_f),
    ]
    for name, x, y, u in rows:
        table.add_row(name, f"{x:.5g}", "—" if math.isnan(y) else f"{y:.5g}", u)
    console.print(table)
    console.print(
        f"relative force error {100 * s.relative_error:.2f} % (symmetric) / "
        f"{100 * a.relative_error:.2f} % (asymmetric); filter {a.cutoff_hz:.1f} Hz, "
        f"decimation {a.decimation}, f_dyn {a.f_dyn_hz:.2f} Hz, {a.samples} rows"
    )
    for note in ident.notes:
        console.print(f"note: {note}")


def _print_verdict(v: Verdict, console: Console) -> None:
    console.print(f"[bold]{v.joint}[/bold] ({v.dataset})")
    console.print(
        f"fit: {', '.join(v.fit_runs)}; select: {', '.join(v.select_runs)}; "
        f"test: {', '.join(v.test_runs)}"
    )
    reg = Table(title="Where the nominal model's test residual lives")
    for col in ("regime", "samples", "residual share", f"RMS {v.gap_unit}"):
        reg.add_column(col)
    for r in v.regimes:
        reg.add_row(
            str(r["regime"]),
            f"{100 * float(r['share_of_samples']):.1f} %",
            f"{100 * float(r['share_of_residual']):.1f} %",
            f"{float(r['rms_residual']):.4g}",
        )
    console.print(reg)
    cand = Table(title="Candidates: refitted on the fit runs, chosen on the select runs")
    for col in ("effect", "params", "select gap", "test gap", "score"):
        cand.add_column(col)
    for c in v.candidates:
        cand.add_row(
            c.name, str(c.n_params), f"{c.select_gap:.5g}", f"{c.test_gap:.5g}", f"{c.score:+.3f}"
        )
    console.print(cand)
    console.print(f"[bold]verdict: {v.verdict}[/bold]")
    for name, pars in v.corrected.effects.items():
        console.print(f"  {name}: " + ", ".join(f"{k} = {x:.5g}" for k, x in pars.items()))
    console.print(
        f"test gap ({v.gap_metric}): before {v.gap_before:.5g}, after {v.gap_after:.5g} "
        f"{v.gap_unit}; noise floor {v.noise_floor:.5g}; {v.elapsed_s:.1f} s"
    )
    if v.reference_gap is not None:
        console.print(
            f"reference model {v.reference_model}: test gap {v.reference_gap:.5g} {v.gap_unit}"
        )
    for note in v.notes:
        console.print(f"note: {note}")


def register(app: typer.Typer) -> None:
    """Add ``identify`` and ``discrepancy`` to ``app``."""

    @app.command("identify")
    @cli_errors
    def identify(
        dataset: Annotated[
            Path, typer.Argument(help="dataset description (YAML) or old-format data-set folder")
        ],
        json_out: JsonOption = None,
    ) -> None:
        """Identify a joint from logs: IDIM (bounded QP) on a description; the seed's chapter-7
        table (and IDIM) on an old-format folder."""
        console = _console(json_out)
        ls = load_logset(dataset)
        if ls.legacy:
            ds = read_dataset(ls.path.parent)
            doc: dict[str, object] = {"dataset": str(ds.path)}
            try:
                res = identify_chapter7(ds)
            except DatasetError as exc:
                console.print(f"chapter-7 table not available: {exc.message}; IDIM only")
                doc["chapter7_error"] = exc.message
            else:
                _print_table(
                    res, f"Table 7.1-style identification: {ds.joint} ({ds.path})", console
                )
                doc.update(res.to_json())
            ident = identify_logset(ls, refine=False)
            _print_identification(ident, console)
            doc["idim"] = ident.to_json()
            emit_json(doc, json_out)
            return
        ident = identify_logset(ls)
        _print_identification(ident, console)
        emit_json(ident.to_json(), json_out)

    @app.command("discrepancy")
    @cli_errors
    def discrepancy(
        dataset: Annotated[
            Path, typer.Argument(help="dataset description (YAML) or old-format data-set folder")
        ],
        json_out: JsonOption = None,
        plot: Annotated[Path | None, typer.Option("--plot", help="PNG of the responses")] = None,
        write_model: Annotated[
            Path | None, typer.Option("--write-model", help="new arm-model YAML to write")
        ] = None,
        arm: Annotated[
            str, typer.Option("--arm", help="arm model whose joint the corrected model replaces")
        ] = "trailer_arm",
        score_model: Annotated[
            Path | None,
            typer.Option(
                "--score-model", help="a joint model (YAML) to score on the same test runs"
            ),
        ] = None,
    ) -> None:
        """Find where the nominal joint model and the logs disagree: name the missing effect,
        'unexplained', or 'none' at the noise floor."""
        if write_model is not None and write_model.exists():
            raise InputError(
                f"--write-model {write_model}: file exists",
                "choose a new file; it is never overwritten",
            )
        ls = load_logset(dataset)
        ref = None
        if score_model is not None:
            ref = read_model_file(score_model, ls.back_emf_damping)
        console = _console(json_out)
        v = diagnose_logset(
            ls, score_model=ref, score_model_name=None if score_model is None else str(score_model)
        )
        _print_verdict(v, console)
        doc = v.to_json()
        warnings: list[str] = []
        if ls.legacy:
            ds = read_dataset(ls.path.parent)
            model, note = _nominal_model(ds, arm)
            console.print(note)
            if model is not None:
                res, skipped = as_discrepancy_result(v, ds, model)
                # today's keys keep today's meaning: the arm model's motor-side joint
                doc["parameters_joint_side"] = doc["parameters"]
                doc["nominal_parameters_joint_side"] = doc["nominal_parameters"]
                doc["parameters"] = res.parameters
                doc["nominal_parameters"] = {k: getattr(res.nominal, k) for k in NOMINAL_NAMES}
                if skipped:
                    warnings.append(
                        f"not representable in the arm model, not written: {', '.join(skipped)}"
                    )
                check = load_check(res, ds, arm if not Path(arm).is_file() else Path(arm).resolve())
                doc["load_check"] = check.to_json()
                warnings.extend(check.warnings)
                if plot is not None:
                    _plot(res, ds, plot)
                    doc["plot"] = str(plot)
                if write_model is not None:
                    _write_model(res, ds, arm, write_model)
                    doc["model_file"] = str(write_model)
                    console.print(f"wrote {write_model}")
            elif write_model is not None:
                raise InputError(
                    f"--write-model: {note}", "pass --arm with a model that has the joint"
                )
        else:
            if write_model is not None:
                raise InputError(
                    "--write-model needs an old-format data set of a joint of the arm model",
                    "the corrected joint-side model is in the JSON (parameters)",
                )
            if plot is not None:
                _plot_verdict(v, ls, plot)
                doc["plot"] = str(plot)
        for w in warnings:
            console.print(f"[bold yellow]warning:[/bold yellow] {w}")
        doc["warnings"] = warnings
        emit_json(doc, json_out)


def _plot_verdict(v: Verdict, ls: LogSet, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 1, figsize=(10, 4))
    names = list(v.per_run)
    before = [v.per_run[n]["gap_before"] for n in names]
    after = [v.per_run[n]["gap_after"] for n in names]
    x = range(len(names))
    ax.bar([k - 0.2 for k in x], before, 0.4, label="nominal")
    ax.bar([k + 0.2 for k in x], after, 0.4, label=f"corrected ({v.verdict})")
    ax.axhline(v.noise_floor, color="k", ls="--", lw=1, label="noise floor")
    ax.set_xticks(list(x), names, rotation=20)
    ax.set_ylabel(f"test gap, {v.gap_unit}")
    ax.set_title(f"{ls.joint}: test runs")
    ax.legend(loc="best")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
