"""A mission plan as GIS geometry: :func:`plan_geometry` turns a :class:`MissionPlan` into the
plain :class:`planner.gis.PlanGeometry` (legs, stops, samples, site zones, radio range, all in
WGS84) that :func:`planner.gis.write_plan_geojson` writes as ``plan.geojson``::

    write_plan_geojson(plan_geometry(plan), out_dir / "plan.geojson")
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from planner.gis.geojson_out import LegLine, PlanGeometry, RadioRange, SamplePointOut, StopPoint
from planner.mission.schema import SamplePoint
from planner.routing.route import RouteResult

if TYPE_CHECKING:
    from planner.mission.plan import MissionPlan

__all__ = ["plan_geometry"]


def _soil(point: SamplePoint) -> str:
    soil = point.soil
    if isinstance(soil, str):
        return soil
    return f"{soil.torque_Nm:g} N·m, {soil.thrust_N:g} N"


def plan_geometry(plan: MissionPlan) -> PlanGeometry:
    """Legs (trip, duration, length, start time; the leg CSVs' paths), stops (heading, the
    points served, arrival and departure), samples (trip, depth, soil, time taken), the site's
    zones and the radio or tether range of ``plan``. A plan without its prepared site (none is
    kept) gives the samples alone."""
    from planner.routing.geojson import site_zones

    m = plan.mission
    prep = plan.prepared
    taken = {s.id: s for s in plan.samples}
    samples = [
        SamplePointOut(
            p.id,
            p.lon_deg,
            p.lat_deg,
            p.depth_m if m.mode == "onboard_auger" else None,
            _soil(p),
            taken[p.id].trip + 1 if p.id in taken else None,
            taken[p.id].start_s if p.id in taken else None,
        )
        for p in m.points
    ]
    if prep is None:
        return PlanGeometry(name=m.name, samples=samples)
    site = prep.site
    start_of: dict[int, float] = {}
    for a in plan.timeline.activities:
        leg_index = a.detail.get("leg")
        if a.kind == "drive" and isinstance(leg_index, int):
            start_of.setdefault(leg_index, a.start_s)
    legs = []
    for leg in plan.legs:
        route = leg.route
        if isinstance(route, RouteResult) and len(route.lon_deg) >= 2:
            lonlat = [
                (float(a), float(b)) for a, b in zip(route.lon_deg, route.lat_deg, strict=True)
            ]
        elif len(leg.path_xy_m) >= 2:
            lon, lat = site.frame.to_lonlat(leg.path_xy_m[:, 0], leg.path_xy_m[:, 1])
            lonlat = [
                (float(a), float(b))
                for a, b in zip(np.atleast_1d(lon), np.atleast_1d(lat), strict=True)
            ]
        else:
            continue
        legs.append(
            LegLine(
                leg.trip + 1,
                f"{leg.from_id}->{leg.to_id}",
                lonlat,
                leg.duration_s,
                leg.length_m,
                start_of.get(leg.index),
                route.cusps if isinstance(route, RouteResult) else 0,
                leg.feasible and leg.verified,
            )
        )
    arrive: dict[str, float] = {}
    depart: dict[str, float] = {}
    trip_of: dict[str, int] = {}
    for a in plan.timeline.activities:
        sid = a.sample_id
        if sid is None:
            continue
        arrive.setdefault(sid, a.start_s)
        depart[sid] = a.end_s
        trip_of[sid] = a.trip + 1
    stops = [
        StopPoint(
            pid, s.lon_deg, s.lat_deg, s.heading_deg, trip_of.get(pid, 0), (pid,),
            arrive.get(pid), depart.get(pid),
        )
        for pid, s in plan.stops.items()
    ]  # fmt: skip
    radio = None
    station = site.station_xy_m
    if station is not None and np.isfinite(prep.comms_range_m):
        lon0, lat0 = site.frame.to_lonlat(station[0], station[1])
        radio = RadioRange(float(lon0), float(lat0), prep.comms_range_m, m.comms.kind)
    return PlanGeometry(
        name=m.name, legs=legs, stops=stops, samples=samples, zones=site_zones(site), radio=radio
    )
