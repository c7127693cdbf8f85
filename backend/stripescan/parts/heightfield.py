"""Height fields sampled on a regular grid: from a height-map file or a mesh.

A :class:`HeightGrid` stores z (mm) on a grid over the part's footprint and is
evaluated by bilinear interpolation; cells with no surface hold NaN.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class HeightGrid:
    """Heights on a regular grid.

    Attributes:
        z_mm: (ny, nx) float64 heights, NaN where there is no surface;
            row i is y = y0_mm + i * cell_mm, column j is x = x0_mm + j * cell_mm.
        x0_mm, y0_mm: position of sample [0, 0], part frame, mm.
        cell_mm: grid spacing, mm.
    """

    z_mm: Array
    x0_mm: float
    y0_mm: float
    cell_mm: float

    def __call__(self, x: Array, y: Array) -> Array:
        """Bilinear height at (x, y), NaN outside the grid or next to a hole."""
        ny, nx = self.z_mm.shape
        fx = (np.asarray(x, dtype=np.float64) - self.x0_mm) / self.cell_mm
        fy = (np.asarray(y, dtype=np.float64) - self.y0_mm) / self.cell_mm
        fx, fy = np.broadcast_arrays(fx, fy)
        inside = (fx >= 0) & (fx <= nx - 1) & (fy >= 0) & (fy <= ny - 1)
        j = np.clip(np.floor(np.where(inside, fx, 0.0)).astype(np.int64), 0, nx - 2)
        i = np.clip(np.floor(np.where(inside, fy, 0.0)).astype(np.int64), 0, ny - 2)
        tx = np.where(inside, fx, 0.0) - j
        ty = np.where(inside, fy, 0.0) - i
        z = self.z_mm
        out = ((z[i, j] * (1 - tx) + z[i, j + 1] * tx) * (1 - ty)
               + (z[i + 1, j] * (1 - tx) + z[i + 1, j + 1] * tx) * ty)
        return np.where(inside, out, np.nan)


def grid_from_image(path: Path, *, cell_mm: float, height_mm: float, base_mm: float,
                    x0_mm: float, y0_mm: float) -> HeightGrid:
    """Read a gray height-map image (8 or 16 bit PNG/TIFF, or .npy of floats).

    Image row 0 is y = y0_mm; full scale of the image's integer type (or 1.0 for
    a float .npy) is ``height_mm`` above ``base_mm``.
    """
    from stripescan.imageheader import HeaderError, check_image, check_npy

    data = path.read_bytes()
    try:  # a part's file may have come from anywhere: checked before it is decoded
        (check_npy if path.suffix.lower() == ".npy" else check_image)(data)
    except HeaderError as exc:
        raise ValueError(f"geometry.file: {path.name}: {exc}") from None
    if path.suffix.lower() == ".npy":
        raw = np.load(io.BytesIO(data), allow_pickle=False).astype(np.float64)
        scale = 1.0
    else:
        import cv2

        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise ValueError(f"geometry.file: {path.name} is not a readable image")
        if img.ndim == 3:
            img = img[..., 0]
        scale = 1.0
        if img.dtype == np.uint8:
            scale = 255.0
        elif img.dtype == np.uint16:
            scale = 65535.0
        raw = img.astype(np.float64)
    if raw.ndim != 2 or min(raw.shape) < 2:
        raise ValueError(f"geometry.file: {path.name} must be a 2-D height map")
    return HeightGrid(base_mm + height_mm * raw / scale, x0_mm, y0_mm, cell_mm)


def grid_from_mesh(path: Path, *, cell_mm: float, x_range: tuple[float, float],
                   y_range: tuple[float, float], scale: float = 1.0) -> HeightGrid:
    """Rasterise the top surface of a triangle mesh file (STL, PLY, OBJ) seen from +z
    (:func:`rasterise_top`)."""
    import trimesh

    mesh = trimesh.load(path, force="mesh")
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"geometry.file: {path.name} holds no triangles")
    tri = np.asarray(mesh.vertices, dtype=np.float64)[np.asarray(mesh.faces)] * scale
    return rasterise_top(tri, cell_mm=cell_mm, x_range=x_range, y_range=y_range)


_CHUNK_CELLS = 2_000_000
"""Candidate cells evaluated at once by :func:`rasterise_top` (memory ~100 MB)."""


@dataclass(frozen=True)
class _Windows:
    """Each triangle in grid units and the window of grid points it is scanned over:
    its bounding box's rows and columns, each rounded up to a power of two."""

    gx: Array
    gy: Array
    det: Array
    box: tuple[npt.NDArray[np.int64], ...]
    rows: npt.NDArray[np.int64]
    cols: npt.NDArray[np.int64]
    keep: npt.NDArray[np.bool_]


def _pow2(n: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    return np.left_shift(1, np.ceil(np.log2(np.maximum(n, 1))).astype(np.int64))


def _windows(tri: Array, cell_mm: float, x_range: tuple[float, float],
             y_range: tuple[float, float]) -> tuple[int, int, _Windows]:
    nx = int(round((x_range[1] - x_range[0]) / cell_mm)) + 1
    ny = int(round((y_range[1] - y_range[0]) / cell_mm)) + 1
    gx = (tri[..., 0] - x_range[0]) / cell_mm
    gy = (tri[..., 1] - y_range[0]) / cell_mm
    j0 = np.maximum(np.ceil(gx.min(axis=1) - 1e-9), 0).astype(np.int64)
    j1 = np.minimum(np.floor(gx.max(axis=1) + 1e-9), nx - 1).astype(np.int64)
    i0 = np.maximum(np.ceil(gy.min(axis=1) - 1e-9), 0).astype(np.int64)
    i1 = np.minimum(np.floor(gy.max(axis=1) + 1e-9), ny - 1).astype(np.int64)
    det = ((gy[:, 1] - gy[:, 2]) * (gx[:, 0] - gx[:, 2])
           + (gx[:, 2] - gx[:, 1]) * (gy[:, 0] - gy[:, 2]))
    keep = (j1 >= j0) & (i1 >= i0) & (np.abs(det) >= 1e-12)
    return nx, ny, _Windows(gx, gy, det, (j0, j1, i0, i1), _pow2(i1 - i0 + 1),
                            _pow2(j1 - j0 + 1), keep)


def raster_cells(tri: Array, *, cell_mm: float, x_range: tuple[float, float],
                 y_range: tuple[float, float]) -> int:
    """The grid points :func:`rasterise_top` evaluates for these triangles (its work, about
    40 ns each on the 2-core box), from their bounding boxes alone."""
    _, _, w = _windows(tri, cell_mm, x_range, y_range)
    return int((w.rows * w.cols)[w.keep].sum())


def rasterise_top(tri: Array, *, cell_mm: float, x_range: tuple[float, float],
                  y_range: tuple[float, float]) -> HeightGrid:
    """The top surface of triangles seen from +z, on the grid over ``x_range`` x ``y_range``.

    Every triangle is scanned into the grid with barycentric interpolation and the
    highest z per grid point is kept (a z-buffer from above), so meshes made of
    overlapping closed shells need no boolean union and meshes need not be watertight.
    Grid points no triangle covers are NaN. Triangles are processed in groups of
    the same window (rows and columns of their bounding box, each rounded up to a power
    of two), each group as one array operation; the work is :func:`raster_cells`.

    Args:
        tri: (N, 3, 3) float64 vertices (triangle, corner, xyz), mm.
        cell_mm: grid spacing, mm.
        x_range, y_range: (first, last) grid coordinates, mm.
    """
    nx, ny, w = _windows(tri, cell_mm, x_range, y_range)
    zbuf = np.full(ny * nx, -np.inf)
    j0, j1, i0, i1 = w.box
    sizes = np.unique(np.stack([w.rows[w.keep], w.cols[w.keep]], axis=1), axis=0)
    for rows, cols in sizes:
        group = np.flatnonzero(w.keep & (w.rows == rows) & (w.cols == cols))
        per_chunk = max(1, _CHUNK_CELLS // int(rows * cols))
        for k in range(0, group.size, per_chunk):
            sel = group[k:k + per_chunk]
            _scan_group(zbuf, nx, (int(rows), int(cols)), w.gx[sel], w.gy[sel],
                        tri[sel, :, 2], w.det[sel], (j0[sel], j1[sel], i0[sel], i1[sel]))
    zbuf[~np.isfinite(zbuf)] = np.nan
    return HeightGrid(zbuf.reshape(ny, nx), x_range[0], y_range[0], cell_mm)


def _scan_group(zbuf: Array, nx: int, window: tuple[int, int], gx: Array, gy: Array,
                gz: Array, det: Array, box: tuple[npt.NDArray[np.int64], ...]) -> None:
    """Scan triangles whose bounding boxes fit ``window`` (rows, cols) grid points into
    ``zbuf`` (flat, row-major, ``nx`` columns): the highest z per point."""
    j0, j1, i0, i1 = box
    jj = j0[:, None, None] + np.arange(window[1])[None, None, :]
    ii = i0[:, None, None] + np.arange(window[0])[None, :, None]
    xa, xb, xc = (gx[:, k, None, None] for k in range(3))
    ya, yb, yc = (gy[:, k, None, None] for k in range(3))
    d = det[:, None, None]
    l1 = ((yb - yc) * (jj - xc) + (xc - xb) * (ii - yc)) / d
    l2 = ((yc - ya) * (jj - xc) + (xa - xc) * (ii - yc)) / d
    l3 = 1.0 - l1 - l2
    inside = ((l1 >= -1e-9) & (l2 >= -1e-9) & (l3 >= -1e-9)
              & (jj <= j1[:, None, None]) & (ii <= i1[:, None, None]))
    z = l1 * gz[:, 0, None, None] + l2 * gz[:, 1, None, None] + l3 * gz[:, 2, None, None]
    np.maximum.at(zbuf, (ii * nx + jj)[inside], z[inside])
