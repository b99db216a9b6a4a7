"""``planner serve``: the planner as an HTTP service (FastAPI + uvicorn; see README "Service")."""

from __future__ import annotations

import ipaddress
from pathlib import Path
from typing import Annotated

import typer

from planner.cli.common import cli_errors

__all__ = ["register"]


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def register(app: typer.Typer) -> None:
    """Add the ``serve`` command to ``app``."""

    @app.command("serve")
    @cli_errors
    def serve(
        host: Annotated[str, typer.Option("--host", help="address to bind")] = "127.0.0.1",
        port: Annotated[int, typer.Option("--port", help="TCP port")] = 8080,
        data_root: Annotated[
            Path | None,
            typer.Option(
                "--data-root", help="folder submitted paths are confined to (default: here)"
            ),
        ] = None,
        state: Annotated[
            Path, typer.Option("--state", help="job table (SQLite) and job folders")
        ] = Path("planner-state"),
        token_file: Annotated[
            Path | None, typer.Option("--token-file", help="file holding the bearer token")
        ] = None,
        workers: Annotated[
            int, typer.Option("--workers", help="mission jobs planned at once (processes)")
        ] = 1,
        sync_workers: Annotated[
            int,
            typer.Option("--sync-workers", help="warm processes for trajectory/route/check"),
        ] = 2,
        scheduler: Annotated[
            str | None,
            typer.Option("--scheduler", help="send mission jobs to this Dask scheduler"),
        ] = None,
        max_queue: Annotated[
            int, typer.Option("--max-queue", help="jobs queued or running before 429")
        ] = 32,
        max_pending: Annotated[
            int, typer.Option("--max-pending", help="synchronous requests waiting before 429")
        ] = 256,
        max_body_mb: Annotated[
            float, typer.Option("--max-body-mb", help="largest request body, MB (413 beyond)")
        ] = 10.0,
        cors_origin: Annotated[
            list[str] | None,
            typer.Option("--cors-origin", help="allow this origin by CORS (repeat; none: no CORS)"),
        ] = None,
        log_level: Annotated[str, typer.Option("--log-level", help="uvicorn log level")] = "info",
    ) -> None:
        """Serve the planner over HTTP: trajectories and routes at once, missions as durable jobs.

        Binds to loopback by default. Every endpoint but /healthz (and the static page and
        API docs) needs the bearer token of --token-file when one is given.
        """
        import uvicorn  # heavy: only for this command

        from planner.errors import InputError
        from planner.service.app import MB, ServiceConfig, create_app
        from planner.service.auth import read_token_file

        for name, value in (
            ("--workers", workers),
            ("--sync-workers", sync_workers),
            ("--max-queue", max_queue),
            ("--max-pending", max_pending),
        ):
            if value < 1:
                raise InputError(f"{name} {value}", "give an integer ≥ 1")
        if not 0 < max_body_mb <= 1024:
            raise InputError(f"--max-body-mb {max_body_mb}", "give a size in (0, 1024] MB")
        root = (data_root or Path.cwd()).resolve()
        if not root.is_dir():
            raise InputError(f"--data-root {root}: no such folder")
        token = read_token_file(token_file) if token_file is not None else None
        if token_file is not None and token_file.stat().st_mode & 0o077:
            typer.echo(
                f"warning: {token_file} can be read by other users of this machine; "
                f"chmod 600 {token_file}",
                err=True,
            )
        if token is None and not _is_loopback(host):
            typer.echo(
                f"warning: serving on {host} without a token: anyone who can reach this port "
                "can plan and read the jobs; give --token-file",
                err=True,
            )
        cfg = ServiceConfig(
            data_root=root,
            state_dir=state.resolve(),
            token=token,
            workers=workers,
            sync_workers=sync_workers,
            max_queue=max_queue,
            max_pending=max_pending,
            max_body_bytes=int(max_body_mb * MB),
            scheduler=scheduler,
            cors_origins=list(cors_origin or []),
        )
        typer.echo(
            f"planner serve on http://{host}:{port}/ (data root {root}, state {cfg.state_dir}, "
            f"token {'required' if token else 'NOT required'}); warming up the workers ...",
            err=True,
        )
        uvicorn.run(
            create_app(cfg),
            host=host,
            port=port,
            log_level=log_level,
            timeout_graceful_shutdown=5,
            limit_concurrency=max(1024, 4 * max_pending),  # connections; beyond: 503
            server_header=False,
        )
