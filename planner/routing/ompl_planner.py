"""A small typed adapter over OMPL's Python bindings for the guide vehicle.

Driving alone the state space is OMPL's ``ReedsSheppStateSpace`` (forward and reverse), towing
it is the forward-only ``DubinsStateSpace``, both with the 9.75 m turning radius. The planner
is RRT* (asymptotically optimal; r-disc neighbours within its range) whose objective is the
planner's exact cost (:mod:`planner.routing.kernels`, compiled): travel time of each motion at
the speed the vehicle may hold (top / reverse speed, engine power on the grade of the DEM,
lateral acceleration on the side slope), the steering-actuator time at curvature steps, shift
time at cusps, plus hazard exposure (cost_per_m × metres inside). Validity: footprint circles
(the trailer's at every hitch angle it can reach driving forward) against a Euclidean distance
field of the obstacles and the outside of the boundary, grade and side slope from the DEM, and
radio range / tether length from the operator's station; a whole motion is checked in one
compiled call (a custom ``MotionValidator``).

Determinism: ``ompl.util.RNG.setSeed(seed)`` reseeds OMPL's seed generator before any OMPL object
of a query is made; every RNG the query then creates (sampler, planner) draws its seed from it in
creation order, so a query is a deterministic function of (inputs, seed) **when it stops on its
iteration cap** (``max_iterations``); it stops on the wall-clock budget only as a safety net, and
:attr:`PlannerOutput.stopped_by` says which happened. The simplification afterwards
(shortcutting and heading/position smoothing) is deterministic.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import os
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from planner.machines.schema import VehicleModel
from planner.routing import kernels as K
from planner.routing.curves import CurvePath, Segment
from planner.routing.disk_cache import clearance_cache_dir, write_npz_atomic
from planner.routing.disk_cache import evict as _evict
from planner.routing.site import Site
from planner.routing.speed import G, SpeedLimits
from planner.routing.terrain import Terrain

__all__ = [
    "CLEARANCE_CACHE_KEEP",
    "CLEARANCE_CACHE_VERSION",
    "ClearanceMap",
    "Footprint",
    "OmplCarPlanner",
    "PlannerOutput",
    "Pose",
    "clearance_cache_dir",
    "footprint_for",
    "steady_hitch_angle_rad",
]

Pose = tuple[float, float, float]  # x_m, y_m, yaw_rad in the site's local frame
FloatArray = NDArray[np.float64]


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
    content_key: str = field(default="", compare=False)
    """The content address :meth:`cached` found or kept the field under ("" when the field was
    built without the cache): it names everything the field was computed from."""

    @staticmethod
    def cached(
        site: Site, max_cells: int = 4_000_000, cache_dir: Path | None = None
    ) -> ClearanceMap:
        """:meth:`build`, kept on disk under ``cache_dir`` (default
        :func:`clearance_cache_dir`; None there: no cache) by content address
        (:func:`_clearance_key`): the same site and settings load the same arrays. A file that
        cannot be read is built again; one that cannot be written is only not kept."""
        root = clearance_cache_dir() if cache_dir is None else cache_dir
        if root is None:
            return ClearanceMap.build(site, max_cells)
        key = _clearance_key(site, max_cells)
        path = root / "clearance" / f"{key}.npz"
        try:
            with np.load(path, allow_pickle=False) as f:
                head = f["head"]
                cm = ClearanceMap(
                    float(head[0]),
                    float(head[1]),
                    float(head[2]),
                    np.asarray(f["clear_m"], float),
                    np.asarray(f["hazard_s_per_m"], float),
                    key,
                )
            os.utime(path)  # recently used
            return cm
        except (OSError, KeyError, ValueError, IndexError, EOFError, zipfile.BadZipFile):
            pass  # not there yet, or unreadable: build it
        built = ClearanceMap.build(site, max_cells)
        cm = ClearanceMap(
            built.x0_m, built.y0_m, built.cell_m, built.clear_m, built.hazard_s_per_m, key
        )
        try:
            write_npz_atomic(
                path,
                head=np.array([cm.x0_m, cm.y0_m, cm.cell_m]),
                clear_m=cm.clear_m,
                hazard_s_per_m=cm.hazard_s_per_m,
            )
            _evict(path.parent, CLEARANCE_CACHE_KEEP)
        except OSError:
            pass  # a read-only or full cache: planning goes on without it
        return cm

    @staticmethod
    def build(site: Site, max_cells: int = 4_000_000) -> ClearanceMap:
        """Rasterise the site (rasterio) and compute the distance field (scipy EDT)."""
        from rasterio.features import rasterize
        from rasterio.transform import from_origin
        from scipy.ndimage import distance_transform_edt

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


CLEARANCE_CACHE_VERSION = "clearance-1"
"""Part of every cache key of :meth:`ClearanceMap.cached`: raise it whenever
:meth:`ClearanceMap.build` would compute another field from the same site."""


CLEARANCE_CACHE_KEEP = 16
"""Distance fields kept in the cache; writing one more removes the least recently used
(assumed: a user plans on a handful of sites; a field is ~16 bytes a cell, 32 MB for the
bundled 400 m × 300 m site at 0.25 m)."""


def _clearance_key(site: Site, max_cells: int) -> str:
    """Content address of the field of ``site``: the geometry it is rasterised from (WKB), the
    hazard costs, the cell budget, the code's version and the versions of the libraries that
    compute it (rasterio, scipy, numpy), and the source of this module."""
    from importlib import metadata  # (not importing rasterio itself: 0.08 s)

    h = hashlib.sha256()
    versions = (metadata.version("rasterio"), metadata.version("scipy"), np.__version__)
    for part in (CLEARANCE_CACHE_VERSION, *versions):
        h.update(part.encode() + b"\0")
    # the code that computes the field, as it is (this module's source: hashing the bytes
    # costs 0.1 ms, inspect.getsource of the class 80 ms): an edit of it is never served a
    # stale field, whether or not CLEARANCE_CACHE_VERSION was raised
    h.update(Path(__file__).read_bytes() + b"\0")
    h.update(repr(int(max_cells)).encode() + b"\0")
    h.update(site.boundary.wkb)
    for z in site.obstacles:
        h.update(b"O" + z.polygon.wkb)
    for z in site.hazards:
        h.update(b"H" + repr(float(z.cost_per_m)).encode() + z.polygon.wkb)
    return h.hexdigest()


class _SE2State(Protocol):
    """What we read of an OMPL ``SE2StateSpace`` state (its Python binding is untyped)."""

    def getX(self) -> float: ...
    def getY(self) -> float: ...
    def getYaw(self) -> float: ...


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


DIRECT_TOLERANCE = 0.01
"""The direct curve is taken without a search when its cost is within this share of the lower
bound (Reeds–Shepp/Dubins length at top speed) of every path's cost: then no path can beat it by
more than 1 %."""

CHUNK_ITERATIONS = 25
"""RRT* runs in chunks of this many iterations; after each the best path is priced exactly."""


class OmplCarPlanner:
    """Plans one vehicle motion between two poses on a site.

    Args:
        site: the map (local frame).
        terrain: elevation; slopes checked against the vehicle's limits, grades in the cost.
        vehicle: the model file.
        limits: speeds for the cost model (see :func:`planner.routing.speed.speed_limits`).
        towing: Dubins (forward only) with the trailer's footprint, else Reeds–Shepp.
        clearance: the distance field of ``site``.
        margin_m: required clearance of the footprint from obstacles and the boundary, m.
        station_xy_m: the operator's station, or None for no comms limit.
        comms_range_m: radio range or tether length from the station, m.
        check_step_m: spacing of the states checked along a motion, m.

    The objective (:meth:`path_cost`, :func:`planner.routing.kernels.chain_cost`) is what RRT*
    minimises edge by edge; an edge's cost leaves out only the curvature step or cusp where it
    joins the next edge (≥ 0), so the sum over a tree path is a lower bound of the path's exact
    cost, equal to it where the joints are smooth. The exact cost of each improved RRT* path is
    computed after every chunk of iterations, and the best one (after shortcutting/smoothing,
    which only accept exact improvements) is kept: with the same seed a longer run sees every
    path a shorter one saw, so more time never gives a worse result.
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
        self._valid_cache: dict[tuple[float, ...], bool] = {}
        self._has_hazard = bool(clearance.hazard_s_per_m.any())
        self._flat = not (np.any(terrain.dzdx) or np.any(terrain.dzdy))
        self._cp = self._pack_cost(self._has_hazard)
        self._cp_time = self._pack_cost(False)
        self._pack_validity()
        self._root: Pose | None = None  # the start of the current query (OMPL's wrapped yaw)
        self.state_valid = self._make_checker()

    # ---------------------------------------------------------------- packing

    def _pack_cost(self, hazard: bool) -> FloatArray:
        lim, cm, ter = self.limits, self.clearance, self.terrain
        cp = np.zeros(K.C_SIZE)
        cp[K.C_VMAX] = lim.v_max_m_per_s
        cp[K.C_VREV] = lim.v_reverse_m_per_s
        cp[K.C_ALAT] = lim.a_lat_m_per_s2
        cp[K.C_STAB] = lim.stability
        cp[K.C_POWER] = lim.wheel_power_W
        cp[K.C_MG] = lim.mass_kg * G
        cp[K.C_CRR] = lim.rolling_resistance
        cp[K.C_KRATE] = lim.kappa_rate_per_m_s
        cp[K.C_SHIFT] = lim.shift_s
        cp[K.C_BRAKE] = lim.brake_s
        cp[K.C_ALLOW] = lim.tracking_allowance_m
        cp[K.C_ATHR] = lim.a_throttle_m_per_s2
        cp[K.C_ADEC] = lim.a_decel_m_per_s2
        cp[K.C_RADIUS] = self.radius_m
        cp[K.C_HAZARD] = 1.0 if hazard else 0.0
        cp[K.C_TERRAIN] = 0.0 if self._flat else 1.0
        cp[K.C_PIECE] = 2.0  # m: hazard zones and DEM slopes vary over metres
        cp[K.C_HX0], cp[K.C_HY0], cp[K.C_HINV] = cm.x0_m, cm.y0_m, 1.0 / cm.cell_m
        cp[K.C_TX0], cp[K.C_TY0], cp[K.C_TINV] = ter.x0_m, ter.y0_m, 1.0 / ter.cell_m
        return cp

    def _pack_validity(self) -> None:
        fp, cm, ter = self.footprint, self.clearance, self.terrain
        # a footprint point moves at most step/2·(1 + reach/R) between two checked states
        reach = max(
            fp.front_m, fp.rear_m + (fp.hitch_m + fp.trailer_circle_d_m[-1] if fp.towing else 0.0)
        )
        between = 0.5 * self.check_step_m * (1.0 + reach / self.radius_m)
        need_v = fp.circle_r_m + self.margin_m + self.limits.tracking_allowance_m + between
        need_t = fp.trailer_circle_r_m + self.margin_m + self.limits.tracking_allowance_m + between
        circ = np.asarray(fp.circle_x_m, float)
        vp = np.zeros(K.V_SIZE)
        vp[K.V_X0], vp[K.V_Y0], vp[K.V_INV] = cm.x0_m, cm.y0_m, 1.0 / cm.cell_m
        vp[K.V_NEED_V] = need_v
        vp[K.V_MID] = 0.5 * (circ[0] + circ[-1])
        vp[K.V_NEED_ALL] = need_v + 0.5 * (circ[-1] - circ[0])
        vp[K.V_NEED_T] = need_t
        vp[K.V_HITCH] = fp.hitch_m
        vp[K.V_TX0], vp[K.V_TY0], vp[K.V_TINV] = ter.x0_m, ter.y0_m, 1.0 / ter.cell_m
        vp[K.V_TAN_G], vp[K.V_TAN_S] = math.tan(self.max_grade), math.tan(self.max_side)
        vp[K.V_FLAT] = 1.0 if self._flat else 0.0
        if self.station is not None:
            vp[K.V_HAS_ST] = 1.0
            vp[K.V_SX], vp[K.V_SY] = self.station
            vp[K.V_R2] = self.comms_range_m**2
        vp[K.V_STEP] = self.check_step_m
        vp[K.V_RADIUS] = self.radius_m
        vp[K.V_TOWING] = 1.0 if fp.towing else 0.0
        # trailer: driving forward from aligned, its hitch angle stays within ±hitch_max
        # (steady_hitch_angle_rad), so it is checked at 5 angles across that range; each circle
        # is inflated by the farthest a centre between two sampled angles can be from one
        self._hitch = (
            np.linspace(-fp.hitch_max_rad, fp.hitch_max_rad, 5) if fp.towing else (np.zeros(0))
        )
        d_ang = 0.5 * fp.hitch_max_rad
        self._tdist = np.asarray(fp.trailer_circle_d_m, float)
        self._tneed = need_t + 2.0 * self._tdist * math.sin(0.25 * d_ang)
        self._circ = circ
        self._vp = vp

    def _make_checker(self) -> Callable[[float, float, float], bool]:
        # The arrays every validity kernel takes after its poses, in its order.
        self._valid_args = (
            self._vp,
            self.clearance.clear_m,
            self.terrain.dzdx,
            self.terrain.dzdy,
            self._circ,
            self._tdist,
            self._tneed,
            self._hitch,
        )
        args, sv = self._valid_args, K.state_valid

        def valid(x: float, y: float, yaw: float) -> bool:
            return bool(sv(x, y, yaw, *args))

        return valid

    # ---------------------------------------------------------------- validity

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
            what = "the vehicle's or the trailer's footprint" if self.towing else "the footprint"
            return (
                f"footprint: {what} is closer than the margin {self.margin_m:.2f} m (+ tracking "
                f"allowance {self.limits.tracking_allowance_m:.2f} m) to an obstacle or the "
                "boundary"
            )
        return ""

    def curve(self, a: Pose, b: Pose) -> CurvePath:
        """The Reeds–Shepp (or Dubins when towing) motion from ``a`` to ``b``."""
        kinds = np.empty(5, np.int64)
        lens = np.empty(5)
        n = K.shortest_word(*a, *b, self.radius_m, self.towing, kinds, lens)
        segs = tuple((_LETTER[int(kinds[q])], float(lens[q])) for q in range(n))
        return CurvePath(start=a, radius_m=self.radius_m, segments=segs)

    def motion_valid(self, a: Pose, b: Pose) -> bool:
        """Check every state ≤ ``check_step_m`` apart on the motion a → b (memoised)."""
        key = (*a, *b)
        hit = self._valid_cache.get(key)
        if hit is not None:
            return hit
        ok = bool(K.motion_valid(*a, *b, *self._valid_args))
        if len(self._valid_cache) > 200_000:
            self._valid_cache.clear()
        self._valid_cache[key] = ok
        return ok

    def path_valid(self, path: CurvePath) -> bool:
        """Check every state ≤ ``check_step_m`` apart along ``path``."""
        kinds, lens = _arrays(path.segments)
        return bool(K.chain_valid(*path.start, kinds, lens, len(lens), *self._valid_args))

    # ---------------------------------------------------------------- cost

    def segments_cost(
        self, segments: tuple[Segment, ...], start: Pose, hazard: bool = True
    ) -> float:
        """Objective of a segment chain from ``start`` (already moving: the first curvature is
        not charged): time + hazard + shifts + steering, s."""
        kinds, lens = _arrays(segments)
        cp = self._cp if hazard else self._cp_time
        ter = self.terrain
        return float(
            K.chain_cost(
                *start,
                kinds,
                lens,
                len(lens),
                cp,
                self.clearance.hazard_s_per_m,
                ter.dzdx,
                ter.dzdy,
                False,
            )
        )

    def path_cost(self, waypoints: list[Pose] | tuple[Pose, ...]) -> float:
        """The exact objective of a leg through ``waypoints`` from rest, s (see kernels)."""
        ter = self.terrain
        return float(
            K.waypoints_cost(
                np.asarray(waypoints, float),
                self.towing,
                self._cp,
                self.clearance.hazard_s_per_m,
                ter.dzdx,
                ter.dzdy,
            )
        )

    def _hazard_at(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        cm = self.clearance
        ny, nx = cm.hazard_s_per_m.shape
        j = np.clip(np.rint((x - cm.x0_m) / cm.cell_m).astype(np.intp), 0, nx - 1)
        i = np.clip(np.rint((y - cm.y0_m) / cm.cell_m).astype(np.intp), 0, ny - 1)
        return cm.hazard_s_per_m[i, j]

    def motion_cost(self, a: Pose, b: Pose) -> float:
        """RRT*'s edge cost a → b, s (memoised): the exact objective of the single motion, from
        rest when ``a`` is the query's start (setting the first curvature then costs time)."""
        key = (*a, *b)
        hit = self._cost_cache.get(key)
        if hit is not None:
            return hit
        ter = self.terrain
        c = float(
            K.motion_cost(
                *a,
                *b,
                self.towing,
                a == self._root,
                self._cp,
                self.clearance.hazard_s_per_m,
                ter.dzdx,
                ter.dzdy,
            )
        )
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
        """Plan from ``start`` to ``goal``; None if no valid path is found within the limits.

        The direct curve start → goal is always a candidate. It is returned without a search
        (``stopped_by = "direct"``) only when it is valid and its cost is within
        :data:`DIRECT_TOLERANCE` of the lower bound of every path's cost (its length at top
        speed); otherwise RRT* (seeded) runs to ``max_iterations`` (deterministic) or, as a
        safety net, to ``time_budget_s``, in chunks of :data:`CHUNK_ITERATIONS`; every improved
        path is priced exactly, shortcut and smoothed, and the cheapest candidate wins.
        """
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou

        t0 = time.perf_counter()
        if not (self.state_valid(*start) and self.state_valid(*goal)):
            return None  # plan_route names the violated constraint (why_invalid)
        direct_ok = self.motion_valid(start, goal)
        best: list[Pose] | None = None
        best_cost = math.inf
        first_s = math.nan
        if direct_ok:
            best, best_cost, first_s = [start, goal], self.path_cost([start, goal]), 0.0
            bound = self.curve(start, goal).length_m / self.limits.v_max_m_per_s
            if best_cost <= bound * (1.0 + DIRECT_TOLERANCE) + 1e-9:
                return self._output(best, best_cost, best_cost, first_s, 0, "direct", t0)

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
        mvalid = self.motion_valid
        root_xy = (start[0], start[1])
        goal_xy = (goal[0], goal[1])
        cp, hz, dzdx, dzdy = (
            self._cp,
            self.clearance.hazard_s_per_m,
            self.terrain.dzdx,
            (self.terrain.dzdy),
        )
        towing = self.towing
        edge_cost = K.edge_cost
        cost_cls = ob.Cost

        class _Motions(ob.MotionValidator):  # the whole motion in one compiled call
            def checkMotion(self, s1: _SE2State, s2: _SE2State, *last: object) -> bool:
                return mvalid(
                    (s1.getX(), s1.getY(), s1.getYaw()), (s2.getX(), s2.getY(), s2.getYaw())
                )

        class _Objective(ob.OptimizationObjective):
            # called often: straight into the compiled kernel, no memo (RRT* rarely asks for
            # the same motion twice); from rest on the edges out of the start
            def motionCost(self, s1: _SE2State, s2: _SE2State) -> object:
                x1, y1, x2, y2 = s1.getX(), s1.getY(), s2.getX(), s2.getY()
                return cost_cls(
                    edge_cost(
                        x1,
                        y1,
                        s1.getYaw(),
                        x2,
                        y2,
                        s2.getYaw(),
                        towing,
                        x1 == root_xy[0] and y1 == root_xy[1],
                        x2 == goal_xy[0] and y2 == goal_xy[1],
                        cp,
                        hz,
                        dzdx,
                        dzdy,
                    )
                )

            def stateCost(self, s: _SE2State) -> object:
                return cost_cls(0.0)

        si.setMotionValidator(_Motions(si))
        si.setup()
        # OMPL's SO(2) bounds are [−π, π): hand it wrapped yaws (π itself is "out of bounds",
        # which made RRT* refuse the start and run 0 iterations); the exact poses stay ours
        s_ompl, g_ompl = _wrapped(start), _wrapped(goal)
        self._root = s_ompl
        pdef = ob.ProblemDefinition(si)
        sa, sb = si.allocState(), si.allocState()
        for st, p in ((sa, s_ompl), (sb, g_ompl)):
            st.setX(p[0])
            st.setY(p[1])
            st.setYaw(p[2])
        pdef.setStartAndGoalStates(sa, sb, 1e-6)
        pdef.setOptimizationObjective(_Objective(si))
        planner = og.RRTstar(si)
        planner.setRange(range_m if range_m is not None else max(20.0, 4.0 * self.radius_m))
        planner.setGoalBias(0.05)
        planner.setKNearest(False)  # r-disc neighbours, within the range: short motions to price
        planner.setProblemDefinition(pdef)
        planner.setup()
        deadline = t0 + time_budget_s
        stop = "iterations"
        raw_best = math.inf
        last_tree_cost = math.inf
        try:
            while True:
                target = min(max_iterations, planner.numIterations() + CHUNK_ITERATIONS)
                ptc = ob.PlannerTerminationCondition(
                    lambda t=target, pl=planner: pl.numIterations() >= t
                )
                status = planner.solve(ptc)
                if planner.numIterations() == 0:
                    raise RuntimeError(
                        f"OMPL refused the query ({status}): start {start}, goal {goal}"
                    )
                tree_cost = planner.bestCost().value()
                if pdef.hasExactSolution() and tree_cost < last_tree_cost - 1e-9:
                    last_tree_cost = tree_cost
                    if math.isnan(first_s):
                        first_s = time.perf_counter() - t0
                    states = pdef.getSolutionPath().getStates()
                    wps = [(s.getX(), s.getY(), s.getYaw()) for s in states]
                    wps[0], wps[-1] = start, goal  # exact asked poses
                    c_raw = self.path_cost(wps)
                    if c_raw < raw_best - 1e-9:
                        raw_best = c_raw
                        improved = self.simplify(wps)
                        c = self.path_cost(improved)
                        if c < best_cost - 1e-9:
                            best, best_cost = improved, c
                if planner.numIterations() >= max_iterations:
                    stop = "iterations"
                    break
                if time.perf_counter() >= deadline:
                    stop = "time_budget"
                    break
            iterations = int(planner.numIterations())
        finally:
            # release OMPL's objects now, in order, so that none outlives the query (nanobind
            # reports objects still alive at interpreter exit as "leaked instances")
            self._root = None
            planner.clear()
            pdef.clearSolutionPaths()
            del planner, pdef, si, space, bounds
        if best is None:
            return None
        if math.isinf(raw_best):
            raw_best = best_cost
        return self._output(best, best_cost, raw_best, first_s, iterations, stop, t0)

    def _output(
        self,
        wps: list[Pose],
        cost: float,
        raw_cost: float,
        first_s: float,
        iterations: int,
        stop: str,
        t0: float,
    ) -> PlannerOutput:
        paths = tuple(self.curve(a, b) for a, b in itertools.pairwise(wps))
        return PlannerOutput(
            waypoints=tuple(wps),
            paths=paths,
            cost=cost,
            raw_cost=raw_cost,
            first_solution_s=first_s,
            iterations=iterations,
            stopped_by=stop,
            compute_time_s=time.perf_counter() - t0,
        )

    def simplify(self, wps: list[Pose], rounds: int = 2) -> list[Pose]:
        """Deterministic shortcutting, then heading/position smoothing of interior waypoints;
        a change is kept only if it lowers the exact cost of the whole leg and stays valid."""
        out = self._shortcut(list(wps))
        for _ in range(rounds):
            changed = False
            for k in range(1, len(out) - 1):
                a, p, b = out[k - 1], out[k], out[k + 1]
                best_p, best_c = p, self.path_cost(out)
                for dx, dy, dth in _NUDGES:
                    q = (p[0] + dx, p[1] + dy, p[2] + dth)
                    c = self.path_cost([*out[:k], q, *out[k + 1 :]])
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
        cur = list(wps)
        i = 0
        while i < len(cur) - 2:
            base = self.path_cost(cur)
            for j in range(len(cur) - 1, i + 1, -1):
                trial = cur[: i + 1] + cur[j:]
                if self.path_cost(trial) <= base + 1e-9 and self.motion_valid(cur[i], cur[j]):
                    cur = trial
                    break
            i += 1
        return cur


_LETTER = {1: "L", -1: "R", 0: "S"}
_CODE = {"L": 1, "R": -1, "S": 0}


def _arrays(segments: tuple[Segment, ...]) -> tuple[NDArray[np.int64], FloatArray]:
    kinds = np.asarray([_CODE[k] for k, _ in segments], np.int64)
    lens = np.asarray([v for _, v in segments], float)
    return kinds, lens


def _wrapped(p: Pose) -> Pose:
    yaw = math.remainder(p[2], 2.0 * math.pi)
    return (p[0], p[1], -math.pi if yaw >= math.pi else yaw)


_NUDGES = tuple(
    (dx, dy, dth)
    for dth in (0.0, -0.15, 0.15, -0.05, 0.05)
    for dx, dy in ((0.0, 0.0), (-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0))
    if (dx, dy, dth) != (0.0, 0.0, 0.0)
)
