"""What every command shares: error handling, exit codes, JSON output."""

from __future__ import annotations

import functools
import os
import sys
import traceback
from collections.abc import Callable
from typing import ParamSpec, TypeVar

import typer

from planner.errors import PlannerError
from planner.jsonio import write_json

__all__ = ["EXIT_BAD_INPUT", "EXIT_INFEASIBLE", "EXIT_INTERNAL", "cli_errors", "write_json"]

EXIT_INFEASIBLE = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3

P = ParamSpec("P")
R = TypeVar("R")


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
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(exc.exit_code) from None
        except (typer.Exit, typer.Abort, KeyboardInterrupt):
            raise
        except Exception as exc:  # a bug, not a user error: say so without a traceback
            if os.environ.get("PLANNER_DEBUG"):
                traceback.print_exc(file=sys.stderr)
            typer.echo(
                f"internal error: {type(exc).__name__}: {exc} "
                "(a bug in planner; rerun with PLANNER_DEBUG=1 for the traceback)",
                err=True,
            )
            raise typer.Exit(EXIT_INTERNAL) from None

    return wrapper
