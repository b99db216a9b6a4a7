"""Entry point of the ``planner`` command. Each command module registers itself here."""

from __future__ import annotations

import typer

from planner.cli import (
    batch_cmd,
    dynamics_cmd,
    ident_cmd,
    mission_cmd,
    model_cmd,
    route_cmd,
    trajectory_cmd,
    warmup_cmd,
)

app = typer.Typer(
    name="planner",
    help="Mission and trajectory planner for remote soil sampling in hazardous waste sites.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root() -> None:
    """Mission and trajectory planner for remote soil sampling in hazardous waste sites."""


# One line per command module; keep them sorted.
batch_cmd.register(app)
dynamics_cmd.register(app)
ident_cmd.register(app)
mission_cmd.register(app)
model_cmd.register(app)
route_cmd.register(app)
trajectory_cmd.register(app)
warmup_cmd.register(app)


def main() -> None:
    """Console-script entry point."""
    app()


if __name__ == "__main__":
    main()
