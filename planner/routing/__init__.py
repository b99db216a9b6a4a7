"""Vehicle routing over a site map: OMPL planning, speed profile, forward-simulation check.

Stages, data flowing one way: :mod:`site` (GeoJSON → local frame) and :mod:`terrain` (DEM) →
:mod:`ompl_planner` (Reeds–Shepp / Dubins RRT* with the footprint, slopes and comms) →
:mod:`speed` (speed profile from the vehicle's limits) → :mod:`vehicle_sim` (kinematic bicycle +
trailer, pure pursuit) → :mod:`route` (the API: :func:`plan_route` → :class:`RouteResult`).
"""

from planner.routing.curves import CurvePath, dubins, reeds_shepp
from planner.routing.route import (
    Comms,
    GeoPose,
    LocalPose,
    RouteResult,
    SiteContext,
    Violation,
    plan_route,
    prepare_site,
)
from planner.routing.site import Site, SiteError, load_site, site_from_geojson
from planner.routing.speed import calibrate_drivetrain, speed_limits, steady_speed_m_per_s
from planner.routing.terrain import Terrain, TerrainError, flat_terrain, load_terrain

__all__ = [
    "Comms",
    "CurvePath",
    "GeoPose",
    "LocalPose",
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
    "speed_limits",
    "steady_speed_m_per_s",
]
