"""``planner export-urdf``: write an arm description as URDF."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from planner.cli.common import JsonOption, cli_errors, emit_json, is_stdout, say
from planner.dynamics.urdf import arm_urdf, write_moveit_limits
from planner.errors import InputError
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
        moveit_limits: Annotated[
            Path | None,
            typer.Option(
                "--moveit-limits",
                help="MoveIt joint_limits.yaml here (default with --out: joint_limits.yaml "
                "beside the URDF)",
            ),
        ] = None,
        shapes: Annotated[
            bool, typer.Option("--shapes/--no-shapes", help="simple visual and collision shapes")
        ] = True,
        in_links: Annotated[
            bool,
            typer.Option(
                "--reflected-inertia-in-links",
                help="also add the reflected rotor inertia to the link where that is exact",
            ),
        ] = False,
        json_out: JsonOption = None,
    ) -> None:
        """Export an arm as URDF: links with inertias, joints with D-H origins and limits, the
        tool, the tool tip and the payload. World z is up (gravity along -z).

        Friction is in each joint's <dynamics>, the rotor inertia in its <transmission>
        (drake:rotor_inertia, drake:gear_ratio; see the README for MoveIt and pinocchio).
        """
        arm = load_arm(name_or_path)
        text = arm_urdf(arm, payload_kg, shapes, in_links)
        if out is None and is_stdout(json_out):
            raise InputError("the URDF and --json - both ask for stdout", "give --out FILE")
        limits = moveit_limits
        if limits is None and out is not None:
            limits = out.parent / "joint_limits.yaml"
        if limits is not None:
            write_moveit_limits(arm, limits, payload_kg)
        if out is None:
            typer.echo(text, nl=False)
        else:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(text, encoding="utf-8")
        written = [str(p) for p in (out, limits) if p is not None]
        emit_json(
            {
                "arm": arm.name,
                "urdf": str(out) if out else "-",
                "moveit_limits": str(limits) if limits else None,
            },
            json_out,
        )
        if written:
            say(f"wrote {', '.join(written)}", json_out, err=out is None)
