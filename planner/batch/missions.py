"""Building a case's mission: the base mission file with the case's overrides, generated sites
and planar terrain, then validated and planned by :mod:`planner.mission`.

- ``mission.<path>`` overrides set any field of the mission file (defaults included), list
  items by ``id`` (points), ``name`` or index, ``*`` for every item; a soil preset
  (``dry_normal``) becomes explicit loads when a path goes into it
  (``points.*.soil.torque_Nm``). A ``{value, unit}`` value is converted to the unit the field's
  name ends in (``_Nm``, ``_N``, ``_m``, ``_s``, ``_deg``, ``_kg``, ``_m_per_rev``).
- ``models.<key>`` overrides go to the mission's ``machines.arm_overrides`` (key ``arm`` or the
  arm's model name, e.g. ``auger_arm``) or ``machines.vehicle_overrides`` (``vehicle`` or e.g.
  ``guide_vehicle``).
- ``site.*`` (a study's ``generate:``): a random site map, base and points from a seed.
- ``terrain.slope_deg`` / ``terrain.aspect_deg``: the site's terrain replaced by a plane rising
  at that slope towards that heading (degrees clockwise from north).
"""

from __future__ import annotations

import json
import math
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TypedDict

import numpy as np
import yaml
from pydantic import ValidationError

from planner.batch.study import Case, SiteGenerator
from planner.errors import InputError
from planner.machines.units import to_si
from planner.machines.validation import format_validation_error
from planner.mission import Mission, MissionError, MissionPlan, load_mission, plan_mission
from planner.mission.loading import read_mission_tree, validate_mission
from planner.mission.overrides import RawTree, apply_mission_overrides
from planner.mission.schema import SiteSpec, TerrainFile
from planner.routing.site import LocalFrame

__all__ = [
    "TERRAIN_FIELDS",
    "MissionOverrideError",
    "case_mission_dict",
    "check_mission_override",
    "generate_site",
    "load_case_mission",
    "model_slot",
    "plan_case_mission",
    "write_plane_terrain",
]

TERRAIN_FIELDS = {"slope_deg": 0.0, "aspect_deg": 0.0}
"""``terrain.*`` case parameters and their defaults (level ground)."""

MissionOverrideError = MissionError
"""A ``mission.*`` override that does not fit the mission file (the mission stage's error)."""


def model_slot(mission: Mission, key: str, mission_dir: Path) -> tuple[str, str]:
    """Which machine of the mission ``models.<key>`` means: ("arm" | "vehicle", its source).

    Raises:
        InputError: the key names neither the mission's arm nor its vehicle.
    """
    arm = mission.machines.arm or (
        "auger_arm" if mission.mode == "onboard_auger" else "trailer_arm"
    )
    vehicle = mission.machines.vehicle
    for slot, source in (("arm", arm), ("vehicle", vehicle)):
        if key in (slot, source, Path(source).stem):
            path = mission_dir / source
            return slot, str(path) if path.is_file() else source
    raise InputError(
        f"models.{key}: the mission uses arm {Path(arm).stem!r} and vehicle {Path(vehicle).stem!r}",
        "write models.arm.<path> / models.vehicle.<path>, or models.<that name>.<path>",
    )


def check_mission_override(mission_path: Path, path: str, value: object) -> None:
    """Check that ``mission.<path> = value`` applies to the base mission and validates.

    Raises:
        PlannerError: unknown path, a value the mission schema refuses (naming the field).
    """
    load_case_mission(mission_path, {path: value}, {})


# --------------------------------------------------------------------------- generated sites


class GeneratedSite(TypedDict):
    """A generated site: its GeoJSON map, the base pose and the points (lon/lat, deg)."""

    geojson: dict[str, object]
    base: dict[str, float]
    points: list[dict[str, str | float]]


def _polygon_ll(frame: LocalFrame, xy: list[tuple[float, float]]) -> list[list[float]]:
    xs = np.array([p[0] for p in xy] + [xy[0][0]])
    ys = np.array([p[1] for p in xy] + [xy[0][1]])
    lon, lat = frame.to_lonlat(xs, ys)
    return [[round(float(a), 8), round(float(b), 8)] for a, b in zip(lon, lat, strict=True)]


def generate_site(fields: Mapping[str, object]) -> GeneratedSite:
    """A random site from the generator fields (see :class:`~planner.batch.study.SiteGenerator`).

    The boundary is a rectangle ``width_m`` × ``depth_m`` with corners jittered by up to 5 %,
    the base a 12 m × 10 m staging area in its south-west corner, obstacles rotated rectangles,
    and the points uniform over the open ground at least ``clearance_m`` from obstacles, 8 m
    from the boundary, 10 m from the base and 5 m from each other. Deterministic in ``seed``.

    Returns:
        ``{"geojson": FeatureCollection, "base": {lon_deg, lat_deg, heading_deg},
        "points": [{id, lon_deg, lat_deg}]}``.

    Raises:
        InputError: a generator field out of range, or the points do not fit on the open ground.
    """
    try:
        gen = SiteGenerator.model_validate(dict(fields))
    except ValidationError as exc:
        raise InputError(f"site generator: {format_validation_error(exc)}") from exc

    from shapely.geometry import Point, Polygon, box
    from shapely.ops import unary_union

    rng = np.random.default_rng(gen.seed)
    w, d = gen.width_m, gen.depth_m
    frame = LocalFrame(lon0_deg=gen.lon_deg, lat0_deg=gen.lat_deg)
    jit = rng.uniform(-0.05, 0.05, size=(4, 2)) * [w, d]
    corners = [(-w / 2, -d / 2), (w / 2, -d / 2), (w / 2, d / 2), (-w / 2, d / 2)]
    boundary_xy = [
        (x + float(j[0]), y + float(j[1])) for (x, y), j in zip(corners, jit, strict=True)
    ]
    boundary = Polygon(boundary_xy)
    bx0, by0 = -w / 2 + 0.05 * w + 2.0, -d / 2 + 0.05 * d + 2.0
    base = box(bx0, by0, bx0 + 12.0, by0 + 10.0)
    obstacles: list[Polygon] = []
    size = gen.obstacle_size_m
    for _ in range(gen.n_obstacles * 20):
        if len(obstacles) >= gen.n_obstacles:
            break
        cx, cy = rng.uniform(-w / 2, w / 2), rng.uniform(-d / 2, d / 2)
        lx, ly = rng.uniform(0.5, 1.5, size=2) * size
        rot = rng.uniform(0.0, math.pi)
        c, s = math.cos(rot), math.sin(rot)
        pts = [
            (cx + c * dx - s * dy, cy + s * dx + c * dy)
            for dx, dy in (
                (-lx / 2, -ly / 2),
                (lx / 2, -ly / 2),
                (lx / 2, ly / 2),
                (-lx / 2, ly / 2),
            )
        ]
        poly = Polygon(pts)
        if boundary.buffer(-6.0).contains(poly) and poly.distance(base) > 8.0:
            obstacles.append(poly)
    blocked = unary_union([o.buffer(gen.clearance_m) for o in obstacles] + [base.buffer(10.0)])
    free = boundary.buffer(-8.0).difference(blocked)
    points: list[tuple[float, float]] = []
    minx, miny, maxx, maxy = free.bounds if not free.is_empty else (0.0, 0.0, 0.0, 0.0)
    for _ in range(gen.n_points * 200):
        if len(points) >= gen.n_points or free.is_empty:
            break
        x, y = float(rng.uniform(minx, maxx)), float(rng.uniform(miny, maxy))
        if free.contains(Point(x, y)) and all(math.hypot(x - a, y - b) >= 5.0 for a, b in points):
            points.append((x, y))
    if len(points) < gen.n_points:
        raise InputError(
            f"site generator (seed {gen.seed}): only {len(points)} of {gen.n_points} points "
            "fit on the open ground",
            "enlarge width_m/depth_m, or lower n_points, n_obstacles or clearance_m",
        )
    features = [
        {
            "type": "Feature",
            "properties": {"kind": "boundary", "name": "generated site"},
            "geometry": {"type": "Polygon", "coordinates": [_polygon_ll(frame, boundary_xy)]},
        },
        {
            "type": "Feature",
            "properties": {"kind": "base", "name": "staging base"},
            "geometry": {
                "type": "Polygon",
                "coordinates": [_polygon_ll(frame, list(base.exterior.coords)[:-1])],
            },
        },
    ]
    for k, o in enumerate(obstacles):
        features.append(
            {
                "type": "Feature",
                "properties": {"kind": "obstacle", "name": f"obstacle {k + 1}"},
                "geometry": {
                    "type": "Polygon",
                    "coordinates": [_polygon_ll(frame, list(o.exterior.coords)[:-1])],
                },
            }
        )
    c = base.centroid
    blon, blat = frame.to_lonlat(float(c.x), float(c.y))
    plon, plat = frame.to_lonlat(np.array([p[0] for p in points]), np.array([p[1] for p in points]))
    return GeneratedSite(
        geojson={"type": "FeatureCollection", "name": "generated", "features": features},
        base={"lon_deg": float(blon), "lat_deg": float(blat), "heading_deg": 45.0},
        points=[
            {"id": f"P{k + 1:02d}", "lon_deg": float(a), "lat_deg": float(b)}
            for k, (a, b) in enumerate(zip(plon, plat, strict=True))
        ],
    )


def write_plane_terrain(
    site_map: Path, slope_deg: float, aspect_deg: float, out: Path, cell_m: float = 2.0
) -> Path:
    """Write an ESRI ASCII grid (with ``.prj``) of a plane over the site of ``site_map`` that
    rises at ``slope_deg`` towards the heading ``aspect_deg`` (clockwise from north).

    Returns:
        the ``.asc`` path.
    """
    from planner.routing.site import load_site

    site = load_site(site_map)
    minx, miny, maxx, maxy = site.boundary.bounds
    pad = 4.0 * cell_m
    nx = math.ceil((maxx - minx + 2 * pad) / cell_m) + 1
    ny = math.ceil((maxy - miny + 2 * pad) / cell_m) + 1
    x0, y0 = minx - pad, miny - pad
    xs = x0 + cell_m * (np.arange(nx) + 0.5)
    ys = y0 + cell_m * (np.arange(ny)[::-1] + 0.5)  # first row is the northern one
    gx, gy = np.meshgrid(xs, ys)
    az = math.radians(aspect_deg)
    z = math.tan(math.radians(slope_deg)) * (gx * math.sin(az) + gy * math.cos(az))
    header = (
        f"ncols {nx}\nnrows {ny}\nxllcorner {x0:.6f}\nyllcorner {y0:.6f}\n"
        f"cellsize {cell_m}\nNODATA_value -9999\n"
    )
    out.write_text(
        header + "\n".join(" ".join(f"{v:.4f}" for v in row) for row in z) + "\n",
        encoding="utf-8",
    )
    out.with_suffix(".prj").write_text(site.frame.crs.to_wkt(version="WKT1_ESRI"), encoding="utf-8")
    return out


# --------------------------------------------------------------------------- the case mission


def _resolved_terrain(site: SiteSpec, base_dir: Path) -> str | TerrainFile | None:
    """``site.terrain`` with its file absolute (a declared vertical unit kept)."""
    dem = site.terrain_file
    if dem is None:
        return None
    path = str((base_dir / dem).resolve())
    if isinstance(site.terrain, TerrainFile):
        return site.terrain.model_copy(update={"file": path})
    return path


def case_mission_dict(
    mission_path: Path,
    mission_overrides: Mapping[str, object],
    model_overrides: Mapping[str, Mapping[str, object]],
    work_dir: Path,
    site: Mapping[str, object] | None = None,
    terrain: Mapping[str, float] | None = None,
) -> RawTree:
    """The case's mission as a dict (paths absolute), files it needs written to ``work_dir``.

    Raises:
        InputError: a bad base mission, override, model key or generated site.
    """
    origin = str(mission_path)
    base_dir = mission_path.parent
    m = validate_mission(read_mission_tree(mission_path), origin)
    site_spec = SiteSpec(
        map=str((base_dir / m.site.map).resolve()),
        terrain=_resolved_terrain(m.site, base_dir),
    )
    machines = m.machines.model_copy(
        update={
            slot: str((base_dir / name).resolve())
            for slot, name in (("arm", m.machines.arm), ("vehicle", m.machines.vehicle))
            if name and (base_dir / name).is_file()
        }
    )
    generated: GeneratedSite | None = None
    if site is not None:
        generated = generate_site(site)
        map_path = work_dir / "site.geojson"
        map_path.write_text(json.dumps(generated["geojson"]), encoding="utf-8")
        site_spec = SiteSpec(map=str(map_path), terrain=None)
    if terrain is not None and any(terrain.get(k, 0.0) for k in TERRAIN_FIELDS):
        dem = write_plane_terrain(
            Path(site_spec.map),
            float(terrain.get("slope_deg", 0.0)),
            float(terrain.get("aspect_deg", 0.0)),
            work_dir / "terrain.asc",
        )
        site_spec = site_spec.model_copy(update={"terrain": str(dem)})
    for key, ov in model_overrides.items():
        slot, _ = model_slot(m, key, base_dir)
        if slot == "arm":
            update = {"arm_overrides": {**machines.arm_overrides, **ov}}
        else:
            update = {"vehicle_overrides": {**machines.vehicle_overrides, **ov}}
        machines = machines.model_copy(update=update)
    data: RawTree = m.model_copy(update={"site": site_spec, "machines": machines}).model_dump(
        mode="json"
    )
    if generated is not None and site is not None:
        template = m.points[0].model_dump(mode="json")
        data["base"] = generated["base"]
        data["points"] = [
            {**template, **p, "soil": site["soil"], "depth_m": site["depth_sample_m"]}
            for p in generated["points"]
        ]
    return apply_mission_overrides(data, mission_overrides, origin)


def load_case_mission(
    mission_path: Path,
    mission_overrides: Mapping[str, object],
    model_overrides: Mapping[str, Mapping[str, object]],
    site: Mapping[str, object] | None = None,
    terrain: Mapping[str, float] | None = None,
) -> Mission:
    """Validate the case's mission through the mission loader (see :func:`case_mission_dict`).

    Raises:
        InputError: as the mission loader raises them, or from the overrides.
    """
    with tempfile.TemporaryDirectory(prefix="planner-case-") as tmp:
        work = Path(tmp)
        data = case_mission_dict(
            mission_path, mission_overrides, model_overrides, work, site, terrain
        )
        path = work / "mission.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
        return load_mission(path)


def _terrain_of(case: Case) -> dict[str, float] | None:
    vals = {k[8:]: v for k, v in case.overrides.items() if k.startswith("terrain.")}
    if not vals:
        return None
    out = dict(TERRAIN_FIELDS)
    for k, v in vals.items():
        if isinstance(v, Mapping):
            out[k] = to_si(float(v["value"]), str(v["unit"]), "angle") * 180.0 / math.pi
        elif isinstance(v, int | float):
            out[k] = float(v)
        else:
            raise InputError(f"terrain.{k} = {v!r}: give a number (deg) or {{value, unit}}")
    return out


def plan_case_mission(case: Case) -> MissionPlan:
    """Plan the case's mission with :func:`planner.mission.plan_mission`."""
    if case.mission_path is None:
        raise InputError("the study has no base mission", "add mission: <file> to the study")
    model_ov = {k: case.model_overrides(k) for k in case.model_keys()}
    with tempfile.TemporaryDirectory(prefix="planner-case-") as tmp:
        work = Path(tmp)
        data = case_mission_dict(
            Path(case.mission_path),
            case.mission_overrides(),
            model_ov,
            work,
            case.site,
            _terrain_of(case),
        )
        path = work / "mission.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
        # One process per case: the study's pool (or Dask) already spreads cases over the
        # cores, and a mission's own arm-move workers on top would oversubscribe them.
        return plan_mission(load_mission(path), workers=1)
