"""Delaunay surface of a scan, without bridging its holes (paper sec. 6.3, Fig. 14).

The scan's points are triangulated over the scan plane (x, y of the part frame)
with ``scipy.spatial.Delaunay``. A plain Delaunay triangulation covers the convex
hull, so it would paper over every hole the paper's Fig. 14 shows (missed points of
over- or under-exposed frames). Triangles with an edge longer than a few sampling
steps are therefore dropped: what is left is the surface the scan actually saw.

The scan report measures that with :func:`coverage` and :func:`holes` on a grid of
cells over the scanned rectangle.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
import numpy.typing as npt
from scipy import ndimage
from scipy.spatial import Delaunay, QhullError

FloatArray = npt.NDArray[np.float64]
IndexArray = npt.NDArray[np.int64]
EdgeCheck = Literal["2d", "3d"]

_QHULL_OPTIONS = "Qbb Qc Qz Q12 Qt"
_PAIRS_PER_CHUNK = 1 << 21
TRIANGLES_PER_CHUNK = 1 << 17
"""Candidate triangles examined at a time by :func:`surface_from_triangles` (the
progress of a scan's surface step is reported per chunk)."""


@dataclass(frozen=True, eq=False)
class Surface:
    """A triangle mesh over the scan plane.

    Attributes:
        vertices: (N, 3) float64 vertices, part frame, mm (only those some face uses).
        faces: (M, 3) int64 vertex indices, counter-clockwise seen from +z.
        vertex_normals: (N, 3) float64 unit normals, area-weighted mean of the
            faces around each vertex, +z side.
        face_normals: (M, 3) float64 unit face normals, +z side.
        point_index: (N,) int64 index of each vertex in the points given to
            the function that built the surface (:func:`delaunay_surface`,
            :func:`~stripescan.geometry.strips.profile_surface`), to carry per-point
            properties over.
        max_edge_mm: the longest edge a kept triangle may have, mm (NaN when no
            triangulation was possible).
    """

    vertices: FloatArray
    faces: IndexArray
    vertex_normals: FloatArray
    face_normals: FloatArray
    point_index: IndexArray
    max_edge_mm: float

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    @property
    def is_empty(self) -> bool:
        return self.n_faces == 0

    @property
    def area_mm2(self) -> float:
        """Total 3D area of the faces, mm^2."""
        v = self.vertices[self.faces]
        return float(0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1).sum())

    @classmethod
    def empty(cls, max_edge_mm: float = float("nan")) -> Surface:
        """A surface with no vertices and no faces."""
        return cls(
            vertices=np.zeros((0, 3)),
            faces=np.zeros((0, 3), dtype=np.int64),
            vertex_normals=np.zeros((0, 3)),
            face_normals=np.zeros((0, 3)),
            point_index=np.zeros(0, dtype=np.int64),
            max_edge_mm=max_edge_mm,
        )


def delaunay_surface(
    points: npt.ArrayLike,
    *,
    step_x_mm: float | None = None,
    step_y_mm: float | None = None,
    max_edge_factor: float = 3.0,
    max_edge_mm: float | None = None,
    edge_check: EdgeCheck = "2d",
) -> Surface:
    """Delaunay triangulation of scan points over (x, y), holes left open.

    A triangle is kept when each of its edges is at most
    ``max_edge_mm = max_edge_factor * max(step_x_mm, step_y_mm)`` long (measured in
    the scan plane, or in 3D with ``edge_check="3d"``, which also opens steep walls
    sampled more coarsely than the steps) and its area is not zero. A step that is
    not given is estimated from the triangulation: the median over the points of
    the shortest edge running mostly along that axis (the spacing along a profile
    for x, between profiles for y).

    Args:
        points: (N, 3) points, part frame, mm; rows with NaN are ignored.
        step_x_mm: sampling step along x (along the laser line), mm.
        step_y_mm: sampling step along y (the scan direction, stage step), mm.
        max_edge_factor: the edge limit in sampling steps.
        max_edge_mm: the edge limit itself, mm; overrides the steps and the factor.
        edge_check: measure edges in the scan plane ("2d") or in space ("3d").

    Returns:
        The kept triangles and the points they use. Fewer than three usable points,
        or points on one line, give an empty surface.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
    if max_edge_factor <= 0:
        raise ValueError(f"max_edge_factor must be positive, got {max_edge_factor}")
    if edge_check not in ("2d", "3d"):
        raise ValueError(f"edge_check must be '2d' or '3d', got {edge_check!r}")
    finite = np.flatnonzero(np.isfinite(pts).all(axis=1))
    xyz = pts[finite]
    if xyz.shape[0] < 3:
        return Surface.empty()
    xy = xyz[:, :2]
    try:
        simplices = Delaunay(xy, qhull_options=_QHULL_OPTIONS).simplices.astype(np.int64)
    except (QhullError, ValueError):
        return Surface.empty()  # all points on one line (or one point)
    if simplices.shape[0] == 0:
        return Surface.empty()

    if max_edge_mm is None:
        if step_x_mm is None or step_y_mm is None:
            est_x, est_y = _steps_from_edges(xy, simplices)
            step_x_mm = est_x if step_x_mm is None else step_x_mm
            step_y_mm = est_y if step_y_mm is None else step_y_mm
        max_edge_mm = max_edge_factor * max(step_x_mm, step_y_mm)
    if not max_edge_mm > 0:
        raise ValueError(f"the edge limit must be positive, got {max_edge_mm} mm")

    surface = surface_from_triangles(xyz, simplices, max_edge_mm=float(max_edge_mm),
                                     edge_check=edge_check)
    return replace(surface, point_index=finite[surface.point_index].astype(np.int64))


def surface_from_triangles(
    points: FloatArray,
    triangles: IndexArray,
    *,
    max_edge_mm: float,
    edge_check: EdgeCheck = "2d",
    on_progress: Callable[[float], None] | None = None,
) -> Surface:
    """The surface of candidate triangles, with the edge rule of :func:`delaunay_surface`.

    Every triangle is oriented counter-clockwise seen from +z; one with an edge longer
    than ``max_edge_mm`` (in the scan plane, or in space with ``edge_check="3d"``) or
    with no area is dropped.

    Args:
        points: (N, 3) finite points, part frame, mm.
        triangles: (M, 3) int64 indices into ``points``.
        max_edge_mm: the longest edge a kept triangle may have, mm.
        edge_check: measure edges in the scan plane ("2d") or in space ("3d").
        on_progress: called with the fraction of the candidates examined (0..1), after
            each chunk of :data:`TRIANGLES_PER_CHUNK`.

    Returns:
        The kept triangles; ``point_index`` indexes ``points``.
    """
    simplices = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    # Work on contiguous columns: one gather per coordinate and corner.
    cols = [np.ascontiguousarray(points[:, k]) for k in range(3)]
    parts = []
    total = simplices.shape[0]
    for start in range(0, max(total, 1), TRIANGLES_PER_CHUNK):
        parts.append(_kept(cols, simplices[start:start + TRIANGLES_PER_CHUNK], max_edge_mm,
                           edge_check))
        if on_progress is not None:
            on_progress(min(start + TRIANGLES_PER_CHUNK, total) / max(total, 1))
    ends, ab_xy, ac_xy, area2 = (
        [np.concatenate([p[0][k] for p in parts]) for k in range(3)],
        [np.concatenate([p[1][k] for p in parts]) for k in range(2)],
        [np.concatenate([p[2][k] for p in parts]) for k in range(2)],
        np.concatenate([p[3] for p in parts]))
    if area2.shape[0] == 0:
        return Surface.empty(max_edge_mm)
    (i0, i1, i2), cross = _oriented(cols[2], ends, ab_xy, ac_xy, area2)
    used_mask = np.zeros(points.shape[0], dtype=bool)
    for i in (i0, i1, i2):
        used_mask[i] = True
    used = np.flatnonzero(used_mask)
    remap = np.full(points.shape[0], -1, dtype=np.int64)
    remap[used] = np.arange(used.shape[0], dtype=np.int64)
    corners = (remap[i0], remap[i1], remap[i2])
    face_normals, vertex_normals = _normals(cross, corners, used.shape[0])
    return Surface(
        vertices=points[used],
        faces=np.stack(corners, axis=1),
        vertex_normals=vertex_normals,
        face_normals=face_normals,
        point_index=used.astype(np.int64),
        max_edge_mm=float(max_edge_mm),
    )


def _kept(
    cols: list[FloatArray], simplices: IndexArray, max_edge_mm: float, edge_check: EdgeCheck,
) -> tuple[list[IndexArray], list[FloatArray], list[FloatArray], FloatArray]:
    """The triangles of ``simplices`` the edge rule keeps: their corners a, b, c, the x
    and y of their edges a->b and a->c, and twice their signed area in (x, y)."""
    ends = [np.ascontiguousarray(simplices[:, k]) for k in range(3)]
    ab, ac, bc = [], [], []  # edge vectors a->b, a->c, b->c per coordinate
    for col in cols[: 3 if edge_check == "3d" else 2]:
        a, b, c = col[ends[0]], col[ends[1]], col[ends[2]]
        ab.append(b - a)
        ac.append(c - a)
        bc.append(c - b)
    area2 = ab[0] * ac[1] - ab[1] * ac[0]  # > 0: counter-clockwise seen from +z
    longest2 = np.maximum(np.maximum(sum(e * e for e in ab), sum(e * e for e in ac)),
                          sum(e * e for e in bc))
    keep = np.flatnonzero((longest2 <= max_edge_mm**2)
                          & (np.abs(area2) > 1e-12 * max_edge_mm**2))
    return ([e[keep] for e in ends], [ab[0][keep], ab[1][keep]], [ac[0][keep], ac[1][keep]],
            area2[keep])


def _oriented(
    z: FloatArray, ends: list[IndexArray], ab_xy: list[FloatArray], ac_xy: list[FloatArray],
    area2: FloatArray,
) -> tuple[tuple[IndexArray, IndexArray, IndexArray], tuple[FloatArray, FloatArray, FloatArray]]:
    """Faces turned counter-clockwise (b and c swapped where needed) and their cross
    products (x, y, z columns), which then point to +z.

    Args:
        z: (N,) z of the points, mm.
        ends: the corners a, b, c of the faces, (M,) each.
        ab_xy, ac_xy: x and y of the edges a->b and a->c, (M,) each, mm.
        area2: (M,) twice the signed area in (x, y), mm^2.
    """
    flip = area2 < 0
    i0, i1, i2 = ends[0], np.where(flip, ends[2], ends[1]), np.where(flip, ends[1], ends[2])
    sign = np.where(flip, -1.0, 1.0)
    dz_ab, dz_ac = z[ends[1]] - z[ends[0]], z[ends[2]] - z[ends[0]]
    cross = ((ab_xy[1] * dz_ac - dz_ab * ac_xy[1]) * sign,
             (dz_ab * ac_xy[0] - ab_xy[0] * dz_ac) * sign, np.abs(area2))
    return (i0, i1, i2), cross


def _steps_from_edges(xy: FloatArray, simplices: IndexArray) -> tuple[float, float]:
    """Sampling steps (x, y) in mm from the Delaunay edges (see delaunay_surface)."""
    i = simplices.ravel()
    j = np.roll(simplices, -1, axis=1).ravel()
    d = xy[j] - xy[i]
    length = np.hypot(d[:, 0], d[:, 1])
    along_x = np.abs(d[:, 0]) >= np.abs(d[:, 1])
    steps = []
    for mask in (along_x, ~along_x):
        if not mask.any():
            steps.append(float("nan"))
            continue
        shortest = np.full(xy.shape[0], np.inf)
        np.minimum.at(shortest, i[mask], length[mask])
        np.minimum.at(shortest, j[mask], length[mask])
        steps.append(float(np.median(shortest[np.isfinite(shortest)])))
    step_x, step_y = steps
    if np.isnan(step_x):
        step_x = step_y
    if np.isnan(step_y):
        step_y = step_x
    return step_x, step_y


def _normals(
    cross: tuple[FloatArray, FloatArray, FloatArray],
    corners: tuple[IndexArray, IndexArray, IndexArray],
    n: int,
) -> tuple[FloatArray, FloatArray]:
    """Unit face normals (M, 3) and area-weighted unit vertex normals (n, 3).

    Args:
        cross: x, y, z (M,) each of the faces' edge cross products (length: twice
            the area, z > 0 for counter-clockwise faces).
        corners: the faces' three vertex indices, (M,) each.
        n: the number of vertices.
    """
    length = np.sqrt(cross[0] ** 2 + cross[1] ** 2 + cross[2] ** 2)
    face_normals = np.stack([c / length for c in cross], axis=1)
    summed = [sum(np.bincount(i, weights=c, minlength=n) for i in corners) for c in cross]
    length_v = np.sqrt(summed[0] ** 2 + summed[1] ** 2 + summed[2] ** 2)
    vertex_normals = np.stack([c / length_v for c in summed], axis=1)
    return face_normals, vertex_normals


# -- scan report helpers ------------------------------------------------------


def coverage_grid(
    surface: Surface,
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    cell_mm: float,
) -> npt.NDArray[np.bool_]:
    """Which cells of a rectangle of the scan plane the surface covers.

    The rectangle ``x_range x y_range`` is divided into ``round(width / cell_mm)``
    by ``round(height / cell_mm)`` equal cells (at least one each way); a cell is
    covered when its centre lies inside (or on an edge of) a kept triangle, seen
    from +z.

    Args:
        surface: the scan's surface.
        x_range: (x_min, x_max) of the rectangle, part frame, mm.
        y_range: (y_min, y_max), mm.
        cell_mm: the wanted cell size, mm.

    Returns:
        (ny, nx) bool, indexed (y cell, x cell), True where covered.
    """
    x0, x1 = (float(v) for v in x_range)
    y0, y1 = (float(v) for v in y_range)
    if not (x1 > x0 and y1 > y0):
        raise ValueError(f"the rectangle is empty: x_range {x_range}, y_range {y_range}")
    if not cell_mm > 0:
        raise ValueError(f"cell_mm must be positive, got {cell_mm}")
    nx = max(1, round((x1 - x0) / cell_mm))
    ny = max(1, round((y1 - y0) / cell_mm))
    cx, cy = (x1 - x0) / nx, (y1 - y0) / ny
    covered = np.zeros((ny, nx), dtype=bool)
    if surface.is_empty:
        return covered

    tri = surface.vertices[surface.faces][:, :, :2]  # (M, 3, 2), counter-clockwise
    # Cell centres at x0 + (i + 0.5) cx: the index range inside each triangle's box.
    ix_lo = np.maximum(np.ceil((tri[:, :, 0].min(axis=1) - x0) / cx - 0.5), 0).astype(np.int64)
    ix_hi = np.minimum(np.floor((tri[:, :, 0].max(axis=1) - x0) / cx - 0.5), nx - 1).astype(np.int64)
    iy_lo = np.maximum(np.ceil((tri[:, :, 1].min(axis=1) - y0) / cy - 0.5), 0).astype(np.int64)
    iy_hi = np.minimum(np.floor((tri[:, :, 1].max(axis=1) - y0) / cy - 0.5), ny - 1).astype(np.int64)
    w = np.maximum(ix_hi - ix_lo + 1, 0)
    h = np.maximum(iy_hi - iy_lo + 1, 0)
    count = w * h
    tids = np.flatnonzero(count)
    if tids.size == 0:
        return covered
    ends = np.cumsum(count[tids])
    start = 0
    while start < tids.size:
        base = ends[start - 1] if start else 0
        stop = int(np.searchsorted(ends, base + _PAIRS_PER_CHUNK, side="right"))
        stop = max(stop, start + 1)
        chunk = tids[start:stop]
        n_pairs = count[chunk]
        t = np.repeat(chunk, n_pairs)
        offsets = np.cumsum(n_pairs) - n_pairs
        local = np.arange(t.size, dtype=np.int64) - np.repeat(offsets, n_pairs)
        ix = ix_lo[t] + local % w[t]
        iy = iy_lo[t] + local // w[t]
        px = x0 + (ix + 0.5) * cx
        py = y0 + (iy + 0.5) * cy
        p = tri[t]
        inside = np.ones(t.size, dtype=bool)
        area2 = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (
            p[:, 1, 1] - p[:, 0, 1]
        ) * (p[:, 2, 0] - p[:, 0, 0])
        tol = -1e-9 * area2
        for k in range(3):
            a, b = p[:, k], p[:, (k + 1) % 3]
            edge = (b[:, 0] - a[:, 0]) * (py - a[:, 1]) - (b[:, 1] - a[:, 1]) * (px - a[:, 0])
            inside &= edge >= tol
        covered[iy[inside], ix[inside]] = True
        start = stop
    return covered


def coverage(
    surface: Surface,
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    cell_mm: float,
) -> float:
    """Fraction of the rectangle's cells whose centre a kept triangle covers, 0 to 1.

    See :func:`coverage_grid` for the cells. An empty surface covers 0.
    """
    return float(coverage_grid(surface, x_range, y_range, cell_mm).mean())


def holes(
    surface: Surface,
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    cell_mm: float,
    *,
    min_cells: int = 1,
) -> int:
    """Number of holes in the surface within a rectangle of the scan plane.

    A hole is a connected region of uncovered cells (see :func:`coverage_grid`;
    cells touching by an edge or a corner are connected) that does not touch the
    rectangle's border: a gap enclosed by scanned surface. Uncovered regions open
    to the border (the part's outline, a missed edge) are not holes, so an empty
    surface has none.

    Args:
        surface: the scan's surface.
        x_range, y_range: the rectangle, part frame, mm.
        cell_mm: the wanted cell size, mm.
        min_cells: smallest region, in cells, that counts as a hole.

    Returns:
        The number of holes.
    """
    uncovered = ~coverage_grid(surface, x_range, y_range, cell_mm)
    labels, n = ndimage.label(uncovered, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        return 0
    border = np.unique(
        np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    )
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    is_hole = sizes >= min_cells
    is_hole[0] = False
    is_hole[border] = False
    return int(is_hole.sum())
