"""Site maps and routes as GeoJSON features (through :mod:`planner.gis`): the zones of a
:class:`~planner.routing.site.Site` in lon/lat, and a :class:`~planner.routing.route.RouteResult`
as a planned leg, its tracked path, its end poses and the site (``planner route --geojson``)."""

from __future__ import annotations

import numpy as np
from pydantic import JsonValue
from shapely.geometry import MultiPolygon, Polygon

from planner.gis.geojson_out import (
    LegLine,
    PlanGeometry,
    RadioRange,
    StopPoint,
    ZoneOut,
    plan_geojson,
)
from planner.routing.route import RouteResult
from planner.routing.site import Site, Zone

__all__ = ["route_geojson", "route_legs", "site_zones"]


def _rings(site: Site, poly: Polygon | MultiPolygon) -> list[list[list[tuple[float, float]]]]:
    out = []
    for p in poly.geoms if isinstance(poly, MultiPolygon) else [poly]:
        rings = []
        for ring in [p.exterior, *p.interiors]:
            x, y = ring.xy
            lon, lat = site.frame.to_lonlat(np.asarray(x, float), np.asarray(y, float))
            rings.append([(float(a), float(b)) for a, b in zip(lon, lat, strict=True)])
        out.append(rings)
    return out


def site_zones(site: Site) -> list[ZoneOut]:
    """Every zone of ``site`` (boundary, base, obstacles, hazards) in WGS84 lon/lat."""
    zones: list[ZoneOut] = [ZoneOut("boundary", site.name, _rings(site, site.boundary))]
    extra: list[Zone] = [*([site.base] if site.base is not None else []), *site.obstacles]
    zones += [ZoneOut(z.kind, z.label, _rings(site, z.polygon)) for z in extra]
    zones += [ZoneOut(z.kind, z.label, _rings(site, z.polygon), z.cost_per_m) for z in site.hazards]
    return zones


def route_legs(
    result: RouteResult, site: Site, trip: int = 1, name: str = "route", start_s: float = 0.0
) -> tuple[LegLine | None, LegLine | None]:
    """(planned leg, tracked path) of ``result`` as GeoJSON lines; None where there is none."""
    planned = None
    pts = result.path_lonlat()
    ok = result.feasible and result.verified
    if len(pts) >= 2:
        planned = LegLine(
            trip,
            name,
            [(p[0], p[1]) for p in pts],
            result.duration_s,
            result.length_m,
            start_s,
            result.cusps,
            ok,
        )
    tracked = None
    if len(result.tracked_lonlat) >= 2 and result.tracked is not None:
        tracked = LegLine(
            trip,
            f"{name} (simulated)",
            list(result.tracked_lonlat),
            float(result.tracked.t_s[-1]),
            result.length_m,
            start_s,
            result.cusps,
            ok,
        )
    return planned, tracked


def route_geojson(
    result: RouteResult, site: Site, radio_range_m: float | None = None, range_kind: str = "radio"
) -> dict[str, JsonValue]:
    """One route as GeoJSON: the site's zones, the radio range (if given and the site has a
    base; ``range_kind``: radio or tether), the planned leg, the simulated path, and the start
    and goal poses as stops."""
    planned, tracked = route_legs(result, site)
    radio = None
    station = site.station_xy_m
    if radio_range_m is not None and station is not None:
        lon, lat = site.frame.to_lonlat(station[0], station[1])
        radio = RadioRange(float(lon), float(lat), radio_range_m, range_kind)
    stops = [
        StopPoint(
            "start",
            result.start_geo.lon_deg,
            result.start_geo.lat_deg,
            result.start_geo.heading_deg,
            1,
            (),
            0.0,
            0.0,
        ),
        StopPoint(
            "goal",
            result.goal_geo.lon_deg,
            result.goal_geo.lat_deg,
            result.goal_geo.heading_deg,
            1,
            (),
            result.duration_s,
            result.duration_s,
        ),
    ]
    geom = PlanGeometry(
        name=f"{site.name} route",
        legs=[planned] if planned is not None else [],
        stops=stops,
        zones=site_zones(site),
        radio=radio,
        tracked=[tracked] if tracked is not None else [],
    )
    return plan_geojson(geom)
