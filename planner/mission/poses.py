"""Where the vehicle stops for each point, and where the arm sits on its carrier.

Frames. Local site frame: x east, y north, m (the routing site's transverse Mercator frame).
Vehicle pose: (x_m, y_m, yaw_rad) of the rear-axle midpoint, yaw anticlockwise from +x. Carrier
frame: the vehicle's own (auger mode) or the trailer's (ablation mode; rear-axle midpoint of the
trailer on the ground, trailer straight behind the vehicle at the stop), x forward, y left, z up.
Arm base frame {0}: as in the arm's model file, placed on the carrier by :class:`ArmMount`.

A stop is valid when the vehicle's (and trailer's) footprint stays inside the site boundary and
clear of obstacles by the safety margin, clears every *other* sampling point by
``point_clearance_m`` (so no wheel drives over a point still to be sampled), and stands on ground
within the vehicle's grade and side-slope limits. Each point gets up to ``heading_candidates``
valid stops (headings evenly spaced); the scheduler picks among them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import MultiPoint, Point, Polygon
from shapely.ops import unary_union

from planner.data import config_file
from planner.errors import InputError, ModelFileError
from planner.machines import ArmModel, VehicleModel, read_yaml
from planner.mission.schema import Mission, MountSpec
from planner.routing.site import Site
from planner.routing.terrain import Terrain

__all__ = [
    "ArmMount",
    "StopPose",
    "carrier_offset_m",
    "footprint",
    "load_mount",
    "stop_candidates",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ArmMount:
    """The arm's base frame {0} on its carrier.

    Attributes:
        origin_m: origin of {0} in the carrier frame, shape (3,), m.
        R_carrier_from_arm: rotation, shape (3, 3).
        work_reach_m: auger arm: joint-1 position for drilling; trailer arm: distance of a
            spot from the column along x0 at the nominal stop, m.
        source: where the numbers come from.
    """

    origin_m: FloatArray
    R_carrier_from_arm: FloatArray
    work_reach_m: float
    source: str

    def to_carrier(self, p_in_arm_m: FloatArray) -> FloatArray:
        """Point(s) from the arm frame to the carrier frame; shape (3,) or (N, 3), m."""
        return np.asarray(p_in_arm_m) @ self.R_carrier_from_arm.T + self.origin_m

    def to_arm(self, p_in_carrier_m: FloatArray) -> FloatArray:
        """Point(s) from the carrier frame to the arm frame; shape (3,) or (N, 3), m."""
        return (np.asarray(p_in_carrier_m) - self.origin_m) @ self.R_carrier_from_arm


def _rotation(arm: ArmModel, yaw_rad: float) -> FloatArray:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    g = np.asarray(arm.gravity_m_per_s2.vec)
    down = g / (np.linalg.norm(g) or 1.0)
    if abs(down[2]) > 0.9:
        # trailer arm: z0 up (gravity along -z0); x0 at yaw in the carrier plane
        x0 = np.array([c, s, 0.0])
        z0 = np.array([0.0, 0.0, 1.0]) * (-np.sign(down[2]))
        y0 = np.cross(z0, x0)
    else:
        # auger arm: y0 down (gravity along +y0), z0 horizontal at yaw
        z0 = np.array([c, s, 0.0])
        y0 = np.array([0.0, 0.0, -1.0]) * np.sign(down[1] if down[1] != 0 else 1.0)
        x0 = np.cross(y0, z0)
    return np.column_stack([x0, y0, z0])


def load_mount(arm: ArmModel, spec: MountSpec | None, drill_position_m: float) -> ArmMount:
    """The mounting of ``arm``: the mission's ``mount`` or ``config/arm_mounts.yaml``.

    Raises:
        ModelFileError: the config file lacks an entry for this arm and the mission gives none.
    """
    if spec is not None and spec.model_fields_set >= {"origin_m", "axis_yaw_deg", "work_reach_m"}:
        yaw = math.radians(spec.axis_yaw_deg)
        reach = drill_position_m if _is_auger(arm) else spec.work_reach_m
        return ArmMount(
            np.asarray(spec.origin_m, float), _rotation(arm, yaw), reach, "mission file: mount"
        )
    if spec is not None:
        # a partial mount: the fields it gives over this arm's own entry in the config file
        # (MountSpec's defaults are the auger arm's, wrong for the trailer arm)
        base = load_mount(arm, None, drill_position_m)
        given = spec.model_fields_set
        origin = np.asarray(spec.origin_m, float) if "origin_m" in given else base.origin_m
        rot = (
            _rotation(arm, math.radians(spec.axis_yaw_deg))
            if "axis_yaw_deg" in given
            else base.R_carrier_from_arm
        )
        own = "work_reach_m" in given and not _is_auger(arm)
        return ArmMount(
            origin,
            rot,
            spec.work_reach_m if own else base.work_reach_m,
            f"mission file: mount ({', '.join(sorted(given))}), the rest from {base.source}",
        )
    path = config_file("arm_mounts.yaml")
    data = read_yaml(path)
    key = "auger_arm" if _is_auger(arm) else "trailer_arm"
    entry = data.get(key) if isinstance(data, dict) else None
    if not isinstance(entry, dict):
        raise ModelFileError(
            str(path), key, "no mounting for this arm", "add `mount:` to the mission"
        )
    try:
        origin = np.asarray(entry["origin_m"]["value"], float)
        yaw = math.radians(float(entry["axis_yaw_deg"]["value"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelFileError(str(path), key, f"malformed entry: {exc}") from exc
    if _is_auger(arm):
        reach = drill_position_m
    else:
        reach = float(entry.get("nominal_reach_m", {}).get("value", 0.9))
    return ArmMount(origin, _rotation(arm, yaw), reach, f"{Path(path).name}: {key} (assumed)")


def _is_auger(arm: ArmModel) -> bool:
    # the auger arm is the PPR one with gravity along y0 (8.13)
    g = arm.gravity_m_per_s2.vec
    return abs(g[1]) > abs(g[2])


def carrier_offset_m(mission: Mission, vehicle: VehicleModel) -> float:
    """x of the carrier origin in the vehicle frame, m: 0 (auger), −(hitch + drawbar) (trailer)."""
    if mission.mode == "onboard_auger":
        return 0.0
    return -(vehicle.trailer.hitch_offset_m.v + vehicle.trailer.length_m.v)


def _rect(x0: float, x1: float, half_w: float) -> FloatArray:
    return np.array([[x0, -half_w], [x1, -half_w], [x1, half_w], [x0, half_w]])


def footprint(vehicle: VehicleModel, pose: tuple[float, float, float], towing: bool) -> Polygon:
    """Footprint of the vehicle (and straight trailer when ``towing``) at ``pose``, local m."""
    g = vehicle.geometry
    ro = g.rear_overhang_m.v
    parts = [_rect(-ro, g.length_m.v - ro, 0.5 * g.width_m.v)]
    if towing:
        t = vehicle.trailer
        axle = -(t.hitch_offset_m.v + t.length_m.v)
        rear = axle - t.body_rear_overhang_m.v
        parts.append(_rect(rear, rear + t.body_length_m.v, 0.5 * t.body_width_m.v))
        # the drawbar, 0.1 m wide
        parts.append(_rect(axle, -t.hitch_offset_m.v, 0.05))
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s], [s, c]])
    polys = [Polygon(p @ R.T + np.array([x, y])) for p in parts]
    out = unary_union(polys)
    return out if isinstance(out, Polygon) else out.convex_hull


@dataclass(frozen=True)
class StopPose:
    """A vehicle stop for one point.

    Attributes:
        point_id: the point served.
        x_m, y_m, yaw_rad: vehicle rear-axle pose in the local frame.
        clearance_points_m: footprint to the nearest other sampling point, m (inf if none).
        clearance_obstacles_m: footprint to the nearest obstacle, m (inf if none).
        grade_rad, side_slope_rad: ground slopes at the stop.
    """

    point_id: str
    x_m: float
    y_m: float
    yaw_rad: float
    clearance_points_m: float
    clearance_obstacles_m: float
    grade_rad: float
    side_slope_rad: float

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x_m, y_m, yaw_rad)."""
        return (self.x_m, self.y_m, self.yaw_rad)


@dataclass(frozen=True)
class StopSearch:
    """The candidates found for one point, and why the others were refused (for messages)."""

    point_id: str
    candidates: tuple[StopPose, ...]
    refused: dict[str, int]


def stop_candidates(
    mission: Mission,
    site: Site,
    terrain: Terrain,
    vehicle: VehicleModel,
    mount: ArmMount,
    p_work_in_arm_m: FloatArray,
    points_xy_m: FloatArray,
) -> list[StopSearch]:
    """Valid stops for every point, best clearance first.

    Args:
        p_work_in_arm_m: the ground point the arm works on, in the arm frame, shape (3,), m.
        points_xy_m: every mission point in the local frame, shape (N, 2), m, mission order.
    """
    towing = mission.mode == "trailer_ablation"
    p_c = mount.to_carrier(np.asarray(p_work_in_arm_m, float))
    p_v = np.array([p_c[0] + carrier_offset_m(mission, vehicle), p_c[1]])
    obstacles = site.obstacle_union
    margin = mission.safety.obstacle_margin_m
    clear_pts = mission.safety.point_clearance_m
    max_grade = vehicle.limits.max_grade_rad.v
    max_side = vehicle.limits.max_side_slope_rad.v
    n_head = mission.planning.heading_candidates
    out: list[StopSearch] = []
    for i, pt in enumerate(mission.points):
        px, py = points_xy_m[i]
        others = [tuple(points_xy_m[k]) for k in range(len(mission.points)) if k != i]
        others_geom = MultiPoint(others) if others else None
        if pt.stop_heading_deg is not None:
            yaws = [site.frame.yaw_from_heading(pt.lon_deg, pt.lat_deg, pt.stop_heading_deg)]
        else:
            yaws = [2.0 * math.pi * k / n_head for k in range(n_head)]
        cands: list[StopPose] = []
        refused = {"boundary": 0, "obstacle": 0, "sampling point": 0, "slope": 0}
        for yaw in yaws:
            c, s = math.cos(yaw), math.sin(yaw)
            x = px - (c * p_v[0] - s * p_v[1])
            y = py - (s * p_v[0] + c * p_v[1])
            fp = footprint(vehicle, (x, y, yaw), towing)
            if not site.boundary.contains(fp.buffer(margin)):
                refused["boundary"] += 1
                continue
            d_obs = float(fp.distance(obstacles)) if not obstacles.is_empty else math.inf
            if d_obs < margin:
                refused["obstacle"] += 1
                continue
            d_pts = float(fp.distance(others_geom)) if others_geom is not None else math.inf
            if d_pts < clear_pts or fp.covers(Point(px, py)):
                refused["sampling point"] += 1
                continue
            grade, side = terrain.slopes_rad(np.array([x]), np.array([y]), np.array([yaw]))
            if abs(float(grade[0])) > max_grade or abs(float(side[0])) > max_side:
                refused["slope"] += 1
                continue
            cands.append(StopPose(pt.id, x, y, yaw, d_pts, d_obs, float(grade[0]), float(side[0])))
        cands.sort(key=lambda p: -min(p.clearance_points_m, p.clearance_obstacles_m, 10.0))
        out.append(StopSearch(pt.id, tuple(cands), refused))
    return out


def check_point_on_site(site: Site, mission: Mission, points_xy_m: FloatArray) -> None:
    """Refuse points outside the boundary or inside an obstacle (bad input).

    Raises:
        InputError: naming the point (``points[i]``), where it is and what to do.
    """
    for i, pt in enumerate(mission.points):
        x, y = float(points_xy_m[i, 0]), float(points_xy_m[i, 1])
        where = site.where(x, y)
        if where.startswith("outside") or where.startswith("inside obstacle"):
            raise InputError(
                f"points[{i}] (id {pt.id!r}) at lon {pt.lon_deg}, lat {pt.lat_deg} is {where}",
                "move the point onto open ground inside the site boundary",
            )
