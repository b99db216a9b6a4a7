"""What every command shares: error handling, exit codes, JSON output."""

from __future__ import annotations

import functools
import json
import math
import os
import sys
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any, ParamSpec, TypeVar

import typer

from planner.errors import PlannerError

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
            typer.echo(f"error: {' '.join(str(exc).splitlines())}", err=True)  # one line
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


def _clean(obj: Any) -> Any:
    # JSON has no NaN/inf: write null so every reader can parse the file.
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if hasattr(obj, "tolist"):
        return _clean(obj.tolist())
    return obj


def write_json(obj: Any, path: Path | None) -> str:
    """Serialise ``obj`` (NaN/inf become null); write it to ``path`` if given (atomically)."""
    text = json.dumps(_clean(obj), indent=2, sort_keys=False)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(text + "\n", encoding="utf-8")
        tmp.replace(path)
    return text
