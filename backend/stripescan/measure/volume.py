"""``volume``: the volume between the surface and a reference plane in a region."""

from __future__ import annotations

import numpy as np

from stripescan.geometry.heightmap import cell_means
from stripescan.measure.cloud import Cloud, MeasureError, Region, select
from stripescan.measure.fit import Plane, fit_plane
from stripescan.measure.result import Measurement

MIN_COVERAGE = 0.5
"""A region whose height map has fewer filled cells than this share is refused."""


def measure_volume(cloud: Cloud, region: Region, *, reference: Region | None = None,
                   plane_z_mm: float = 0.0, cell_mm: float = 0.2) -> Measurement:
    """``volume_mm3``: the integral over the region of (surface - reference plane),
    signed (negative below it); the surface is the region's height map of ``cell_mm``
    cells and the mean over the filled cells stands for the empty ones. The reference
    is the plane fitted to the ``reference`` region, else z = ``plane_z_mm``."""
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
    volume = float(np.nanmean(grid.mean)) * region.area_mm2()
    return Measurement(values={"volume_mm3": volume}, points=int(len(pts)) + plane.points)
