"""Preparing a mission for planning: site, terrain, machines, arm mounting, every point in the
site's local frame, and the vehicle stops that put each point in the arm's reach."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.dynamics.kinematics import forward_kinematics
from planner.errors import InputError
from planner.machines import ArmModel, VehicleModel
from planner.mission.geometry import AugerGeometry, auger_geometry
from planner.mission.inputs import check_comms_station, load_mission_machines
from planner.mission.poses import (
    ArmMount,
    StopSearch,
    check_point_on_site,
    load_mount,
    stop_candidates,
)
from planner.mission.schema import Mission
from planner.routing.site import Site, load_site
from planner.routing.terrain import Terrain, flat_terrain, load_terrain

__all__ = ["Pose", "Prepared", "prepare_mission"]

FloatArray = NDArray[np.float64]
Pose = tuple[float, float, float]
"""A vehicle pose in the site's local frame: (x_m east, y_m north, yaw_rad from east)."""


@dataclass
class Prepared:
    """Everything the planner derives from a mission before planning (also for ``check``).

    Attributes:
        mission: the validated mission.
        site, terrain: the site map and its ground (flat when the mission gives no DEM).
        vehicle, arm: the machines, with the mission's overrides.
        mount: where the arm sits on its carrier.
        points_xy_m: the points in the site's local frame, shape (n, 2): x, y, m.
        base_pose: the base (staging area) as a :data:`Pose`.
        stops: per point, the vehicle stops that reach it (and why others were refused).
        auger: auger missions: the drilling geometry (None for ablation).
        p_work_in_arm_m: the work point (the ground under the drill / the ablation spot) in
            the arm base frame {0}, shape (3,), m.
        comms_range_m: radio range or tether length in force, m.
    """

    mission: Mission
    site: Site
    terrain: Terrain
    vehicle: VehicleModel
    arm: ArmModel
    mount: ArmMount
    points_xy_m: FloatArray
    base_pose: Pose
    stops: list[StopSearch]
    auger: AugerGeometry | None
    p_work_in_arm_m: FloatArray
    comms_range_m: float


def prepare_mission(mission: Mission) -> Prepared:
    """Load site, terrain and machines; check points; find stop candidates.

    Raises:
        InputError: unreadable site/terrain/model, a point outside the site or on an obstacle,
            a depth beyond the arm, a base outside the site; a
            :class:`~planner.mission.inputs.MissionFieldError` for an override that makes a
            machine invalid, an arm that does not suit the mode, a payload over a capacity,
            radio or tether comms on a site without the operator station.
    """
    site = load_site(mission.site.map)
    dem = mission.site.terrain_file
    terrain = (
        load_terrain(dem, site, vertical_unit=mission.site.terrain_vertical_unit)
        if dem
        else flat_terrain(site)
    )
    check_comms_station(mission, site)  # the routing stage would refuse it mid-plan
    # overrides blamed at their mission field; arm vs mode and payload capacities checked
    vehicle, arm = load_mission_machines(mission)
    mount = load_mount(arm, mission.mount, mission.auger.drill_position_m)
    lon = np.array([p.lon_deg for p in mission.points])
    lat = np.array([p.lat_deg for p in mission.points])
    x, y = site.frame.to_local(lon, lat)
    pts = np.column_stack([x, y])
    check_point_on_site(site, mission, pts)
    bx, by = site.frame.to_local(mission.base.lon_deg, mission.base.lat_deg)
    bx_f, by_f = float(bx), float(by)
    where = site.where(bx_f, by_f)
    if where.startswith("outside") or where.startswith("inside obstacle"):
        raise InputError(
            f"base at lon {mission.base.lon_deg}, lat {mission.base.lat_deg} is {where}",
            "put the base on open ground inside the site (the staging area)",
        )
    yaw = site.frame.yaw_from_heading(
        mission.base.lon_deg, mission.base.lat_deg, mission.base.heading_deg
    )
    geom: AugerGeometry | None = None
    if mission.mode == "onboard_auger":
        geom = auger_geometry(arm, mission.auger, mission.safety, float(mount.origin_m[2]))
        for i, pt in enumerate(mission.points):
            if pt.depth_m > geom.max_depth_m + 1e-9:
                raise InputError(
                    f"points[{i}] (id {pt.id!r}): depth_m = {pt.depth_m} m is beyond the arm's "
                    f"reach of {geom.max_depth_m:.3f} m below the ground",
                    "sample at most 0.140 m deep (seed 8.1) or change the mounting",
                )
        body_q = np.array([geom.drill_m, geom.surface_q2_m, 0.0])
        p_work = forward_kinematics(arm, body_q).p_tool_in_base_m
    else:
        # the spot at the nominal reach along x0, on the ground (z0 up, frame {0} at mount z)
        p_work = np.array([mount.work_reach_m, 0.0, -float(mount.origin_m[2])])
    stops = stop_candidates(mission, site, terrain, vehicle, mount, p_work, pts)
    kind = mission.comms.kind
    default_range = (
        vehicle.comms.radio_range_m.v if kind == "radio" else vehicle.comms.tether_length_m.v
    )
    return Prepared(
        mission=mission,
        site=site,
        terrain=terrain,
        vehicle=vehicle,
        arm=arm,
        mount=mount,
        points_xy_m=pts,
        base_pose=(bx_f, by_f, yaw),
        stops=stops,
        auger=geom,
        p_work_in_arm_m=np.asarray(p_work, float),
        comms_range_m=mission.comms.range_m or default_range,
    )
