"""Entry point of the ``planner`` command. Each command module registers itself here."""

from __future__ import annotations

import typer

from planner.cli import model_cmd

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
model_cmd.register(app)


def main() -> None:
    """Console-script entry point."""
    app()


if __name__ == "__main__":
    main()
