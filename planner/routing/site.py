"""Site maps: GeoJSON (RFC 7946, WGS84 lon/lat) polygons projected once to a local metric frame.

Every feature is a Polygon (or MultiPolygon) with ``properties.kind``:

- ``boundary``: the site limit (exactly one); the vehicle's footprint stays inside it.
- ``obstacle``: keep out (footprint + margin).
- ``hazard``: allowed at a cost; ``properties.cost_per_m`` (s/m, ≥ 0) is the travel time a metre
  driven inside is worth; absent, :data:`DEFAULT_HAZARD_COST_S_PER_M` is used and the site says so.
- ``base``: the staging area in the protected area (at most one); the operator's radio and the
  tether are anchored at its centroid.

``properties.name`` is optional; errors name a feature by its name, or by its index if unnamed.
The local frame is a transverse Mercator projection centred on the boundary (pyproj), x east,
y north, metres; scale error < 1e-8 over a few km, so lengths and areas are true to that.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pyproj import CRS, Proj, Transformer
from shapely import make_valid
from shapely.geometry import MultiPolygon, Point, Polygon, shape
from shapely.ops import unary_union
from shapely.validation import explain_validity

from planner.errors import InputError

__all__ = [
    "DEFAULT_HAZARD_COST_S_PER_M",
    "KINDS",
    "LocalFrame",
    "Site",
    "SiteError",
    "Zone",
    "load_site",
    "site_from_geojson",
]

KINDS = ("boundary", "obstacle", "hazard", "base")
DEFAULT_HAZARD_COST_S_PER_M = 2.0
"""assumed: a metre in a hazard zone weighs like 2 s of driving (≈ 13 m at 15 mph)."""


class SiteError(InputError):
    """A site map that cannot be used.

    Attributes:
        file: the GeoJSON file (or "<geojson>").
        feature: the failing feature's name or ``#index`` ("" for the whole file).
    """

    def __init__(self, file: str, feature: str, message: str, hint: str = "") -> None:
        self.file = file
        self.feature = feature
        where = f"{file}: feature {feature}" if feature else file
        super().__init__(f"{where}: {message}", hint)


@dataclass(frozen=True)
class LocalFrame:
    """Transverse Mercator frame centred at (lon0_deg, lat0_deg): x east, y north, metres."""

    lon0_deg: float
    lat0_deg: float
    crs: CRS = field(init=False, repr=False, compare=False)
    _fwd: Transformer = field(init=False, repr=False, compare=False)
    _inv: Transformer = field(init=False, repr=False, compare=False)
    _proj: Proj = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        crs = CRS.from_proj4(
            f"+proj=tmerc +lat_0={self.lat0_deg!r} +lon_0={self.lon0_deg!r} +k=1 +x_0=0 +y_0=0 "
            "+datum=WGS84 +units=m +no_defs"
        )
        object.__setattr__(self, "crs", crs)
        object.__setattr__(self, "_fwd", Transformer.from_crs("EPSG:4326", crs, always_xy=True))
        object.__setattr__(self, "_inv", Transformer.from_crs(crs, "EPSG:4326", always_xy=True))
        object.__setattr__(self, "_proj", Proj(crs))

    def to_local(
        self, lon_deg: NDArray[np.float64] | float, lat_deg: NDArray[np.float64] | float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """lon/lat (deg, WGS84) → (x_m, y_m) arrays of the same shape."""
        x, y = self._fwd.transform(np.asarray(lon_deg, float), np.asarray(lat_deg, float))
        return np.asarray(x, float), np.asarray(y, float)

    def to_lonlat(
        self, x_m: NDArray[np.float64] | float, y_m: NDArray[np.float64] | float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(x_m, y_m) → lon/lat (deg) arrays of the same shape."""
        lon, lat = self._inv.transform(np.asarray(x_m, float), np.asarray(y_m, float))
        return np.asarray(lon, float), np.asarray(lat, float)

    def convergence_rad(self, lon_deg: float, lat_deg: float) -> float:
        """Meridian convergence at a point: grid north minus true north, rad (tiny near lon0)."""
        factors = self._proj.get_factors(lon_deg, lat_deg)
        return math.radians(float(factors.meridian_convergence))

    def yaw_from_heading(self, lon_deg: float, lat_deg: float, heading_deg: float) -> float:
        """Heading (deg clockwise from true north) → yaw (rad anticlockwise from local +x)."""
        grid_heading = math.radians(heading_deg) + self.convergence_rad(lon_deg, lat_deg)
        return math.remainder(0.5 * math.pi - grid_heading, 2.0 * math.pi)

    def headings_from_yaws(
        self,
        lon_deg: NDArray[np.float64],
        lat_deg: NDArray[np.float64],
        yaw_rad: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Vectorised :meth:`heading_from_yaw`: arrays (N,) → headings (N,), deg in [0, 360)."""
        factors = self._proj.get_factors(np.asarray(lon_deg, float), np.asarray(lat_deg, float))
        conv = np.radians(np.asarray(factors.meridian_convergence, float))
        return np.asarray(np.degrees(0.5 * np.pi - np.asarray(yaw_rad) - conv) % 360.0)

    def heading_from_yaw(self, lon_deg: float, lat_deg: float, yaw_rad: float) -> float:
        """Yaw (rad, local) → heading (deg clockwise from true north, in [0, 360))."""
        grid_heading = 0.5 * math.pi - yaw_rad
        return math.degrees(grid_heading - self.convergence_rad(lon_deg, lat_deg)) % 360.0


@dataclass(frozen=True)
class Zone:
    """One polygon feature in the local frame."""

    kind: str
    label: str
    polygon: Polygon | MultiPolygon
    cost_per_m: float = 0.0
    cost_assumed: bool = False


@dataclass(frozen=True)
class Site:
    """A site map in its local frame (all polygons in metres)."""

    name: str
    frame: LocalFrame
    boundary: Polygon
    obstacles: tuple[Zone, ...]
    hazards: tuple[Zone, ...]
    base: Zone | None

    @property
    def obstacle_union(self) -> Polygon | MultiPolygon:
        """Union of all obstacles (empty polygon if none)."""
        if not self.obstacles:
            return Polygon()
        return unary_union([z.polygon for z in self.obstacles])

    @property
    def station_xy_m(self) -> tuple[float, float] | None:
        """Operator station (radio and tether anchor): the base's centroid, m; None if no base."""
        if self.base is None:
            return None
        c = self.base.polygon.centroid
        return float(c.x), float(c.y)

    def where(self, x_m: float, y_m: float) -> str:
        """Which feature holds a point, for error messages ("open ground" if none)."""
        p = Point(x_m, y_m)
        if not self.boundary.covers(p):
            return "outside the site boundary"
        for z in self.obstacles:
            if z.polygon.covers(p):
                return f"inside obstacle {z.label}"
        for z in self.hazards:
            if z.polygon.covers(p):
                return f"inside hazard {z.label}"
        return "open ground"


def _label(index: int, props: dict[str, Any]) -> str:
    name = props.get("name")
    return f"'{name}' (#{index})" if isinstance(name, str) and name else f"#{index}"


def site_from_geojson(data: Any, file: str = "<geojson>", name: str = "site") -> Site:
    """Validate a GeoJSON FeatureCollection and project it to a local frame.

    Raises:
        SiteError: not a FeatureCollection, a feature that is not a (Multi)Polygon, an unknown
            ``kind``, an invalid polygon (self-intersecting, too few points), coordinates that
            are not lon/lat, a bad ``cost_per_m``, zero or several boundaries, several bases.
    """
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        raise SiteError(
            file,
            "",
            "not a GeoJSON FeatureCollection",
            'the top level needs "type": "FeatureCollection" and a "features" list',
        )
    feats = data.get("features")
    if not isinstance(feats, list) or not feats:
        raise SiteError(file, "", "no features", "add at least a 'boundary' polygon")
    parsed: list[tuple[str, str, Polygon | MultiPolygon, dict[str, Any]]] = []
    for i, feat in enumerate(feats):
        props = feat.get("properties") if isinstance(feat, dict) else None
        props = props if isinstance(props, dict) else {}
        label = _label(i, props)
        geom = feat.get("geometry") if isinstance(feat, dict) else None
        kind = props.get("kind")
        if kind not in KINDS:
            raise SiteError(
                file,
                label,
                f"unknown kind {kind!r}",
                f"properties.kind must be one of {', '.join(KINDS)}",
            )
        if not isinstance(geom, dict) or geom.get("type") not in ("Polygon", "MultiPolygon"):
            got = geom.get("type") if isinstance(geom, dict) else geom
            raise SiteError(
                file, label, f"geometry is {got!r}, a Polygon or MultiPolygon was expected"
            )
        try:
            poly = shape(geom)
        except (ValueError, TypeError, IndexError, AttributeError) as exc:
            raise SiteError(
                file,
                label,
                f"invalid polygon: {exc}",
                "each ring needs ≥ 4 [lon, lat] positions, first = last",
            ) from exc
        lon_min, lat_min, lon_max, lat_max = poly.bounds
        if not (-180 <= lon_min <= lon_max <= 180 and -90 <= lat_min <= lat_max <= 90):
            raise SiteError(
                file,
                label,
                f"coordinates {poly.bounds} are not lon/lat degrees",
                "RFC 7946 GeoJSON is WGS84 [lon, lat]; reproject the file",
            )
        if poly.is_empty or not poly.is_valid:
            why = explain_validity(poly) if not poly.is_empty else "empty"
            raise SiteError(
                file,
                label,
                f"invalid polygon: {why}",
                "fix the ring (no self-intersections, ≥ 3 distinct corners)",
            )
        parsed.append((kind, label, poly, props))
    boundaries = [p for p in parsed if p[0] == "boundary"]
    if len(boundaries) != 1:
        raise SiteError(file, "", f"{len(boundaries)} 'boundary' features, exactly one is needed")
    if sum(1 for p in parsed if p[0] == "base") > 1:
        raise SiteError(file, "", "several 'base' features; give at most one")
    c = boundaries[0][2].centroid
    frame = LocalFrame(lon0_deg=round(float(c.x), 6), lat0_deg=round(float(c.y), 6))

    def project(poly: Polygon | MultiPolygon) -> Polygon | MultiPolygon:
        polys = list(poly.geoms) if isinstance(poly, MultiPolygon) else [poly]
        out = []
        for p in polys:
            ext = np.asarray(p.exterior.coords)
            ex, ey = frame.to_local(ext[:, 0], ext[:, 1])
            holes = []
            for ring in p.interiors:
                r = np.asarray(ring.coords)
                hx, hy = frame.to_local(r[:, 0], r[:, 1])
                holes.append(np.column_stack([hx, hy]))
            out.append(Polygon(np.column_stack([ex, ey]), holes))
        g = out[0] if len(out) == 1 else MultiPolygon(out)
        return g if g.is_valid else make_valid(g)

    obstacles, hazards, base = [], [], None
    boundary_local: Polygon | MultiPolygon = Polygon()
    for kind, label, poly, props in parsed:
        local = project(poly)
        if kind == "boundary":
            if not isinstance(local, Polygon):
                raise SiteError(file, label, "the boundary must be a single Polygon")
            boundary_local = local
        elif kind == "obstacle":
            obstacles.append(Zone("obstacle", label, local))
        elif kind == "base":
            base = Zone("base", label, local)
        else:
            raw = props.get("cost_per_m")
            assumed = raw is None
            cost = DEFAULT_HAZARD_COST_S_PER_M if assumed else raw
            if (
                isinstance(cost, bool)
                or not isinstance(cost, int | float)
                or not (math.isfinite(cost) and cost >= 0)
            ):
                raise SiteError(
                    file,
                    label,
                    f"cost_per_m = {raw!r}",
                    "give a number ≥ 0 (s of travel time per metre inside)",
                )
            hazards.append(Zone("hazard", label, local, float(cost), assumed))
    assert isinstance(boundary_local, Polygon)  # set above: exactly one boundary exists
    return Site(name, frame, boundary_local, tuple(obstacles), tuple(hazards), base)


def _no_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    # json keeps the last of two equal keys silently; a map read half is not an answer
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise ValueError(f"key {k!r} given twice in one object; keep one")
        out[k] = v
    return out


def load_site(path: str | Path) -> Site:
    """Read a site map GeoJSON file (see the module docstring for its format).

    Raises:
        SiteError: missing or unreadable file, bad JSON (with line and column), bad features.
    """
    p = Path(path)
    if not p.is_file():
        raise SiteError(str(p), "", "no such file")
    from planner.yamlio import YamlFileError, read_text

    try:
        # strict text: UTF-8 with or without a BOM, no binary, no other encoding
        text = read_text(p)
        data = json.loads(text, object_pairs_hook=_no_duplicate_keys)
    except YamlFileError as exc:
        raise SiteError(str(p), "", exc.problem, exc.hint) from exc
    except json.JSONDecodeError as exc:
        raise SiteError(
            str(p), "", f"JSON syntax error at line {exc.lineno}, column {exc.colno}: {exc.msg}"
        ) from exc
    except (ValueError, RecursionError) as exc:  # a repeated key; absurd nesting
        raise SiteError(str(p), "", str(exc)) from exc
    return site_from_geojson(data, str(p), p.stem)
