"""A mesh part's radial map: how far the part reaches from the turntable's axis.

``r(theta, z)`` is the distance from the axis of the outermost point where a
horizontal ray from the axis, at height ``z`` and object angle ``theta``, meets the
mesh. It is exact for parts whose every horizontal slice is star-shaped from the
axis (a vase, a thread, a lip: the turntable's own subjects, whose surface the
laser plane through the axis can reach); for other meshes it fills what the
outermost surface hides. The turntable simulator cuts the part with it (the laser
plane at plate angle ``a`` holds the profile ``x_t = r(a, z)``), takes its normals
from its gradient and marches the camera's rays through it (inside: ``rho < r``).

It is computed once per mesh, cell by cell: every ray of the (theta, z) grid that a
triangle's window covers is intersected with the triangle exactly (Moller-Trumbore),
so each grid value lies on the mesh; triangles are processed in groups of the same
window size, each group as one array operation (as :func:`~stripescan.parts.
heightfield.rasterise_top` does from above). Between grid values it is bilinear.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import numpy.typing as npt

from stripescan.parts.heightfield import _pow2
from stripescan.parts.manifest import Part

Array = npt.NDArray[np.float64]

_CHUNK_CELLS = 1_000_000
"""Rays intersected at once (memory ~100 MB)."""


@dataclass(frozen=True)
class RadialMap:
    """The outermost radius of a part on a (z, theta) grid, object frame.

    Attributes:
        r_mm: (nz, nt) float64 radius, mm; row i is z = i * dz_mm, column j is
            theta = j * 2 pi / nt (rad, counter-clockwise from object +x); 0 where the
            ray meets nothing.
        dz_mm: grid spacing along the axis, mm.
        r_max_mm: the largest radius, mm.
        z_max_mm: the part's top (the highest grid row with a surface), mm.
    """

    r_mm: Array
    dz_mm: float
    r_max_mm: float
    z_max_mm: float

    @property
    def dtheta_rad(self) -> float:
        return 2.0 * np.pi / self.r_mm.shape[1]

    def radius(self, theta_rad: npt.ArrayLike, z_mm: npt.ArrayLike) -> Array:
        """Bilinear ``r(theta, z)``, mm, any matching shapes; NaN where a corner of the
        cell has no surface (off the part: above, below, beside)."""
        nz, nt = self.r_mm.shape
        u = np.asarray(theta_rad, dtype=np.float64) / self.dtheta_rad
        v = np.asarray(z_mm, dtype=np.float64) / self.dz_mm
        u, v = np.broadcast_arrays(u, v)
        inside = (v >= 0) & (v <= nz - 1) & np.isfinite(u)
        v = np.where(inside, v, 0.0)
        u = np.where(inside, u, 0.0)
        i = np.clip(np.floor(v).astype(np.int64), 0, nz - 2)
        j0 = np.floor(u).astype(np.int64)
        fu, fv = u - j0, v - i
        j0 %= nt
        j1 = (j0 + 1) % nt
        r = self.r_mm
        a, b, c, d = r[i, j0], r[i, j1], r[i + 1, j0], r[i + 1, j1]
        out = (a + fu * (b - a)) * (1 - fv) + (c + fu * (d - c)) * fv
        solid = inside & (np.minimum(np.minimum(a, b), np.minimum(c, d)) > 0)
        return np.where(solid, out, np.nan)


def radial_map(tri: Array, *, dz_mm: float = 0.05, cells_theta: int = 1800) -> RadialMap:
    """The radial map of triangles, axis along z through (0, 0).

    Args:
        tri: (N, 3, 3) float64 vertices (triangle, corner, xyz), object frame, mm.
        dz_mm: grid spacing along the axis, mm.
        cells_theta: grid columns per turn.
    """
    z_top = float(tri[..., 2].max())
    nz = int(np.floor(z_top / dz_mm + 1e-9)) + 2
    dth = 2.0 * np.pi / cells_theta
    zs = tri[..., 2]
    i0 = np.maximum(np.ceil(zs.min(axis=1) / dz_mm - 1e-9), 0).astype(np.int64)
    i1 = np.minimum(np.floor(zs.max(axis=1) / dz_mm + 1e-9), nz - 1).astype(np.int64)
    th = np.arctan2(tri[..., 1], tri[..., 0])
    d = (th - th[:, :1] + np.pi) % (2 * np.pi) - np.pi
    lo, hi = th[:, 0] + d.min(axis=1), th[:, 0] + d.max(axis=1)
    full = _holds_axis(tri)
    lo, hi = np.where(full, 0.0, lo), np.where(full, 2 * np.pi - dth, hi)
    j0 = np.ceil(lo / dth - 1e-9).astype(np.int64)
    j1 = np.floor(hi / dth + 1e-9).astype(np.int64)
    keep = (i1 >= i0) & (j1 >= j0) & (zs.max(axis=1) - zs.min(axis=1) > 1e-9)
    rows, cols = _pow2(i1 - i0 + 1), _pow2(j1 - j0 + 1)
    rbuf = np.zeros(nz * cells_theta)
    for nr, nc in np.unique(np.stack([rows[keep], cols[keep]], axis=1), axis=0):
        group = np.flatnonzero(keep & (rows == nr) & (cols == nc))
        per = max(1, _CHUNK_CELLS // int(nr * nc))
        for k in range(0, group.size, per):
            sel = group[k:k + per]
            _cast_group(rbuf, (int(nr), int(nc)), tri[sel], (i0[sel], i1[sel], j0[sel], j1[sel]),
                        dz_mm, cells_theta)
    r = rbuf.reshape(nz, cells_theta)
    filled = np.flatnonzero((r > 0).any(axis=1))
    return RadialMap(r_mm=r, dz_mm=dz_mm, r_max_mm=float(r.max()),
                     z_max_mm=float(filled[-1] * dz_mm) if filled.size else 0.0)


def _holds_axis(tri: Array) -> npt.NDArray[np.bool_]:
    """(N,) the triangle's projection on the xy plane holds the axis (0, 0)."""
    x, y = tri[..., 0], tri[..., 1]
    cross = [x[:, k] * y[:, (k + 1) % 3] - y[:, k] * x[:, (k + 1) % 3] for k in range(3)]
    return ((cross[0] >= 0) & (cross[1] >= 0) & (cross[2] >= 0)) | (
        (cross[0] <= 0) & (cross[1] <= 0) & (cross[2] <= 0))


def _cast_group(rbuf: Array, window: tuple[int, int], tri: Array,
                box: tuple[npt.NDArray[np.int64], ...], dz_mm: float, nt: int) -> None:
    """Intersect the rays of each triangle's window with it (Moller-Trumbore) and keep
    the farthest hit per ray in ``rbuf`` (flat, row-major, ``nt`` columns)."""
    i0, i1, j0, j1 = box
    ii = i0[:, None, None] + np.arange(window[0])[None, :, None]
    jj = j0[:, None, None] + np.arange(window[1])[None, None, :]
    th = jj * (2.0 * np.pi / nt)
    dx, dy = np.cos(th), np.sin(th)
    v0 = tri[:, 0, :, None, None]
    e1 = tri[:, 1, :, None, None] - v0
    e2 = tri[:, 2, :, None, None] - v0
    # P = D x e2, D = (dx, dy, 0)
    px, py, pz = dy * e2[:, 2], -dx * e2[:, 2], dx * e2[:, 1] - dy * e2[:, 0]
    det = e1[:, 0] * px + e1[:, 1] * py + e1[:, 2] * pz
    tx, ty, tz = -v0[:, 0], -v0[:, 1], ii * dz_mm - v0[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        u = (tx * px + ty * py + tz * pz) * inv
        qx, qy, qz = ty * e1[:, 2] - tz * e1[:, 1], tz * e1[:, 0] - tx * e1[:, 2], \
            tx * e1[:, 1] - ty * e1[:, 0]
        v = (dx * qx + dy * qy) * inv
        t = (e2[:, 0] * qx + e2[:, 1] * qy + e2[:, 2] * qz) * inv
        # a ray parallel to a triangle (det 0) has NaN u, v: no hit, no warning
        hit = ((np.abs(det) > 1e-12) & (u >= -1e-9) & (v >= -1e-9) & (u + v <= 1 + 1e-9)
               & (t > 0) & (ii <= i1[:, None, None]) & (jj <= j1[:, None, None]))
    flat = ii * nt + jj % nt
    np.maximum.at(rbuf, flat[hit], t[hit])


def part_radial_map(part: Part) -> RadialMap:
    """The radial map of a mesh part about its turntable axis (``part.turntable.axis_mm``;
    a part without a ``[turntable]`` table stands at its footprint's centre), cached per
    mesh file.

    Raises:
        ValueError: the part has no mesh (a turntable needs a mesh part).
    """
    if part.mesh_path is None:
        raise ValueError(f"part {part.name!r} is {part.kind}: the turntable needs a mesh part")
    axis = (part.turntable.axis_mm if part.turntable is not None
            else (0.0, part.size_mm[1] / 2))
    path = Path(part.mesh_path)
    return _cached(str(path), path.stat().st_mtime, part.mesh_scale, axis)


@lru_cache(maxsize=8)
def _cached(path: str, mtime: float, scale: float, axis: tuple[float, float]) -> RadialMap:
    import trimesh

    mesh = trimesh.load(path, force="mesh")
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"{Path(path).name} holds no triangles")
    tri = np.asarray(mesh.vertices, dtype=np.float64)[np.asarray(mesh.faces)] * scale
    tri = tri - np.array([axis[0], axis[1], 0.0])
    return radial_map(tri)
