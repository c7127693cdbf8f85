"""Meshes the 3D view draws: the part's true surface, a thinned mesh, growing strips.

Pure functions over arrays (no viewer here): :func:`grid_mesh` triangulates the
part's height function (the view's reference), :func:`cluster_mesh` thins a large
surface for display, and :func:`strip_surface` triangulates one strip of the surface
that grows during a run, on the grid :func:`live_grid_mm` sets for a face budget.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

from stripescan.geometry.strips import zipper_triangles
from stripescan.geometry.surface import delaunay_surface

HeightFn = Callable[[npt.NDArray[np.float64], npt.NDArray[np.float64]], npt.ArrayLike]


def grid_mesh(
    height: HeightFn,
    size_mm: tuple[float, float],
    *,
    cell_mm: float = 2.0,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Triangulate z = height(x, y) on a regular grid over the part's footprint.

    The footprint is x in [-size_x/2, size_x/2], y in [0, size_y] (part frame).
    Cells with a NaN corner are left out, so holes in the surface stay holes.

    Args:
        height: the part's height function, mm (NaN off the surface).
        size_mm: (x, y) footprint size, mm.
        cell_mm: grid spacing, mm (the last cell may be shorter).

    Returns:
        vertices (V, 3) float64 mm and faces (F, 3) int64 vertex indices,
        counter-clockwise seen from +z.
    """
    if cell_mm <= 0:
        raise ValueError(f"cell_mm: must be > 0, got {cell_mm}")
    sx, sy = size_mm
    nx = max(int(np.ceil(sx / cell_mm)), 1) + 1
    ny = max(int(np.ceil(sy / cell_mm)), 1) + 1
    xs = np.linspace(-sx / 2.0, sx / 2.0, nx)
    ys = np.linspace(0.0, sy, ny)
    gx, gy = np.meshgrid(xs, ys)  # (ny, nx): row = y index, col = x index
    gz = np.asarray(height(gx, gy), dtype=np.float64).reshape(gx.shape)

    finite = np.isfinite(gz)
    index = np.full(gz.shape, -1, dtype=np.int64)
    index[finite] = np.arange(int(finite.sum()))
    vertices = np.stack([gx[finite], gy[finite], gz[finite]], axis=-1)

    a = index[:-1, :-1]  # (x0, y0)
    b = index[:-1, 1:]  # (x1, y0)
    c = index[1:, 1:]  # (x1, y1)
    d = index[1:, :-1]  # (x0, y1)
    whole = (a >= 0) & (b >= 0) & (c >= 0) & (d >= 0)
    lower = np.stack([a[whole], b[whole], c[whole]], axis=-1)
    upper = np.stack([a[whole], c[whole], d[whole]], axis=-1)
    faces = np.concatenate([lower, upper], axis=0)
    return vertices, faces


def cluster_mesh(
    vertices: npt.NDArray[np.float64],
    faces: npt.NDArray[np.integer],
    *,
    cell_mm: float,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Simplify a mesh by vertex clustering (Rossignac and Borrel 1993), for display.

    Vertices in one cubic cell of the grid become one vertex at their mean; faces
    whose corners fall into fewer than three cells disappear, and faces that became
    equal are kept once.

    Args:
        vertices: (V, 3) float64 vertices, mm.
        faces: (F, 3) vertex indices.
        cell_mm: edge of the grid's cells, mm.

    Returns:
        vertices (V', 3) float64 mm and faces (F', 3) int64, V' <= V, F' <= F.
    """
    if cell_mm <= 0:
        raise ValueError(f"cell_mm: must be > 0, got {cell_mm}")
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(v) == 0 or len(f) == 0:
        return v.reshape(-1, 3), f
    cells = np.floor(v / cell_mm).astype(np.int64)
    _, cluster, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    cluster = cluster.reshape(-1)
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, cluster, v)
    new_vertices = sums / counts[:, None]
    g = cluster[f]
    keep = (g[:, 0] != g[:, 1]) & (g[:, 1] != g[:, 2]) & (g[:, 0] != g[:, 2])
    g = g[keep]
    # Keep the first of faces with the same corners (in any order), in their own order.
    _, first = np.unique(np.sort(g, axis=1), axis=0, return_index=True)
    return new_vertices, g[np.sort(first)]


def live_grid_mm(size_mm: tuple[float, float], max_faces: int = 100_000) -> float:
    """The grid of the growing surface on a part of this footprint (mm): coarse enough
    that strips over the whole part hold at most ``max_faces`` (2 faces a cell)."""
    return float(np.sqrt(2.0 * size_mm[0] * size_mm[1] / max_faces))


def strip_surface(
    profiles: Sequence[npt.NDArray[np.float64]], grid_mm: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]] | None:
    """One strip of the growing surface: the profiles (mm) thinned to an even grid of at
    least ``grid_mm`` and at least the profile step, triangulated with the edge rule of
    mesh.ply (three grid steps). The first and last profiles are always kept: they are
    shared with the neighbouring strips. None: nothing to draw."""
    y = np.array([float(np.median(p[:, 1])) for p in profiles])
    gaps = np.abs(np.diff(y))
    step_y = float(np.median(gaps[gaps > 0])) if np.any(gaps > 0) else grid_mm
    along = [np.abs(np.diff(p[:, 0])) for p in profiles if len(p) > 1]
    dx = float(np.median(np.concatenate(along))) if along else grid_mm
    dx = dx if dx > 0 else grid_mm
    grid = max(grid_mm, step_y, dx)
    # Evenly spaced profiles from the first to the last, about one grid step apart.
    rows = max(1, round(abs(y[-1] - y[0]) / grid))
    keep = np.unique(np.round(np.linspace(0, len(profiles) - 1, rows + 1)).astype(int))
    # The nominal spacing (profiles kept x the step): a gap of missing profiles (invalid
    # frames) must not widen the edge limit and get bridged.
    spacing_y = float(np.max(np.diff(keep))) * step_y if len(keep) > 1 else step_y
    stride = max(1, round(grid / dx))
    points = np.concatenate([profiles[i][::stride] for i in keep])
    surface = delaunay_surface(points, step_x_mm=dx * stride, step_y_mm=max(spacing_y, step_y))
    if not len(surface.faces):
        return None
    return surface.vertices, surface.faces


def ring_strip(
    profiles: Sequence[npt.NDArray[np.float64]], grid_mm: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]] | None:
    """One strip of a turn's growing surface: consecutive angular profiles (object frame,
    mm; each a curve up the part) zipped together by height
    (:func:`~stripescan.geometry.strips.zipper_triangles`), thinned along each profile to
    about ``grid_mm``, triangles with an edge over three times the larger of the spacing
    along and between profiles dropped. None: nothing to draw."""
    kept = [p[np.argsort(p[:, 2], kind="stable")] for p in profiles if len(p) > 1]
    if len(kept) < 2:
        return None
    along = np.concatenate([np.linalg.norm(np.diff(p, axis=0), axis=1) for p in kept])
    dz = float(np.median(along[along > 0])) if np.any(along > 0) else grid_mm
    stride = max(1, round(grid_mm / dz)) if dz > 0 else 1
    kept = [np.vstack([p[::stride], p[-1:]]) if (len(p) - 1) % stride else p[::stride]
            for p in kept]
    points = np.concatenate(kept)
    starts = np.cumsum([0] + [len(p) for p in kept[:-1]])
    tri = zipper_triangles(points[:, 2], starts)
    if not len(tri):
        return None
    a, b, c = (points[tri[:, k]] for k in range(3))
    edges = np.stack([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - a, axis=1),
                      np.linalg.norm(c - b, axis=1)], axis=1)
    limit = 3.0 * max(dz * stride, float(np.median(edges.max(axis=1))))
    tri = tri[edges.max(axis=1) <= limit]
    return (points, tri) if len(tri) else None
