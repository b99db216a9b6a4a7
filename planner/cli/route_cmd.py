"""``planner route``: plan, time and verify one drive of the guide vehicle on a site map."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any

import typer

from planner.cli.common import (
    EXIT_INFEASIBLE,
    JSON_HELP,
    cli_errors,
    emit_json,
    is_stdout,
    say,
)
from planner.errors import InputError
from planner.machines import load_vehicle
from planner.routing.route import Comms, GeoPose, RouteResult, plan_route, prepare_site
from planner.routing.site import Site, load_site
from planner.routing.terrain import VERTICAL_UNITS

__all__ = ["parse_pose", "plot_route", "register"]


def parse_pose(text: str, option: str) -> GeoPose:
    """``"LON,LAT,HDG"`` (degrees; heading clockwise from north) → GeoPose.

    Raises:
        InputError: not three finite numbers, or lon/lat out of range.
    """
    parts = text.split(",")
    try:
        lon, lat, hdg = (float(p) for p in parts)
    except ValueError:
        raise InputError(
            f"{option} {text!r}: expected LON,LAT,HDG (three numbers, degrees)",
            "e.g. --from -119.6271,46.5537,90",
        ) from None
    if not all(math.isfinite(v) for v in (lon, lat, hdg)) or not (
        -180 <= lon <= 180 and -90 <= lat <= 90
    ):
        raise InputError(f"{option} {text!r}: lon must be in [-180, 180], lat in [-90, 90]")
    return GeoPose(lon, lat, hdg)


def plot_route(site: Site, result: RouteResult, path: Path) -> None:
    """Map (boundary, obstacles, hazards, base), the route coloured by speed, the tracked path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    fig, ax = plt.subplots(figsize=(9, 7))

    def draw(geom: object, **kw: Any) -> None:
        polys = getattr(geom, "geoms", [geom])
        for p in polys:
            x, y = p.exterior.xy
            ax.fill(x, y, **kw)

    bx, by = site.boundary.exterior.xy
    ax.plot(bx, by, color="black", lw=1.5, label="boundary")
    for z in site.obstacles:
        draw(z.polygon, color="dimgray", alpha=0.8)
    for z in site.hazards:
        draw(z.polygon, color="orange", alpha=0.35)
    if site.base is not None:
        draw(site.base.polygon, color="tab:green", alpha=0.4)
    if len(result.x_m):
        pts = list(zip(result.x_m, result.y_m, strict=True))
        segs = [[pts[i], pts[i + 1]] for i in range(len(pts) - 1)]
        lc = LineCollection(segs, cmap="viridis", linewidths=2.5)
        lc.set_array(result.v_m_per_s[:-1])
        ax.add_collection(lc)
        fig.colorbar(lc, ax=ax, label="planned speed (m/s)")
    if result.tracked is not None:
        ax.plot(
            result.tracked.x_m,
            result.tracked.y_m,
            color="red",
            lw=0.8,
            ls="--",
            label="simulated (tracked)",
        )
    ax.plot(result.start.x_m, result.start.y_m, "o", color="tab:blue", label="start")
    ax.plot(result.goal.x_m, result.goal.y_m, "*", color="tab:red", ms=12, label="goal")
    ax.set_aspect("equal")
    ax.set_xlabel("east (m, local frame)")
    ax.set_ylabel("north (m, local frame)")
    state = "verified" if result.verified else ("not verified" if result.feasible else "infeasible")
    ax.set_title(f"{site.name}: {result.length_m:.0f} m, {result.duration_s:.0f} s, {state}")
    ax.legend(loc="best", fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def register(app: typer.Typer) -> None:
    """Add the command to ``app``."""

    @app.command("route")
    @cli_errors
    def route(
        site_file: Annotated[Path, typer.Argument(help="site map, GeoJSON (WGS84 lon/lat)")],
        from_: Annotated[
            str, typer.Option("--from", help="start LON,LAT,HDG (deg, HDG clockwise from north)")
        ],
        to: Annotated[str, typer.Option("--to", help="goal LON,LAT,HDG")],
        json_out: Annotated[
            Path | None, typer.Option("--json", help=JSON_HELP, metavar="PATH|-")
        ] = None,
        geojson_out: Annotated[
            Path | None,
            typer.Option(
                "--geojson",
                metavar="PATH|-",
                help="write the route as GeoJSON (legs, tracked path, poses, site zones, radio "
                "range; WGS84) for QGIS; - for stdout",
            ),
        ] = None,
        terrain: Annotated[
            Path | None, typer.Option("--terrain", help="DEM: GeoTIFF or ESRI ASCII grid with .prj")
        ] = None,
        vertical_unit: Annotated[
            str | None,
            typer.Option(
                "--terrain-vertical-unit",
                help=f"unit of the DEM's heights ({', '.join(VERTICAL_UNITS)}); default: the "
                "file's own, else metre",
            ),
        ] = None,
        towing: Annotated[
            bool, typer.Option("--towing", help="tow the trailer (forward only)")
        ] = False,
        comms: Annotated[str, typer.Option("--comms", help="radio, tether or none")] = "radio",
        time_budget: Annotated[
            float | None,
            typer.Option(
                "--time-budget",
                help="RRT* wall-clock cap, s (default: none; the iteration cap stops the search, "
                "so the route does not depend on the machine's load)",
            ),
        ] = None,
        iterations: Annotated[
            int, typer.Option("--iterations", help="RRT* iteration cap (deterministic stop)")
        ] = 1500,
        seed: Annotated[int, typer.Option("--seed", help="random seed (≥ 1)")] = 1,
        vehicle: Annotated[
            str, typer.Option("--vehicle", help="vehicle model name or path")
        ] = "guide_vehicle",
        payload: Annotated[float, typer.Option("--payload-kg", help="load carried, kg")] = 0.0,
        margin: Annotated[
            float, typer.Option("--margin", help="clearance from obstacles, m")
        ] = 0.5,
        plot: Annotated[
            Path | None, typer.Option("--plot", help="write a PNG map of the route")
        ] = None,
    ) -> None:
        """Plan a drive with OMPL, time it from the vehicle's limits, verify it by simulation.

        Exit 0 when the route is feasible and verified, 1 when not (the JSON says which
        constraint), 2 for bad input.
        """
        if comms not in ("radio", "tether", "none"):
            raise InputError(f"--comms {comms!r}", "use radio, tether or none")
        if seed < 1:
            raise InputError(f"--seed {seed}", "use an integer ≥ 1")
        if is_stdout(json_out) and is_stdout(geojson_out):
            raise InputError("--json - and --geojson - both ask for stdout", "give one a file")
        if vertical_unit is not None and terrain is None:
            raise InputError("--terrain-vertical-unit needs --terrain", "give the DEM file")
        start = parse_pose(from_, "--from")
        goal = parse_pose(to, "--to")
        site = load_site(site_file)
        if terrain is not None:
            from planner.routing.terrain import load_terrain

            ctx = prepare_site(site, load_terrain(terrain, site, vertical_unit=vertical_unit))
        else:
            ctx = prepare_site(site)
        model = load_vehicle(vehicle)
        c: Comms = comms  # type: ignore[assignment]  # checked above
        result = plan_route(
            ctx,
            start,
            goal,
            model,
            towing=towing,
            comms=c,
            payload_kg=payload,
            margin_m=margin,
            time_budget_s=time_budget,
            max_iterations=iterations,
            seed=seed,
        )
        emit_json(result.to_json(), json_out)
        if geojson_out is not None:
            from planner.routing.geojson import route_geojson

            comms_range = {
                "radio": model.comms.radio_range_m.v,
                "tether": model.comms.tether_length_m.v,
            }.get(c)
            doc = route_geojson(result, site, comms_range, c)
            if is_stdout(geojson_out):
                emit_json(doc, geojson_out)
            else:
                from planner.gis import write_geojson

                write_geojson(doc, geojson_out)
        if plot is not None:
            plot_route(site, result, plot)
        written = [
            str(p) for p in (json_out, geojson_out, plot) if p is not None and not is_stdout(p)
        ]
        to = f" -> {', '.join(written)}" if written else ""
        stdout_used = json_out if is_stdout(json_out) else geojson_out
        if result.feasible and result.verified:
            say(
                f"route: {result.length_m:.1f} m, {result.duration_s:.1f} s, "
                f"{result.cusps} cusps, verified (min clearance "
                f"{result.min_clearance_m:.2f} m){to}",
                stdout_used,
            )
            if result.stopped_by == "time_budget":  # the route may differ on another run
                typer.echo(
                    "note: the search stopped on --time-budget, not on --iterations: another "
                    "run may give another route",
                    err=True,
                )
            return
        if result.stopped_by == "time_budget":
            typer.echo("note: the search stopped on --time-budget, not on --iterations", err=True)
        say(f"route not usable: {result.reason}{to}", err=True)
        raise typer.Exit(EXIT_INFEASIBLE)
