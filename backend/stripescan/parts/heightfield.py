"""Height fields sampled on a regular grid: from a height-map file or a mesh.

A :class:`HeightGrid` stores z (mm) on a grid over the part's footprint and is
evaluated by bilinear interpolation; cells with no surface hold NaN.
"""

from __future__ import annotations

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
    if path.suffix.lower() == ".npy":
        raw = np.load(path).astype(np.float64)
        scale = 1.0
    else:
        import cv2

        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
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
    """Rasterise the top surface of a triangle mesh (STL, PLY, OBJ) seen from +z.

    Every triangle is scanned into the grid with barycentric interpolation and
    the highest z per cell is kept (a z-buffer from above), so meshes made of
    overlapping closed shells need no boolean union. Cells that no triangle
    covers are NaN.
    """
    import trimesh

    mesh = trimesh.load(path, force="mesh")
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"geometry.file: {path.name} holds no triangles")
    tri = np.asarray(mesh.vertices, dtype=np.float64)[np.asarray(mesh.faces)] * scale
    nx = int(round((x_range[1] - x_range[0]) / cell_mm)) + 1
    ny = int(round((y_range[1] - y_range[0]) / cell_mm)) + 1
    zbuf = np.full((ny, nx), -np.inf)
    gx = (tri[..., 0] - x_range[0]) / cell_mm
    gy = (tri[..., 1] - y_range[0]) / cell_mm
    for k in range(tri.shape[0]):
        x_t, y_t, z_t = gx[k], gy[k], tri[k, :, 2]
        j0, j1 = int(np.ceil(x_t.min())), int(np.floor(x_t.max()))
        i0, i1 = int(np.ceil(y_t.min())), int(np.floor(y_t.max()))
        j0, i0 = max(j0, 0), max(i0, 0)
        j1, i1 = min(j1, nx - 1), min(i1, ny - 1)
        if j1 < j0 or i1 < i0:
            continue
        jj, ii = np.meshgrid(np.arange(j0, j1 + 1), np.arange(i0, i1 + 1))
        (xa, xb, xc), (ya, yb, yc) = x_t, y_t
        det = (yb - yc) * (xa - xc) + (xc - xb) * (ya - yc)
        if abs(det) < 1e-12:
            continue
        l1 = ((yb - yc) * (jj - xc) + (xc - xb) * (ii - yc)) / det
        l2 = ((yc - ya) * (jj - xc) + (xa - xc) * (ii - yc)) / det
        l3 = 1.0 - l1 - l2
        inside = (l1 >= -1e-9) & (l2 >= -1e-9) & (l3 >= -1e-9)
        if not inside.any():
            continue
        z = l1 * z_t[0] + l2 * z_t[1] + l3 * z_t[2]
        sub = zbuf[i0:i1 + 1, j0:j1 + 1]
        np.maximum(sub, np.where(inside, z, -np.inf), out=sub)
    zbuf[~np.isfinite(zbuf)] = np.nan
    return HeightGrid(zbuf, x_range[0], y_range[0], cell_mm)
