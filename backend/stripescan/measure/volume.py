"""``volume``: the volume between the surface and a reference plane in a region."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy import interpolate, ndimage

from stripescan.geometry.heightmap import cell_means
from stripescan.measure.cloud import Cloud, MeasureError, Region, select
from stripescan.measure.fit import Plane, fit_plane
from stripescan.measure.result import Measurement

Array = npt.NDArray[np.float64]

MIN_COVERAGE = 0.5
"""A region whose height map has fewer filled cells than this share is refused."""


def measure_volume(cloud: Cloud, region: Region, *, reference: Region | None = None,
                   plane_z_mm: float = 0.0, cell_mm: float = 0.2) -> Measurement:
    """``volume_mm3``: the integral over the region of (surface - reference plane),
    signed (negative below it); the surface is the region's height map of ``cell_mm``
    cells, an empty cell filled between the filled cells around it (:func:`fill_cells`).
    The reference is the plane fitted to the ``reference`` region, else z =
    ``plane_z_mm``. ``filled_pct``: the share of the region's cells that held points."""
    pts, _ = select(cloud, region, min_points=10)
    if reference is not None:
        ref_pts, _ = select(cloud, reference, min_points=10,
                            what="reference " + reference.describe())
        plane = fit_plane(ref_pts, what="reference plane")
    else:
        plane = Plane(c0=plane_z_mm, cx=0.0, cy=0.0, points=0, residuals=np.zeros(0))
    nx = max(int(round((region.x_mm[1] - region.x_mm[0]) / cell_mm)), 1)
    ny = max(int(round((region.y_mm[1] - region.y_mm[0]) / cell_mm)), 1)
    cx = (region.x_mm[1] - region.x_mm[0]) / nx
    cy = (region.y_mm[1] - region.y_mm[0]) / ny
    scaled = np.stack([(pts[:, 0] - region.x_mm[0]) / cx, (pts[:, 1] - region.y_mm[0]) / cy,
                       pts[:, 2]], axis=1)
    dz = pts[:, 2] - plane(pts[:, 0], pts[:, 1])
    grid = cell_means(scaled, dz, cell_mm=1.0, x0_mm=0.0, y0_mm=0.0, nx=nx, ny=ny)
    filled = np.isfinite(grid.mean)
    if filled.mean() < MIN_COVERAGE:
        raise MeasureError(f"{region.describe()}: {filled.mean():.0%} of its {cell_mm:g} mm "
                           f"cells hold points, too few (at least {MIN_COVERAGE:.0%})")
    volume = float(fill_cells(grid.mean).mean()) * region.area_mm2()
    return Measurement(values={"volume_mm3": volume, "filled_pct": 100.0 * float(filled.mean())},
                       points=int(len(pts)) + plane.points)


def fill_cells(z: Array) -> Array:
    """A height map with its empty (NaN) cells filled: linearly between the filled cells
    that border the holes (a Delaunay triangulation of those cells), and from the nearest
    filled cell where a hole reaches past them (the region's edge). A plane's holes come
    back exact; the region's mean, which stood for them before, is off by how far the
    hole's surface lies from the mean (a bowl's deepest band: 0.8 % of its volume)."""
    empty = ~np.isfinite(z)
    if not empty.any() or empty.all():
        return z
    rim = ndimage.binary_dilation(empty, iterations=2) & ~empty
    rows, cols = np.nonzero(rim)
    out = z.copy()
    holes = np.argwhere(empty)
    if len(rows) >= 3 and np.ptp(rows) > 0 and np.ptp(cols) > 0:
        out[empty] = interpolate.griddata(np.stack([rows, cols], 1), z[rows, cols], holes,
                                          method="linear")
    left = ~np.isfinite(out)
    if left.any():  # outside the rim's hull: the nearest filled cell
        _, (r, c) = ndimage.distance_transform_edt(~np.isfinite(out), return_indices=True)
        out[left] = out[r[left], c[left]]
    return out
