"""A height map of a point cloud: the mean height of the points in each grid cell.

Pure: points in, a grid out. Cells are squares of ``cell_mm`` in the part frame;
cell (i, j) covers x in [x0 + j cell, x0 + (j + 1) cell) and y in [y0 + i cell, ...),
and its value stands for its centre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class CellGrid:
    """Per-cell means of a value over points.

    Attributes:
        mean: (ny, nx) float64 mean of the value in each cell, NaN where no point fell.
        count: (ny, nx) int64 points in each cell.
        x0_mm, y0_mm: the low corner of cell [0, 0], mm.
        cell_mm: cell size, mm.
    """

    mean: Array
    count: npt.NDArray[np.int64]
    x0_mm: float
    y0_mm: float
    cell_mm: float

    def centres(self) -> tuple[Array, Array]:
        """(nx,) x and (ny,) y of the cell centres, mm."""
        ny, nx = self.mean.shape
        return (self.x0_mm + (np.arange(nx) + 0.5) * self.cell_mm,
                self.y0_mm + (np.arange(ny) + 0.5) * self.cell_mm)


def grid_origin(points: npt.ArrayLike, cell_mm: float) -> tuple[float, float, int, int]:
    """(x0, y0, nx, ny) of the smallest grid of ``cell_mm`` cells, on multiples of the
    cell, that holds every (N, 3) point (N >= 1)."""
    p = np.asarray(points, dtype=np.float64)
    low = p[:, :2].min(axis=0)
    lo = np.floor(low / cell_mm) * cell_mm
    lo = np.where(lo > low, lo - cell_mm, lo)  # rounding never leaves the lowest point out
    hi = p[:, :2].max(axis=0)
    n = np.floor((hi - lo) / cell_mm).astype(np.int64) + 1
    return float(lo[0]), float(lo[1]), int(n[0]), int(n[1])


def cell_means(points: npt.ArrayLike, values: npt.ArrayLike, *, cell_mm: float,
               x0_mm: float, y0_mm: float, nx: int, ny: int) -> CellGrid:
    """Mean of ``values`` (N,) over the (N, 3) points in each cell (points outside the
    grid and non-finite values are left out).

    Raises:
        ValueError: ``cell_mm`` not positive, or shapes that do not match.
    """
    if not cell_mm > 0:
        raise ValueError(f"cell_mm must be positive, got {cell_mm}")
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    v = np.asarray(values, dtype=np.float64)
    if v.shape != (p.shape[0],):
        raise ValueError(f"need ({p.shape[0]},) values, got {v.shape}")
    j = np.floor((p[:, 0] - x0_mm) / cell_mm).astype(np.int64)
    i = np.floor((p[:, 1] - y0_mm) / cell_mm).astype(np.int64)
    use = (j >= 0) & (j < nx) & (i >= 0) & (i < ny) & np.isfinite(v)
    flat = i[use] * nx + j[use]
    count = np.bincount(flat, minlength=nx * ny).reshape(ny, nx)
    total = np.bincount(flat, weights=v[use], minlength=nx * ny).reshape(ny, nx)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    return CellGrid(mean=mean, count=count, x0_mm=x0_mm, y0_mm=y0_mm, cell_mm=cell_mm)


def height_map(points: npt.ArrayLike, *, cell_mm: float) -> CellGrid:
    """The mean height z of the (N, 3) points (part frame, mm) in each cell of the
    smallest grid that holds them (N >= 1)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not p.shape[0]:
        raise ValueError("a height map needs at least one point")
    x0, y0, nx, ny = grid_origin(p, cell_mm)
    return cell_means(p, p[:, 2], cell_mm=cell_mm, x0_mm=x0, y0_mm=y0, nx=nx, ny=ny)
