"""A small typed adapter over OMPL's Python bindings for the guide vehicle.

Driving alone the state space is OMPL's ``ReedsSheppStateSpace`` (forward and reverse), towing
it is the forward-only ``DubinsStateSpace``, both with the 9.75 m turning radius. The planner
is RRT* (asymptotically optimal) on a custom objective: travel time of each Reeds–Shepp/Dubins
motion (per-segment speed caps, steering-actuator time at curvature steps, shift time at
cusps) plus hazard exposure (cost_per_m × metres inside). Validity: footprint circles against a
Euclidean distance field of the obstacles and the outside of the boundary, grade and side slope
from the DEM, and radio range / tether length from the operator's station.

Determinism: ``ompl.util.RNG.setSeed(seed)`` reseeds OMPL's seed generator before any OMPL object
of a query is made; every RNG the query then creates (sampler, planner) draws its seed from it in
creation order, so a query is a deterministic function of (inputs, seed) **when it stops on its
iteration cap** (``max_iterations``); it stops on the wall-clock budget only as a safety net, and
:attr:`PlannerOutput.stopped_by` says which happened. The simplification afterwards
(shortcutting and heading/position smoothing) is deterministic.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt

from planner.machines.schema import VehicleModel
from planner.routing.curves import CurvePath, Segment, dubins, reeds_shepp
from planner.routing.site import Site
from planner.routing.speed import SpeedLimits
from planner.routing.terrain import Terrain

__all__ = [
    "ClearanceMap",
    "Footprint",
    "OmplCarPlanner",
    "PlannerOutput",
    "Pose",
    "footprint_for",
    "steady_hitch_angle_rad",
]

Pose = tuple[float, float, float]  # x_m, y_m, yaw_rad in the site's local frame


def steady_hitch_angle_rad(
    radius_m: float, hitch_offset_m: float, trailer_length_m: float
) -> float:
    """Hitch angle on a circle of ``radius_m`` (the largest reached driving forward), rad.

    From φ̇ = v(κ(1 + a/L·cos φ) − sin φ / L) = 0 with κ = 1/R; for forward motion φ stays within
    ±this value whatever κ(t) in [−1/R, 1/R] when it starts there.
    """
    k, a, length = 1.0 / radius_m, hitch_offset_m, trailer_length_m
    # sin φ − a·κ·cos φ = L·κ  →  √(1 + (aκ)²)·sin(φ − atan(aκ)) = Lκ
    return math.atan(a * k) + math.asin(length * k / math.sqrt(1.0 + (a * k) ** 2))


@dataclass(frozen=True)
class Footprint:
    """Vehicle (and trailer) outline, in the vehicle frame (origin rear axle, x forward), m.

    Attributes:
        rear_m, front_m, half_width_m: vehicle rectangle from x = −rear_m to x = front_m.
        circle_x_m, circle_r_m: covering circles of the vehicle rectangle.
        towing: whether the trailer is attached.
        hitch_m: hitch point at x = −hitch_m.
        trailer_length_m: hitch to trailer axle.
        trailer_front_m, trailer_rear_m, trailer_half_width_m: trailer body, from its axle.
        trailer_circle_d_m, trailer_circle_r_m: covering circles of the trailer body, as
            distances behind the hitch along the trailer's axis.
        hitch_max_rad: largest hitch angle reached driving forward (checked against jackknife).
    """

    rear_m: float
    front_m: float
    half_width_m: float
    circle_x_m: tuple[float, ...]
    circle_r_m: float
    towing: bool
    hitch_m: float
    trailer_length_m: float
    trailer_front_m: float
    trailer_rear_m: float
    trailer_half_width_m: float
    trailer_circle_d_m: tuple[float, ...]
    trailer_circle_r_m: float
    hitch_max_rad: float


def _cover(start: float, end: float, half_width: float, n: int) -> tuple[tuple[float, ...], float]:
    step = (end - start) / n
    centres = tuple(start + step * (k + 0.5) for k in range(n))
    return centres, math.hypot(0.5 * step, half_width)


def footprint_for(vehicle: VehicleModel, towing: bool) -> Footprint:
    """The footprint of ``vehicle`` from its model file (trailer when ``towing``)."""
    g = vehicle.geometry
    rear = g.rear_overhang_m.v
    front = g.length_m.v - rear
    half = 0.5 * g.width_m.v
    cx, cr = _cover(-rear, front, half, 3)
    t = vehicle.trailer
    t_front = t.body_length_m.v - t.body_rear_overhang_m.v
    # body from the axle: x in [-rear_overhang, front]; along the axis from the hitch: d = L - x
    d_start, d_end = t.length_m.v - t_front, t.length_m.v + t.body_rear_overhang_m.v
    td, tr = _cover(d_start, d_end, 0.5 * t.body_width_m.v, 4)
    return Footprint(
        rear_m=rear,
        front_m=front,
        half_width_m=half,
        circle_x_m=cx,
        circle_r_m=cr,
        towing=towing,
        hitch_m=t.hitch_offset_m.v,
        trailer_length_m=t.length_m.v,
        trailer_front_m=t_front,
        trailer_rear_m=t.body_rear_overhang_m.v,
        trailer_half_width_m=0.5 * t.body_width_m.v,
        trailer_circle_d_m=td,
        trailer_circle_r_m=tr,
        hitch_max_rad=steady_hitch_angle_rad(
            vehicle.steering.min_turn_radius_m.v, t.hitch_offset_m.v, t.length_m.v
        ),
    )


@dataclass(frozen=True)
class ClearanceMap:
    """Distance to the nearest forbidden cell (obstacle or outside the boundary) and hazard cost.

    Attributes:
        x0_m, y0_m, cell_m: grid origin (centre of cell [0, 0]) and spacing, m.
        clear_m: shape (ny, nx), distance to forbidden ground, m, lowered by ``cell_m·√2`` so it
            never overstates the true clearance of any point in the cell.
        hazard_s_per_m: shape (ny, nx), summed cost_per_m of the hazards covering each cell.
    """

    x0_m: float
    y0_m: float
    cell_m: float
    clear_m: NDArray[np.float64]
    hazard_s_per_m: NDArray[np.float64]

    @staticmethod
    def build(site: Site, max_cells: int = 4_000_000) -> ClearanceMap:
        """Rasterise the site (rasterio) and compute the distance field (scipy EDT)."""
        from rasterio.features import rasterize
        from rasterio.transform import from_origin

        minx, miny, maxx, maxy = site.boundary.bounds
        area = (maxx - minx + 4) * (maxy - miny + 4)
        cell = max(0.25, math.sqrt(area / max_cells))
        x0, y0 = minx - 2.0, miny - 2.0
        nx = math.ceil((maxx - minx + 4.0) / cell) + 1
        ny = math.ceil((maxy - miny + 4.0) / cell) + 1
        # rows go up in y here; rasterio's rows go down, so rasterise flipped
        tf = from_origin(x0 - 0.5 * cell, y0 + (ny - 0.5) * cell, cell, cell)
        inside = rasterize([(site.boundary, 1)], out_shape=(ny, nx), transform=tf, fill=0)
        free = inside[::-1].astype(bool)
        if site.obstacles:
            obst = rasterize(
                [(z.polygon, 1) for z in site.obstacles],
                out_shape=(ny, nx),
                transform=tf,
                fill=0,
                all_touched=True,
            )
            free &= ~obst[::-1].astype(bool)
        clear = distance_transform_edt(free) * cell - cell * math.sqrt(2.0)
        hazard = np.zeros((ny, nx))
        for z in site.hazards:
            if z.cost_per_m > 0:
                h = rasterize(
                    [(z.polygon, 1)], out_shape=(ny, nx), transform=tf, fill=0, all_touched=True
                )
                hazard += z.cost_per_m * h[::-1]
        return ClearanceMap(x0, y0, cell, np.asarray(clear, float), hazard)


@dataclass(frozen=True)
class PlannerOutput:
    """What one planning query returns.

    Attributes:
        waypoints: poses (x_m, y_m, yaw_rad) joined by Reeds–Shepp/Dubins motions, start first.
        paths: the motion between consecutive waypoints.
        cost: objective value of the final path (s: travel time + hazard + shifts + steering).
        raw_cost: objective of RRT*'s path before simplification.
        first_solution_s: wall time to the first valid path (0 if the direct motion is valid).
        iterations: RRT* iterations run.
        stopped_by: "iterations" (deterministic), "time_budget" or "direct" (no search needed).
        compute_time_s: wall time of the whole query.
    """

    waypoints: tuple[Pose, ...]
    paths: tuple[CurvePath, ...]
    cost: float
    raw_cost: float
    first_solution_s: float
    iterations: int
    stopped_by: str
    compute_time_s: float


class OmplCarPlanner:
    """Plans one vehicle motion between two poses on a site.

    Args:
        site: the map (local frame).
        terrain: elevation; slopes checked against the vehicle's limits.
        vehicle: the model file.
        limits: speeds for the cost model (see :func:`planner.routing.speed.speed_limits`).
        towing: Dubins (forward only) with the trailer's footprint, else Reeds–Shepp.
        clearance: the distance field of ``site``.
        margin_m: required clearance of the footprint from obstacles and the boundary, m.
        station_xy_m: the operator's station, or None for no comms limit.
        comms_range_m: radio range or tether length from the station, m.
        check_step_m: spacing of the states checked along a motion, m.
    """

    def __init__(
        self,
        site: Site,
        terrain: Terrain,
        vehicle: VehicleModel,
        limits: SpeedLimits,
        towing: bool,
        clearance: ClearanceMap,
        margin_m: float,
        station_xy_m: tuple[float, float] | None,
        comms_range_m: float,
        check_step_m: float = 0.3,
    ) -> None:
        self.site = site
        self.terrain = terrain
        self.limits = limits
        self.towing = towing
        self.clearance = clearance
        self.margin_m = margin_m
        self.radius_m = vehicle.steering.min_turn_radius_m.v
        self.footprint = footprint_for(vehicle, towing)
        self.check_step_m = check_step_m
        self.station = station_xy_m
        self.comms_range_m = comms_range_m
        self.max_grade = vehicle.limits.max_grade_rad.v
        self.max_side = vehicle.limits.max_side_slope_rad.v
        self._cost_cache: dict[tuple[float, ...], float] = {}
        self._time_cache: dict[tuple[float, ...], float] = {}
        self._has_hazard = bool(clearance.hazard_s_per_m.any())
        self.state_valid = self._make_checker()

    # ---------------------------------------------------------------- validity

    def _make_checker(self) -> Callable[[float, float, float], bool]:
        fp, cm, ter = self.footprint, self.clearance, self.terrain
        # a footprint point moves at most step/2·(1 + reach/R) between two checked states
        reach = max(
            fp.front_m, fp.rear_m + (fp.hitch_m + fp.trailer_circle_d_m[-1] if fp.towing else 0.0)
        )
        between = 0.5 * self.check_step_m * (1.0 + reach / self.radius_m)
        need_v = fp.circle_r_m + self.margin_m + self.limits.tracking_allowance_m + between
        need_t = fp.trailer_circle_r_m + self.margin_m + self.limits.tracking_allowance_m + between
        clear = cm.clear_m
        ny, nx = clear.shape
        inv = 1.0 / cm.cell_m
        x0, y0 = cm.x0_m, cm.y0_m
        circ = fp.circle_x_m
        tz_inv = 1.0 / ter.cell_m
        tnx, tny = ter.z_m.shape[1], ter.z_m.shape[0]
        dzdx, dzdy = ter.dzdx, ter.dzdy
        tan_g, tan_s = math.tan(self.max_grade), math.tan(self.max_side)
        flat = not (np.any(dzdx) or np.any(dzdy))
        st = self.station
        r2 = self.comms_range_m**2
        hitch_angles = (-fp.hitch_max_rad, 0.0, fp.hitch_max_rad) if fp.towing else ()
        tdist = fp.trailer_circle_d_m

        def free(px: float, py: float, need: float) -> bool:
            j = int((px - x0) * inv + 0.5)
            i = int((py - y0) * inv + 0.5)
            if i < 0 or j < 0 or i >= ny or j >= nx:
                return False
            return bool(clear[i, j] >= need)

        # one circle about the vehicle's middle covering all three: most states pass on it
        mid = 0.5 * (circ[0] + circ[-1])
        need_all = need_v + 0.5 * (circ[-1] - circ[0])

        def valid(x: float, y: float, yaw: float) -> bool:
            if st is not None and (x - st[0]) ** 2 + (y - st[1]) ** 2 > r2:
                return False
            c, s = math.cos(yaw), math.sin(yaw)
            if not free(x + mid * c, y + mid * s, need_all):
                for d in circ:
                    if not free(x + d * c, y + d * s, need_v):
                        return False
            if not flat:
                j = min(max(int((x - ter.x0_m) * tz_inv + 0.5), 0), tnx - 1)
                i = min(max(int((y - ter.y0_m) * tz_inv + 0.5), 0), tny - 1)
                gx, gy = dzdx[i, j], dzdy[i, j]
                if abs(gx * c + gy * s) > tan_g or abs(-gx * s + gy * c) > tan_s:
                    return False
            if hitch_angles:
                hx, hy = x - fp.hitch_m * c, y - fp.hitch_m * s
                for phi in hitch_angles:
                    ct, stt = math.cos(yaw - phi), math.sin(yaw - phi)
                    for d in tdist:
                        if not free(hx - d * ct, hy - d * stt, need_t):
                            return False
            return True

        return valid

    def why_invalid(self, pose: Pose) -> str:
        """Name the first constraint a pose violates ("" if valid)."""
        x, y, yaw = pose
        if self.station is not None:
            d = math.hypot(x - self.station[0], y - self.station[1])
            if d > self.comms_range_m:
                return (
                    f"comms: {d:.1f} m from the operator station, beyond {self.comms_range_m:.1f} m"
                )
        where = self.site.where(x, y)
        if where != "open ground" and not where.startswith("inside hazard"):
            return f"footprint: the pose is {where}"
        g, s = self.terrain.slopes_rad(np.array([x]), np.array([y]), np.array([yaw]))
        if abs(g[0]) > self.max_grade:
            return (
                f"grade: {math.degrees(abs(g[0])):.1f} deg along the heading exceeds "
                f"{math.degrees(self.max_grade):.1f} deg"
            )
        if abs(s[0]) > self.max_side:
            return (
                f"side_slope: {math.degrees(abs(s[0])):.1f} deg exceeds "
                f"{math.degrees(self.max_side):.1f} deg"
            )
        if not self.state_valid(x, y, yaw):
            return (
                f"footprint: closer than the margin {self.margin_m:.2f} m (+ tracking "
                f"allowance {self.limits.tracking_allowance_m:.2f} m) to an obstacle or the "
                "boundary"
            )
        return ""

    def curve(self, a: Pose, b: Pose) -> CurvePath:
        """The Reeds–Shepp (or Dubins when towing) motion from ``a`` to ``b``."""
        return (dubins if self.towing else reeds_shepp)(a, b, self.radius_m)

    def motion_valid(self, a: Pose, b: Pose) -> bool:
        """Check every state ≤ ``check_step_m`` apart on the motion (own sampling, exact RS)."""
        path = self.curve(a, b)
        return self.path_valid(path)

    def path_valid(self, path: CurvePath) -> bool:
        """Check every state ≤ ``check_step_m`` apart along ``path``."""
        x0, y0, th0 = path.start
        valid = self.state_valid
        step = self.check_step_m
        for kind, length in path.segments:
            n = max(1, math.ceil(abs(length) / step))
            k = 0.0 if kind == "S" else (1.0 if kind == "L" else -1.0) / path.radius_m
            c0, s0 = math.cos(th0), math.sin(th0)
            for q in range(1, n + 1):
                u = length * q / n
                if k == 0.0:
                    x, y, th = x0 + u * c0, y0 + u * s0, th0
                else:
                    th = th0 + u * k
                    x = x0 + (math.sin(th) - s0) / k
                    y = y0 - (math.cos(th) - c0) / k
                if not valid(x, y, th):
                    return False
            x0, y0, th0 = x, y, th
        return True

    # ---------------------------------------------------------------- cost

    def segments_cost(
        self, segments: tuple[Segment, ...], start: Pose, hazard: bool = True
    ) -> float:
        """Objective of a segment chain from ``start``: time + hazard + shifts + steering, s."""
        lim = self.limits
        v_arc = min(lim.v_max_m_per_s, math.sqrt(lim.a_lat_m_per_s2 * self.radius_m))
        t = 0.0
        prev_k: float | None = None
        prev_dir = 0.0
        for kind, length in segments:
            d = 1.0 if length >= 0 else -1.0
            v = lim.v_max_m_per_s if d > 0 else lim.v_reverse_m_per_s
            k = 0.0 if kind == "S" else (1.0 if kind == "L" else -1.0) / self.radius_m
            if k != 0.0:
                v = min(v, v_arc)
            t += abs(length) / v
            if prev_k is not None:
                dk = abs(k - prev_k)
                if d != prev_dir:
                    # stop and go: standing time plus the lost braking and throttle-up time
                    t += lim.cusp_time_s(dk) + 0.5 * v / lim.a_throttle_m_per_s2
                    t += 0.5 * v / lim.a_decel_m_per_s2
                elif dk > 1e-12:
                    ell = lim.steer_window_m(dk)
                    t += max(0.0, lim.steer_time_s(dk) - ell / v)
            prev_k, prev_dir = k, d
        if hazard and self._has_hazard:
            t += self._hazard(segments, start)
        return t

    def _hazard_at(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        cm = self.clearance
        ny, nx = cm.hazard_s_per_m.shape
        j = np.clip(np.rint((x - cm.x0_m) / cm.cell_m).astype(np.intp), 0, nx - 1)
        i = np.clip(np.rint((y - cm.y0_m) / cm.cell_m).astype(np.intp), 0, ny - 1)
        return cm.hazard_s_per_m[i, j]

    def _hazard(self, segments: tuple[Segment, ...], start: Pose) -> float:
        # midpoint rule on pieces ≤ 1 m (the grid is 0.25–0.5 m)
        total = 0.0
        x0, y0, th0 = start
        for kind, length in segments:
            n = max(1, math.ceil(abs(length)))
            u = length * (np.arange(n) + 0.5) / n
            k = 0.0 if kind == "S" else (1.0 if kind == "L" else -1.0) / self.radius_m
            c0, s0 = math.cos(th0), math.sin(th0)
            if k == 0.0:
                xm, ym = x0 + u * c0, y0 + u * s0
                x0, y0 = x0 + length * c0, y0 + length * s0
            else:
                tm = th0 + u * k
                xm, ym = x0 + (np.sin(tm) - s0) / k, y0 - (np.cos(tm) - c0) / k
                th = th0 + length * k
                x0, y0, th0 = x0 + (math.sin(th) - s0) / k, y0 - (math.cos(th) - c0) / k, th
            total += float(self._hazard_at(xm, ym).sum()) * abs(length) / n
        return total

    def hazard_chord(self, a: Pose, b: Pose, length_m: float) -> float:
        """Search estimate of hazard exposure: mean cost per m on the chord a–b × path length."""
        cm = self.clearance
        hz = cm.hazard_s_per_m
        ny, nx = hz.shape
        n = min(16, max(2, math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / 2.0)))
        total = 0.0
        for q in range(n):
            f = (q + 0.5) / n
            j = int((a[0] + f * (b[0] - a[0]) - cm.x0_m) / cm.cell_m + 0.5)
            i = int((a[1] + f * (b[1] - a[1]) - cm.y0_m) / cm.cell_m + 0.5)
            if 0 <= i < ny and 0 <= j < nx:
                total += hz[i, j]
        return float(total) / n * length_m

    def motion_time(self, a: Pose, b: Pose) -> float:
        """The time part of :meth:`motion_cost` (no hazard), s (memoised)."""
        key = (*a, *b)
        hit = self._time_cache.get(key)
        if hit is not None:
            return hit
        path = self.curve(a, b)
        c = self.segments_cost(path.segments, a, hazard=False)
        if len(self._time_cache) > 200_000:
            self._time_cache.clear()
        self._time_cache[key] = c
        return c

    def motion_cost(self, a: Pose, b: Pose) -> float:
        """Objective of the direct motion a → b, s (memoised)."""
        key = (*a, *b)
        hit = self._cost_cache.get(key)
        if hit is not None:
            return hit
        path = self.curve(a, b)
        c = self.segments_cost(path.segments, a)
        if len(self._cost_cache) > 200_000:
            self._cost_cache.clear()
        self._cost_cache[key] = c
        return c

    # ---------------------------------------------------------------- planning

    def plan(
        self,
        start: Pose,
        goal: Pose,
        time_budget_s: float,
        max_iterations: int,
        seed: int,
        range_m: float | None = None,
    ) -> PlannerOutput | None:
        """Plan from ``start`` to ``goal``; None if RRT* finds no path within its limits.

        The direct motion is tried first and kept as the answer if valid and no RRT* path is
        cheaper; RRT* then runs (seeded) and its path is shortcut and smoothed.
        """
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou

        t0 = time.perf_counter()
        if not (self.state_valid(*start) and self.state_valid(*goal)):
            return None  # plan_route names the violated constraint (why_invalid)
        ou.setLogLevel(ou.LOG_NONE)
        ou.RNG.setSeed(max(1, int(seed)))  # before any OMPL object of this query exists
        space = (
            ob.DubinsStateSpace(self.radius_m)
            if self.towing
            else ob.ReedsSheppStateSpace(self.radius_m)
        )
        minx, miny, maxx, maxy = self.site.boundary.bounds
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(0, minx)
        bounds.setLow(1, miny)
        bounds.setHigh(0, maxx)
        bounds.setHigh(1, maxy)
        space.setBounds(bounds)
        si = ob.SpaceInformation(space)
        valid = self.state_valid
        si.setStateValidityChecker(lambda s: valid(s.getX(), s.getY(), s.getYaw()))
        si.setStateValidityCheckingResolution(self.check_step_m / si.getMaximumExtent())
        si.setup()
        planner_self = self

        # RRT* calls the objective ~50 times per iteration, so the search prices a motion from
        # OMPL's own (C++) lengths: comparing the Reeds–Shepp length with the forward and the
        # backward Dubins lengths tells whether it is all forward (length / top speed), all
        # reverse (length / reverse speed) or has a cusp (then one cusp's standing time is
        # added, a lower bound); hazard exposure is estimated along the chord. The simplifier
        # afterwards minimises the exact objective (segment speeds, steering, every cusp).
        dub = ob.DubinsStateSpace(self.radius_m)
        v_fwd, v_rev = self.limits.v_max_m_per_s, self.limits.v_reverse_m_per_s
        hazard_boxes = [z.polygon.bounds for z in self.site.hazards if z.cost_per_m > 0]
        towing = self.towing
        cusp_min_s = self.limits.cusp_time_s(0.0)  # a lower bound: one cusp, no steering

        def near_hazard(a: Pose, b: Pose, length: float) -> bool:
            # the path stays within length/2 of one of its ends
            half = 0.5 * length
            for hb in hazard_boxes:
                for p in (a, b):
                    dx = max(hb[0] - p[0], 0.0, p[0] - hb[2])
                    dy = max(hb[1] - p[1], 0.0, p[1] - hb[3])
                    if dx * dx + dy * dy <= half * half:
                        return True
            return False

        def search_cost(s1: object, s2: object) -> float:
            length = space.distance(s1, s2)
            a = (s1.getX(), s1.getY(), s1.getYaw())  # type: ignore[attr-defined]
            b = (s2.getX(), s2.getY(), s2.getYaw())  # type: ignore[attr-defined]
            hazard = (
                planner_self.hazard_chord(a, b, length)
                if hazard_boxes and near_hazard(a, b, length)
                else 0.0
            )
            if towing or dub.distance(s1, s2) <= length + 1e-9:
                return float(length / v_fwd) + hazard
            if dub.distance(s2, s1) <= length + 1e-9:
                return float(length / v_rev) + hazard
            return float(length / v_fwd) + cusp_min_s + hazard

        class _TimeObjective(ob.OptimizationObjective):
            def motionCost(self, s1: object, s2: object) -> object:
                return ob.Cost(search_cost(s1, s2))

            def stateCost(self, s: object) -> object:
                return ob.Cost(0.0)

        objective = _TimeObjective(si)
        pdef = ob.ProblemDefinition(si)
        sa, sb = si.allocState(), si.allocState()
        sa.setX(start[0])
        sa.setY(start[1])
        sa.setYaw(start[2])
        sb.setX(goal[0])
        sb.setY(goal[1])
        sb.setYaw(goal[2])
        pdef.setStartAndGoalStates(sa, sb, 1e-6)
        pdef.setOptimizationObjective(objective)

        direct_ok = self.motion_valid(start, goal)
        first = [0.0 if direct_ok else math.nan]
        planner = og.RRTstar(si)
        planner.setRange(range_m if range_m is not None else max(20.0, 4.0 * self.radius_m))
        planner.setGoalBias(0.05)
        planner.setProblemDefinition(pdef)
        planner.setup()
        deadline = t0 + time_budget_s
        stop = ["iterations"]

        def done() -> bool:
            now = time.perf_counter()
            if math.isnan(first[0]) and math.isfinite(planner.bestCost().value()):
                first[0] = now - t0
            if planner.numIterations() >= max_iterations:
                stop[0] = "iterations"
                return True
            if now >= deadline:
                stop[0] = "time_budget"
                return True
            return False

        planner.solve(ob.PlannerTerminationCondition(done))
        iterations = int(planner.numIterations())
        candidates: list[list[Pose]] = []
        if pdef.hasExactSolution():
            states = pdef.getSolutionPath().getStates()
            candidates.append([(s.getX(), s.getY(), s.getYaw()) for s in states])
        if direct_ok:
            candidates.append([start, goal])
        if not candidates:
            return None
        best: list[Pose] | None = None
        best_cost, raw_cost = math.inf, math.nan
        for wps in candidates:
            wps[0], wps[-1] = start, goal  # exact asked poses (OMPL copies them in)
            c_raw = self._chain_cost(wps)
            if math.isnan(raw_cost):
                raw_cost = c_raw
            improved = self.simplify(wps)
            c = self._chain_cost(improved)
            if c < best_cost - 1e-9:
                best, best_cost = improved, c
        if direct_ok and self.motion_cost(start, goal) <= best_cost * (1.0 + 1e-4):
            # an extra waypoint that saves < 0.01 % is not worth it: keep the exact single curve
            best, best_cost = [start, goal], self.motion_cost(start, goal)
        assert best is not None  # candidates is not empty
        paths = tuple(self.curve(a, b) for a, b in itertools.pairwise(best))
        return PlannerOutput(
            waypoints=tuple(best),
            paths=paths,
            cost=best_cost,
            raw_cost=raw_cost,
            first_solution_s=first[0] if not math.isnan(first[0]) else time.perf_counter() - t0,
            iterations=iterations,
            stopped_by=stop[0] if pdef.hasExactSolution() or not direct_ok else "direct",
            compute_time_s=time.perf_counter() - t0,
        )

    def _chain_cost(self, wps: list[Pose]) -> float:
        return sum(self.motion_cost(a, b) for a, b in itertools.pairwise(wps))

    def simplify(self, wps: list[Pose], rounds: int = 2) -> list[Pose]:
        """Deterministic shortcutting, then heading/position smoothing of interior waypoints."""
        out = self._shortcut(list(wps))
        for _ in range(rounds):
            changed = False
            for k in range(1, len(out) - 1):
                a, p, b = out[k - 1], out[k], out[k + 1]
                base = self.motion_cost(a, p) + self.motion_cost(p, b)
                best_p, best_c = p, base
                for dx, dy, dth in _NUDGES:
                    q = (p[0] + dx, p[1] + dy, p[2] + dth)
                    c = self.motion_cost(a, q) + self.motion_cost(q, b)
                    if c < best_c - 1e-6 and self.motion_valid(a, q) and self.motion_valid(q, b):
                        best_p, best_c = q, c
                if best_p is not p:
                    out[k] = best_p
                    changed = True
            out = self._shortcut(out)
            if not changed:
                break
        return out

    def _shortcut(self, wps: list[Pose]) -> list[Pose]:
        out = [wps[0]]
        i = 0
        n = len(wps)
        while i < n - 1:
            nxt = i + 1
            for j in range(n - 1, i + 1, -1):
                chain = sum(self.motion_cost(wps[k], wps[k + 1]) for k in range(i, j))
                if self.motion_cost(wps[i], wps[j]) <= chain + 1e-9 and self.motion_valid(
                    wps[i], wps[j]
                ):
                    nxt = j
                    break
            out.append(wps[nxt])
            i = nxt
        return out


_NUDGES = tuple(
    (dx, dy, dth)
    for dth in (0.0, -0.15, 0.15, -0.05, 0.05)
    for dx, dy in ((0.0, 0.0), (-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0))
    if (dx, dy, dth) != (0.0, 0.0, 0.0)
)
