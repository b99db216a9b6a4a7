"""Entry point of the ``planner`` command.

Command modules are imported only when their command runs (or its own ``--help`` is asked for):
``planner --help`` and ``planner check`` must not pay for scipy, toppra, matplotlib or the
identification code. :data:`COMMANDS` names each command's module and its one-line help; a test
checks those lines against the commands' own docstrings so they cannot drift.

A module may still register itself eagerly with ``module.register(app)`` (the older way); such
commands work the same, they are just imported at start-up.
"""

from __future__ import annotations

import contextlib
import difflib
import importlib
import os
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Annotated, Any

import typer
import typer.core
import typer.main

from planner.cli.common import configure_logging, normalise_json_flag

if TYPE_CHECKING:  # typer ships its own copy of click (pinned in pyproject for this reason)
    from typer._click.core import Command, Context
    from typer._click.formatting import HelpFormatter

__all__ = ["COMMANDS", "LazyGroup", "app", "main"]

COMMANDS: dict[str, tuple[str, str]] = {
    # command: (module under planner.cli, one-line help). Keep sorted by module, then command.
    "batch": (
        "batch_cmd",
        "Run every case of a study; results in OUT/results.parquet, plots in OUT/summary.html.",
    ),
    "export-urdf": (
        "dynamics_cmd",
        "Export an arm as URDF: links with inertias, joints with D-H origins and limits, the "
        "tool, the tool tip and the payload.",
    ),
    "identify": (
        "ident_cmd",
        "Identify a joint from logs: IDIM (bounded QP) on a description; the seed's chapter-7 "
        "table (and IDIM) on an old-format folder.",
    ),
    "discrepancy": (
        "ident_cmd",
        "Find where the nominal joint model and the logs disagree: name the missing effect, "
        "'unexplained', or 'none' at the noise floor.",
    ),
    "plan": ("mission_cmd", "Plan a mission: plan.json, trajectories/ and report.html in OUT."),
    "check": (
        "mission_cmd",
        "Validate a mission file (schema, site, points, machines) without planning.",
    ),
    "demo": (
        "mission_cmd",
        "Plan the bundled 9-sample auger mission into out/demo/ and summarise it.",
    ),
    "model": ("model_cmd", "Print a machine description: every value in SI with its source."),
    "route": (
        "route_cmd",
        "Plan a drive with OMPL, time it from the vehicle's limits, verify it by simulation.",
    ),
    "serve": (
        "serve_cmd",
        "Serve the planner over HTTP: trajectories and routes at once, missions as durable jobs.",
    ),
    "trajectory": (
        "trajectory_cmd",
        "Plan a time-optimal rest-to-rest arm move under the motor limits and verify it.",
    ),
    "warmup": (
        "warmup_cmd",
        "Compile the numba kernels into their on-disk cache (make setup runs this once).",
    ),
}


class LazyGroup(typer.core.TyperGroup):
    """A typer group whose commands come from :data:`COMMANDS`, imported on first use.

    The root ``--help`` lists them from the table (no import); resolving a command to run it,
    or anything else asking for it, imports its module and builds the real click command.
    """

    _listing = False
    _loaded: dict[str, typer.core.TyperGroup] = {}  # noqa: RUF012  # class-level cache of command modules

    def list_commands(self, ctx: Context) -> list[str]:
        eager = super().list_commands(ctx)
        return eager + [n for n in COMMANDS if n not in eager]

    def _load(self, name: str) -> Command | None:
        module = COMMANDS[name][0]
        group = self._loaded.get(module)
        if group is None:
            mod = importlib.import_module(f"planner.cli.{module}")
            sub = typer.Typer(add_completion=False, pretty_exceptions_enable=False)
            sub.callback()(_noop)  # always a group, even for a one-command module
            mod.register(sub)
            group = typer.main.get_group(sub)
            self._loaded[module] = group
        return group.commands.get(name)

    def get_command(self, ctx: Context, cmd_name: str) -> Command | None:
        eager = super().get_command(ctx, cmd_name)
        if eager is not None or cmd_name not in COMMANDS:
            return eager
        if self._listing and COMMANDS[cmd_name][0] not in self._loaded:
            short = COMMANDS[cmd_name][1]
            return typer.core.TyperCommand(cmd_name, help=short, short_help=short)
        return self._load(cmd_name)

    def resolve_command(
        self, ctx: Context, args: list[str]
    ) -> tuple[str | None, Command | None, list[str]]:
        name = args[0] if args else ""
        known = self.list_commands(ctx)
        if name and not name.startswith("-") and name not in known:
            near = difflib.get_close_matches(name, known)
            hint = f" Did you mean {', '.join(repr(m) for m in near)}?" if near else ""
            ctx.fail(f"No such command {name!r}.{hint}")
        return super().resolve_command(ctx, args)

    def format_help(self, ctx: Context, formatter: HelpFormatter) -> None:
        self._listing = True
        try:
            super().format_help(ctx, formatter)
        finally:
            self._listing = False

    def main(
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        windows_expand_args: bool = True,
        **extra: Any,  # click's signature: Context settings of any type, passed on unread
    ) -> object:
        argv = list(sys.argv[1:] if args is None else args)
        return super().main(
            normalise_json_flag(argv),
            prog_name,
            complete_var,
            standalone_mode,
            windows_expand_args,
            **extra,
        )


def _noop() -> None:
    """(placeholder callback of a command module's own group)"""


app = typer.Typer(
    name="planner",
    cls=LazyGroup,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


_ROOT_HELP = (
    "Mission and trajectory planner for remote soil sampling in hazardous waste sites.\n\n"
    "Every command writes its result as JSON with --json PATH; --json - (or a bare --json) "
    "prints it on stdout, and nothing else goes there. -v and -q go before the command: "
    "planner -v plan mission.yaml --out out/"
)


@app.callback(help=_ROOT_HELP)
def _root(
    verbose: Annotated[
        int,
        typer.Option(
            "--verbose", "-v", count=True, help="more messages on stderr (-v info, -vv debug)"
        ),
    ] = 0,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help="errors only on stderr (no warnings)")
    ] = False,
) -> None:
    """Root options: logging verbosity (see ``_ROOT_HELP`` for the text users see)."""
    configure_logging(verbose, quiet)


def main() -> None:
    """Console-script entry point.

    The process ends with ``os._exit`` once the command is done, after the exit handlers
    (``atexit``: logging's flush, multiprocessing's and concurrent.futures' joins, temporary
    files' finalizers) and a flush of the standard streams. Why: the interpreter's own
    teardown of a planned mission (freeing every module and the plan's arrays) took 0.4 s,
    a tenth of ``planner plan``. Only when no child process or other thread would be cut
    short; else the interpreter ends normally.
    """
    code: int | str | None = 0
    try:
        app()
    except SystemExit as exc:
        code = exc.code
    _fast_exit(code)


def _fast_exit(code: int | str | None) -> None:
    import atexit
    import multiprocessing
    import threading

    if isinstance(code, str):  # SystemExit("message"): printed, exit status 1
        print(code, file=sys.stderr)
        code = 1
    status = 0 if code is None else int(code)
    others = [
        t for t in threading.enumerate() if t is not threading.current_thread() and not t.daemon
    ]
    if others or multiprocessing.active_children():
        sys.exit(status)
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(status)


if __name__ == "__main__":
    main()
