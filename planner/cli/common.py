"""What every command shares: error handling, exit codes, JSON output, logging.

The JSON convention of every command: ``--json PATH`` writes the result there, ``--json -`` (or a
bare ``--json``, see :func:`normalise_json_flag`) prints it on stdout, and then the human summary
is left out so that stdout stays parseable; problems still go to stderr (:func:`emit_json`,
:func:`say`).

Diagnostics go through :mod:`logging`, under the ``planner`` logger (``-v``/``-q`` of the root
command set its level; :func:`configure_logging`). Other libraries' loggers are left alone.
"""

from __future__ import annotations

import functools
import logging
import os
import signal
import sys
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, ParamSpec, TextIO, TypeVar

import typer

from planner.errors import PlannerError

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_INFEASIBLE",
    "EXIT_INTERNAL",
    "JSON_HELP",
    "JsonOption",
    "cli_errors",
    "configure_logging",
    "emit_json",
    "is_stdout",
    "normalise_json_flag",
    "say",
    "write_json",
]

JSON_HELP = "write the result JSON to this file; - (or a bare --json) prints it on stdout"
JsonOption = Annotated[Path | None, typer.Option("--json", help=JSON_HELP, metavar="PATH|-")]
"""The ``--json PATH|-`` option every command shares (None: no JSON)."""


def is_stdout(dest: Path | None) -> bool:
    """True when ``dest`` is ``-`` (stdout)."""
    return dest is not None and str(dest) == "-"


def normalise_json_flag(argv: list[str]) -> list[str]:
    """A bare ``--json`` (last, or followed by another option) means ``--json -``.

    Older commands took ``--json`` as a stdout flag; this keeps those command lines working under
    the one ``--json PATH|-`` convention. ``-`` itself and paths are left as they are.
    """
    out: list[str] = []
    for k, tok in enumerate(argv):
        out.append(tok)
        if tok == "--":
            out.extend(argv[k + 1 :])
            break
        if tok == "--json":
            nxt = argv[k + 1] if k + 1 < len(argv) else None
            if nxt is None or (nxt.startswith("-") and len(nxt) > 1):
                out.append("-")
    return out


def write_json(obj: object, path: Path | None) -> str:
    """:func:`planner.jsonio.write_json`, imported on first use (it needs numpy; ``--help`` must
    not)."""
    from planner.jsonio import write_json as _write

    return _write(obj, path)


def emit_json(obj: object, dest: Path | None) -> str:
    """Write ``obj`` as JSON to ``dest`` (a file, atomically), to stdout (``-``), or nowhere
    (None). Returns the text."""
    if is_stdout(dest):
        text = write_json(obj, None)
        typer.echo(text)
        return text
    return write_json(obj, dest)


def say(message: str, json_dest: Path | None = None, err: bool = False) -> None:
    """The human summary: on stdout; not printed when the JSON goes to stdout (it says the
    same, and stdout must stay parseable). ``err``: a problem, always printed, on stderr."""
    if err:
        typer.echo(message, err=True)
    elif not is_stdout(json_dest):
        typer.echo(message)


class _StderrHandler(logging.StreamHandler[TextIO]):
    """Writes to whatever ``sys.stderr`` is at the time of the record (test runners swap it)."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    @property
    def stream(self) -> TextIO:
        return sys.stderr

    @stream.setter
    def stream(self, _value: TextIO) -> None:
        pass


def configure_logging(verbose: int = 0, quiet: bool = False) -> None:
    """Level of the ``planner`` logger: WARNING by default, INFO with ``-v``, DEBUG with
    ``-vv``, ERROR with ``-q``; one stderr handler (added once). No other logger is touched."""
    log = logging.getLogger("planner")
    level = logging.ERROR if quiet else max(logging.DEBUG, logging.WARNING - 10 * verbose)
    log.setLevel(level)
    if not any(isinstance(h, _StderrHandler) for h in log.handlers):
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
        log.addHandler(handler)


EXIT_INFEASIBLE = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3

P = ParamSpec("P")
R = TypeVar("R")


def _interruption(exc: BaseException) -> BaseException | None:
    """The ``KeyboardInterrupt`` or ``SystemExit`` that ``exc`` was raised from, if any.

    Why: a signal handler's exception raised inside a class body being created (an import in
    progress) reaches us wrapped (Python < 3.12: ``RuntimeError: Error calling __set_name__``).
    """
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt | SystemExit):
            return cur
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return None


def cli_errors(func: Callable[P, R]) -> Callable[P, R]:
    """Turn package errors into a one-line message on stderr and the right exit code.

    ``PlannerError`` → its ``exit_code`` (2 bad input, 1 infeasible). Anything else is a bug:
    exit 3 with a short message (``PLANNER_DEBUG=1`` shows the traceback).
    """

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return func(*args, **kwargs)
        except PlannerError as exc:
            typer.echo(f"error: {' '.join(str(exc).splitlines())}", err=True)  # one line
            raise typer.Exit(exc.exit_code) from None
        except (typer.Exit, typer.Abort, KeyboardInterrupt):
            raise
        except Exception as exc:  # a bug, not a user error: say so without a traceback
            from planner.procs import received_signal  # (ctypes: not for --help)

            stop, signum = _interruption(exc), received_signal()
            if isinstance(stop, SystemExit) or (stop is None and signum == signal.SIGTERM):
                # SIGTERM, re-raised as another error
                code = stop.code if isinstance(stop, SystemExit) else 128 + signal.SIGTERM
                raise typer.Exit(code if isinstance(code, int) else 1) from None
            if stop is not None or signum is not None:
                typer.echo("interrupted", err=True)
                raise typer.Exit(130) from None
            if os.environ.get("PLANNER_DEBUG"):
                traceback.print_exc(file=sys.stderr)
            typer.echo(
                f"internal error: {type(exc).__name__}: {exc} "
                "(a bug in planner; rerun with PLANNER_DEBUG=1 for the traceback)",
                err=True,
            )
            raise typer.Exit(EXIT_INTERNAL) from None

    return wrapper
