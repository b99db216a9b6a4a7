"""``planner model``: print a machine description."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from pydantic import BaseModel
from rich.console import Console
from rich.table import Table

from planner.cli.common import JsonOption, cli_errors, emit_json, write_json
from planner.machines import Quantity, load_model
from planner.machines.schema import Joint
from planner.machines.summary import arm_summary, model_document

__all__ = ["arm_summary", "register"]


def _flat(prefix: str, obj: object, rows: list[tuple[str, str, str, str]]) -> None:
    if isinstance(obj, Quantity):
        val = obj.value if isinstance(obj.value, list) else f"{obj.v:.6g}"
        rows.append(
            (
                prefix,
                str(val),
                obj.unit or "",
                obj.source + (f" [{obj.given}]" if obj.given else ""),
            )
        )
    elif isinstance(obj, BaseModel):
        for key in type(obj).model_fields:
            _flat(f"{prefix}.{key}" if prefix else key, getattr(obj, key), rows)
    elif isinstance(obj, list):
        for k, item in enumerate(obj):
            name = item.name if isinstance(item, Joint) else str(k)
            _flat(f"{prefix}.{name}", item, rows)
    elif isinstance(obj, dict):
        for key, item in obj.items():
            _flat(f"{prefix}.{key}", item, rows)


def register(app: typer.Typer) -> None:
    """Add the command to ``app``."""

    @app.command("model")
    @cli_errors
    def model(
        name_or_path: Annotated[str, typer.Argument(help="bundled name or path to a model YAML")],
        json_out: JsonOption = None,
        full: Annotated[
            bool, typer.Option("--full", help="with --json: every field and source")
        ] = False,
        out: Annotated[
            Path | None, typer.Option("--out", help="also write the full JSON here")
        ] = None,
    ) -> None:
        """Print a machine description: every value in SI with its source."""
        m = load_model(name_or_path)
        if json_out is not None:
            data = model_document(m, full)
            emit_json(data, json_out)
            if out is not None:
                write_json(data, out)
            return
        rows: list[tuple[str, str, str, str]] = []
        _flat("", m, rows)
        table = Table(title=f"{m.name} ({m.kind})", show_lines=False)
        for col in ("field", "value (SI)", "unit", "source"):
            table.add_column(col, overflow="fold")
        for r in rows:
            table.add_row(*r)
        Console(width=200).print(table)
        if out is not None:
            write_json(m.model_dump(), out)
