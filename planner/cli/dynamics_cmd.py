"""``planner export-urdf``: write an arm description as URDF."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from planner.cli.common import cli_errors
from planner.dynamics.urdf import arm_urdf
from planner.machines import load_arm

__all__ = ["register"]


def register(app: typer.Typer) -> None:
    """Add the command to ``app``."""

    @app.command("export-urdf")
    @cli_errors
    def export_urdf(
        name_or_path: Annotated[
            str, typer.Argument(help="bundled arm name (trailer_arm, auger_arm) or a model YAML")
        ],
        out: Annotated[
            Path | None, typer.Option("--out", help="write the URDF here (default: stdout)")
        ] = None,
        payload_kg: Annotated[
            float | None,
            typer.Option("--payload-kg", help="point mass at the tool tip, kg (default: model's)"),
        ] = None,
    ) -> None:
        """Export an arm as URDF: links with inertias, joints with D-H origins and limits, the
        tool, the tool tip and the payload. World z is up (gravity along -z)."""
        text = arm_urdf(load_arm(name_or_path), payload_kg)
        if out is None:
            typer.echo(text, nl=False)
            return
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text, encoding="utf-8")
        typer.echo(f"wrote {out}", err=True)
