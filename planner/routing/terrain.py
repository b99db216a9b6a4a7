"""Terrain elevation from a raster (GeoTIFF, or ESRI ASCII grid with its ``.prj``) via rasterio.

The raster is resampled once (bilinear) onto a regular grid in the site's local frame that
covers the site boundary; grade and side slope then come from the elevation gradient there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from pyproj import CRS, Transformer
from shapely import contains_xy

from planner.errors import InputError
from planner.routing.site import Site

__all__ = ["Terrain", "TerrainError", "flat_terrain", "load_terrain"]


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
        source: where it came from (file name, or "flat").
    """

    x0_m: float
    y0_m: float
    cell_m: float
    z_m: NDArray[np.float64]
    dzdx: NDArray[np.float64]
    dzdy: NDArray[np.float64]
    source: str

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


def load_terrain(path: str | Path, site: Site, cell_m: float = 1.0) -> Terrain:
    """Read a DEM and resample it onto the site's local frame.

    Args:
        path: GeoTIFF, or ESRI ASCII grid (``.asc``) with a ``.prj`` beside it.
        site: the site the DEM must cover (its whole boundary).
        cell_m: spacing of the local grid, m.

    Raises:
        TerrainError: unreadable raster, no coordinate reference system, or the raster (or its
            valid, non-nodata part) does not cover the site boundary — the message gives the
            uncovered share and its lon/lat extent.
    """
    import rasterio  # heavy import: only when a DEM is used
    from rasterio.errors import RasterioError

    p = Path(path)
    if not p.is_file():
        raise TerrainError(str(p), "no such file")
    try:
        with rasterio.open(p) as ds:
            if ds.crs is None:
                raise TerrainError(
                    str(p),
                    "the raster has no coordinate reference system",
                    "put a .prj beside an ESRI ASCII grid, or use a GeoTIFF with its CRS",
                )
            crs = CRS.from_wkt(ds.crs.to_wkt())
            band = ds.read(1, masked=True).astype(float)
            inv = ~ds.transform
            nodata_mask = np.ma.getmaskarray(band)
            elev = np.where(nodata_mask, np.nan, band.filled(np.nan))
    except RasterioError as exc:
        raise TerrainError(str(p), f"cannot read the raster: {exc}") from exc

    x0, y0, nx, ny = _grid_over(site, cell_m)
    xs = x0 + cell_m * np.arange(nx)
    ys = y0 + cell_m * np.arange(ny)
    gx, gy = np.meshgrid(xs, ys)
    lon, lat = site.frame.to_lonlat(gx.ravel(), gy.ravel())
    to_dem = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    ex, ey = to_dem.transform(lon, lat)
    exa, eya = np.asarray(ex), np.asarray(ey)
    col_f = inv.a * exa + inv.b * eya + inv.c
    row_f = inv.d * exa + inv.e * eya + inv.f
    # pixel (row, col) centres are at +0.5; bilinear between the four neighbours
    cf, rf = np.asarray(col_f) - 0.5, np.asarray(row_f) - 0.5
    c0, r0 = np.floor(cf).astype(np.intp), np.floor(rf).astype(np.intp)
    fc, fr = cf - c0, rf - r0
    h, w = elev.shape
    inside = (c0 >= 0) & (r0 >= 0) & (c0 + 1 < w) & (r0 + 1 < h)
    c0c, r0c = np.clip(c0, 0, w - 2), np.clip(r0, 0, h - 2)
    z = (
        elev[r0c, c0c] * (1 - fc) * (1 - fr)
        + elev[r0c, c0c + 1] * fc * (1 - fr)
        + elev[r0c + 1, c0c] * (1 - fc) * fr
        + elev[r0c + 1, c0c + 1] * fc * fr
    )
    z = np.where(inside, z, np.nan).reshape(ny, nx)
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
    return Terrain(x0, y0, cell_m, z, dzdx, dzdy, p.name)
