"""Vehicle routing over a site map: OMPL planning, speed profile, forward-simulation check.

Stages, data flowing one way: :mod:`site` (GeoJSON → local frame) and :mod:`terrain` (DEM) →
:mod:`ompl_planner` (Reeds–Shepp / Dubins RRT* with the footprint, slopes and comms) →
:mod:`speed` (speed profile from the vehicle's limits) → :mod:`vehicle_sim` (kinematic bicycle +
trailer, pure pursuit) → :mod:`route` (the API: :func:`plan_route` → :class:`RouteResult`).

The names below are imported on first use: reading a site map (``planner.routing.site``, as
``planner check`` does) must not load OMPL and compile the numba kernels of the planner.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from planner.lazy import lazy_attributes

if TYPE_CHECKING:
    from planner.routing.curves import CurvePath, dubins, reeds_shepp
    from planner.routing.roadmap import Roadmap
    from planner.routing.route import (
        Comms,
        GeoPose,
        LocalPose,
        RouteResult,
        SiteContext,
        Violation,
        plan_route,
        prepare_site,
        site_roadmap,
    )
    from planner.routing.site import Site, SiteError, load_site, site_from_geojson
    from planner.routing.speed import calibrate_drivetrain, speed_limits, steady_speed_m_per_s
    from planner.routing.terrain import Terrain, TerrainError, flat_terrain, load_terrain

_WHERE = {
    "CurvePath": "curves",
    "dubins": "curves",
    "reeds_shepp": "curves",
    "Comms": "route",
    "GeoPose": "route",
    "LocalPose": "route",
    "RouteResult": "route",
    "SiteContext": "route",
    "Violation": "route",
    "plan_route": "route",
    "prepare_site": "route",
    "site_roadmap": "route",
    "Roadmap": "roadmap",
    "Site": "site",
    "SiteError": "site",
    "load_site": "site",
    "site_from_geojson": "site",
    "calibrate_drivetrain": "speed",
    "speed_limits": "speed",
    "steady_speed_m_per_s": "speed",
    "Terrain": "terrain",
    "TerrainError": "terrain",
    "flat_terrain": "terrain",
    "load_terrain": "terrain",
}


__getattr__ = lazy_attributes(__name__, _WHERE)


__all__ = [
    "Comms",
    "CurvePath",
    "GeoPose",
    "LocalPose",
    "Roadmap",
    "RouteResult",
    "Site",
    "SiteContext",
    "SiteError",
    "Terrain",
    "TerrainError",
    "Violation",
    "calibrate_drivetrain",
    "dubins",
    "flat_terrain",
    "load_site",
    "load_terrain",
    "plan_route",
    "prepare_site",
    "reeds_shepp",
    "site_from_geojson",
    "site_roadmap",
    "speed_limits",
    "steady_speed_m_per_s",
]
