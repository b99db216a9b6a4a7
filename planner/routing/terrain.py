"""Terrain elevation from a raster (GeoTIFF, or ESRI ASCII grid with its ``.prj``) via rasterio.

The raster is reprojected once (``rasterio.warp.reproject``, bilinear, nodata left out) onto a
regular grid in the site's local frame that covers the site boundary, after the band's scale and
offset and the conversion of its vertical unit to metres; grade and side slope then come from
the elevation gradient there.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from pyproj import CRS
from shapely import contains_xy

from planner.errors import InputError
from planner.routing.disk_cache import clearance_cache_dir, evict, write_npz_atomic
from planner.routing.site import Site

__all__ = [
    "VERTICAL_UNITS",
    "Terrain",
    "TerrainError",
    "flat_terrain",
    "load_terrain",
    "vertical_unit_name",
]

_log = logging.getLogger(__name__)


class TerrainError(InputError):
    """A DEM that cannot be used (unreadable, no CRS, does not cover the site).

    Attributes:
        file: the raster file.
    """

    def __init__(self, file: str, message: str, hint: str = "") -> None:
        self.file = file
        super().__init__(f"{file}: {message}", hint)


@dataclass(frozen=True)
class Terrain:
    """Elevation on a local grid.

    Attributes:
        x0_m, y0_m: local coordinates of cell (row 0, col 0)'s centre, m.
        cell_m: grid spacing, m.
        z_m: elevation, shape (ny, nx), row i at y0 + i·cell, col j at x0 + j·cell, m.
        dzdx, dzdy: elevation gradient, same shape, m/m.
        source: where it came from (file name and height unit, or "flat").
        vertical_unit: unit the file's heights were converted from to metres
            (:data:`VERTICAL_UNITS`).
    """

    x0_m: float
    y0_m: float
    cell_m: float
    z_m: NDArray[np.float64]
    dzdx: NDArray[np.float64]
    dzdy: NDArray[np.float64]
    source: str
    vertical_unit: str = "m"

    def _index(
        self, x_m: NDArray[np.float64], y_m: NDArray[np.float64]
    ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        ny, nx = self.z_m.shape
        j = np.clip(np.rint((x_m - self.x0_m) / self.cell_m).astype(np.intp), 0, nx - 1)
        i = np.clip(np.rint((y_m - self.y0_m) / self.cell_m).astype(np.intp), 0, ny - 1)
        return i, j

    def elevation_m(
        self, x_m: NDArray[np.float64], y_m: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Elevation at points (nearest cell), m; arrays of shape (N,)."""
        i, j = self._index(np.asarray(x_m, float), np.asarray(y_m, float))
        return self.z_m[i, j]

    def slopes_rad(
        self, x_m: NDArray[np.float64], y_m: NDArray[np.float64], yaw_rad: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Grade (uphill along the heading > 0) and side slope (left side up > 0), rad, shape (N,).

        Args:
            x_m, y_m: positions in the local frame, shape (N,).
            yaw_rad: vehicle heading (anticlockwise from +x), shape (N,).
        """
        i, j = self._index(np.asarray(x_m, float), np.asarray(y_m, float))
        gx, gy = self.dzdx[i, j], self.dzdy[i, j]
        c, s = np.cos(yaw_rad), np.sin(yaw_rad)
        return np.arctan(gx * c + gy * s), np.arctan(-gx * s + gy * c)

    def max_slope_rad(self) -> NDArray[np.float64]:
        """Steepest slope of each cell, rad, shape (ny, nx)."""
        return np.arctan(np.hypot(self.dzdx, self.dzdy))


def _grid_over(site: Site, cell_m: float) -> tuple[float, float, int, int]:
    minx, miny, maxx, maxy = site.boundary.bounds
    pad = 2.0 * cell_m
    x0, y0 = minx - pad, miny - pad
    nx = math.ceil((maxx - minx + 2 * pad) / cell_m) + 1
    ny = math.ceil((maxy - miny + 2 * pad) / cell_m) + 1
    return x0, y0, nx, ny


def flat_terrain(site: Site, cell_m: float = 2.0) -> Terrain:
    """Level ground over the whole site (used when no DEM is given)."""
    x0, y0, nx, ny = _grid_over(site, cell_m)
    z = np.zeros((ny, nx))
    return Terrain(x0, y0, cell_m, z, z.copy(), z.copy(), "flat (no DEM given)")


VERTICAL_UNITS: dict[str, float] = {
    "m": 1.0,
    "cm": 0.01,
    "mm": 0.001,
    "ft": 0.3048,
    "us_ft": 1200.0 / 3937.0,
}
"""Vertical units a DEM may use → metres per unit (ft: international foot, 0.3048 m exactly;
us_ft: US survey foot, 1200/3937 m, the unit of many US state-plane DEMs)."""

_UNIT_ALIASES = {
    "m": "m", "metre": "m", "meter": "m", "metres": "m", "meters": "m",
    "cm": "cm", "centimetre": "cm", "centimeter": "cm",
    "mm": "mm", "millimetre": "mm", "millimeter": "mm",
    "ft": "ft", "foot": "ft", "feet": "ft", "international foot": "ft", "international_foot": "ft",
    "us_ft": "us_ft", "us-ft": "us_ft", "ftus": "us_ft", "us survey foot": "us_ft",
    "us_survey_foot": "us_ft", "foot_us": "us_ft", "us foot": "us_ft",
}  # fmt: skip


def vertical_unit_name(unit: str) -> str | None:
    """The :data:`VERTICAL_UNITS` key for a unit name as files and users write it (``metre``,
    ``feet``, ``US survey foot``…); None if unknown."""
    key = unit.strip().lower()
    return _UNIT_ALIASES.get(key) or _UNIT_ALIASES.get(key.replace("-", "_").replace(" ", "_"))


def _file_vertical_unit(ds: object, crs: CRS) -> str | None:
    """The unit the raster declares for its heights: the band's unit type, else the vertical
    axis of a compound CRS; None if it declares none."""
    units = getattr(ds, "units", None) or ()
    if units and units[0]:
        return str(units[0])
    for sub in crs.sub_crs_list if crs.is_compound else []:
        if sub.is_vertical and sub.axis_info:
            return str(sub.axis_info[0].unit_name)
    return None


def load_terrain(
    path: str | Path, site: Site, cell_m: float = 1.0, vertical_unit: str | None = None
) -> Terrain:
    """Read a DEM and reproject it onto the site's local frame (``rasterio.warp.reproject``,
    bilinear), in metres.

    Heights are ``raw · scale + offset`` (the band's own scale and offset), then converted from
    the vertical unit to metres; nodata cells (and the band's mask) are left out of the
    interpolation.

    The result is kept in the cache folder (``$PLANNER_CACHE_DIR``, folder ``terrain/``) by
    content address (:func:`_terrain_key`: the DEM's bytes and its side files, the site, the
    grid, the unit, this module's source): the next plan on the same site loads it.

    Args:
        path: GeoTIFF, or ESRI ASCII grid (``.asc``) with a ``.prj`` beside it.
        site: the site the DEM must cover (its whole boundary).
        cell_m: spacing of the local grid, m.
        vertical_unit: unit of the heights, a :data:`VERTICAL_UNITS` name or alias (``ft``,
            ``us_ft``, ``m``…). None: the unit the file declares (band unit type, or the
            vertical axis of a compound CRS), else metres. A declared unit that contradicts
            the file's is used, with a warning on the ``planner`` log.

    Raises:
        TerrainError: unreadable raster, no coordinate reference system, an unknown vertical
            unit, or the raster (or its valid, non-nodata part) does not cover the site boundary
            — the message gives the uncovered share and its lon/lat extent.
    """
    p = Path(path)
    if not p.is_file():
        raise TerrainError(str(p), "no such file")
    if not (math.isfinite(cell_m) and cell_m > 0.0):
        raise TerrainError(str(p), f"cell_m {cell_m} must be a positive number of metres")
    declared = None
    if vertical_unit is not None:
        declared = vertical_unit_name(vertical_unit)
        if declared is None:
            raise TerrainError(
                str(p),
                f"vertical unit {vertical_unit!r} is unknown",
                f"use one of {', '.join(VERTICAL_UNITS)}",
            )
    x0, y0, nx, ny = _grid_over(site, cell_m)
    key = _terrain_key(p, site, cell_m, declared, (x0, y0, nx, ny))
    kept = _load_kept(key)  # read and reprojected by an earlier plan: ~0.15 s
    if kept is not None:
        return kept
    import rasterio  # heavy import: only when a DEM is read
    from rasterio.crs import CRS as RioCRS
    from rasterio.errors import RasterioError
    from rasterio.transform import Affine
    from rasterio.warp import Resampling, reproject

    try:
        with rasterio.open(p) as ds:
            if ds.crs is None:
                raise TerrainError(
                    str(p),
                    "the raster has no coordinate reference system",
                    "put a .prj beside an ESRI ASCII grid, or use a GeoTIFF with its CRS",
                )
            crs = CRS.from_wkt(ds.crs.to_wkt())
            band = ds.read(1, masked=True)
            scale = float(ds.scales[0]) if ds.scales and ds.scales[0] is not None else 1.0
            offset = float(ds.offsets[0]) if ds.offsets and ds.offsets[0] is not None else 0.0
            src_transform, src_crs = ds.transform, ds.crs
            file_unit_raw = _file_vertical_unit(ds, crs)
    except RasterioError as exc:
        raise TerrainError(str(p), f"cannot read the raster: {exc}") from exc
    file_unit = vertical_unit_name(file_unit_raw) if file_unit_raw else None
    if file_unit_raw and file_unit is None and declared is None:
        raise TerrainError(
            str(p),
            f"the raster's heights are in {file_unit_raw!r}, a unit this reader does not know",
            f"declare the vertical unit ({', '.join(VERTICAL_UNITS)}): terrain.vertical_unit "
            "or --terrain-vertical-unit",
        )
    warning = ""
    if declared is not None and file_unit is not None and declared != file_unit:
        warning = (
            f"{p.name}: the raster says its heights are in {file_unit_raw}; "
            f"using the declared {declared}"
        )
        _log.warning("%s", warning)
    unit = declared or file_unit or "m"
    to_m = VERTICAL_UNITS[unit]
    src = np.where(np.ma.getmaskarray(band), np.nan, band.filled(0).astype(np.float64))
    src = (src * scale + offset) * to_m
    # Destination: north-up in the site frame (row 0 at the top), flipped to Terrain's rows.
    y_top = y0 + (ny - 1) * cell_m
    dst_transform = Affine(cell_m, 0.0, x0 - 0.5 * cell_m, 0.0, -cell_m, y_top + 0.5 * cell_m)
    dst = np.full((ny, nx), np.nan)
    try:
        reproject(
            src,
            dst,
            src_transform=src_transform,
            src_crs=src_crs,
            src_nodata=np.nan,
            dst_transform=dst_transform,
            dst_crs=RioCRS.from_wkt(site.frame.crs.to_wkt()),
            dst_nodata=np.nan,
            resampling=Resampling.bilinear,
        )
    except RasterioError as exc:
        raise TerrainError(str(p), f"cannot reproject the raster to the site: {exc}") from exc
    z = np.flipud(dst)
    xs = x0 + cell_m * np.arange(nx)
    ys = y0 + cell_m * np.arange(ny)
    gx, gy = np.meshgrid(xs, ys)
    in_site = contains_xy(site.boundary.buffer(cell_m), gx, gy)
    missing = in_site & ~np.isfinite(z)
    if missing.any():
        share = missing.sum() / max(1, in_site.sum())
        mlon, mlat = site.frame.to_lonlat(gx[missing], gy[missing])
        raise TerrainError(
            str(p),
            f"does not cover the site: {100 * share:.1f} % of the boundary's area has no "
            f"elevation (lon {mlon.min():.5f}..{mlon.max():.5f}, lat {mlat.min():.5f}.."
            f"{mlat.max():.5f})",
            "use a DEM that covers the whole boundary (with valid, non-nodata cells)",
        )
    z = np.where(np.isfinite(z), z, np.nanmean(z))
    grads = np.gradient(z, cell_m)
    dzdy, dzdx = np.asarray(grads[0], float), np.asarray(grads[1], float)
    note = f"{p.name} (heights in {unit}" + ("" if declared or file_unit else ", assumed") + ")"
    terrain = Terrain(x0, y0, cell_m, z, dzdx, dzdy, note, unit)
    _keep(key, terrain, warning)
    return terrain


TERRAIN_CACHE_VERSION = "terrain-1"
"""Part of every key of a kept terrain: raise it when a DEM would be read differently from the
same files in a way the hashed source does not show."""

TERRAIN_CACHE_KEEP = 16
"""Terrains kept; writing one more removes the least recently used (assumed: as many as the
distance fields; ~24 bytes a cell, ~2 MB for the bundled site)."""


def _terrain_key(
    path: Path, site: Site, cell_m: float, declared: str | None, grid: tuple[float, ...]
) -> str:
    """Content address of the terrain read from ``path`` for ``site``: the bytes of the DEM and
    of every file beside it with its stem (``.prj``, ``.aux.xml``: GDAL reads them), the
    site's boundary and frame, the grid, the declared unit, this module's source and the
    versions of the libraries that read and reproject it."""
    from importlib import metadata

    h = hashlib.sha256(TERRAIN_CACHE_VERSION.encode() + b"\0")
    for lib in ("rasterio", "pyproj", "numpy", "shapely"):
        try:
            h.update(f"{lib}={metadata.version(lib)}\0".encode())
        except metadata.PackageNotFoundError:
            h.update(f"{lib}=-\0".encode())
    h.update(Path(__file__).read_bytes() + b"\0")
    stem = path.name.split(".")[0]
    for f in sorted(path.parent.glob(f"{stem}.*")):
        if f.is_file():
            h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    h.update(site.boundary.wkb + site.frame.crs.to_wkt().encode() + b"\0")
    h.update(repr((float(cell_m), declared, *grid)).encode())
    return h.hexdigest()


def _kept_path(key: str) -> Path | None:
    root = clearance_cache_dir()
    return None if root is None else root / "terrain" / f"{key}.npz"


def _load_kept(key: str) -> Terrain | None:
    """The terrain kept under ``key`` (its warning logged again), or None."""
    path = _kept_path(key)
    if path is None:
        return None
    try:
        with np.load(path, allow_pickle=False) as f:
            z, dzdx, dzdy = (np.asarray(f[k], np.float64) for k in ("z_m", "dzdx", "dzdy"))
            x0, y0, cell = (float(v) for v in np.asarray(f["grid"], np.float64))
            source, unit, warning = (str(v) for v in np.asarray(f["text"]))
        os.utime(path)  # recently used
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile):
        return None
    if not (z.ndim == 2 and z.shape == dzdx.shape == dzdy.shape):
        return None
    if warning:
        _log.warning("%s", warning)
    return Terrain(x0, y0, cell, z, dzdx, dzdy, source, unit)


def _keep(key: str, terrain: Terrain, warning: str) -> None:
    """Keep ``terrain`` under ``key`` (a read-only or full cache: not kept)."""
    path = _kept_path(key)
    if path is None:
        return
    try:
        write_npz_atomic(
            path,
            z_m=terrain.z_m,
            dzdx=terrain.dzdx,
            dzdy=terrain.dzdy,
            grid=np.array([terrain.x0_m, terrain.y0_m, terrain.cell_m]),
            text=np.array([terrain.source, terrain.vertical_unit, warning]),
        )
        evict(path.parent, TERRAIN_CACHE_KEEP)
    except OSError:
        return
