"""Signed distances from points to a triangle mesh: the truth of a part that is a mesh.

A linear scan's truth is the part's height field (:mod:`stripescan.scan.metrics`); a
turntable scan sees the part from all round, so its points are measured against the
mesh itself. For each point the nearest triangles by centroid (a k-d tree, ``k`` of
them) are searched exactly (the closest point on a triangle, Ericson, *Real-Time
Collision Detection* 5.1.5); the distance is signed by the triangle's outward normal
(positive outside). With triangles of similar size the nearest one lies among the
``k = 16`` nearest centroids; :func:`tests.parts.test_meshdistance` checks it against a
brute-force search.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

Array = npt.NDArray[np.float64]


def closest_on_triangles(p: Array, a: Array, b: Array, c: Array) -> Array:
    """(N, 3) the closest point to each ``p[i]`` on the triangle ``(a[i], b[i], c[i])``."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = 1.0 / (va + vb + vc)
        v, w = vb * denom, vc * denom
        out = a + ab * v[:, None] + ac * w[:, None]  # inside the face
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    cases = [  # (condition, point), the first that holds wins: Ericson's order
        ((d1 <= 0) & (d2 <= 0), a),
        ((d3 >= 0) & (d4 <= d3), b),
        ((d6 >= 0) & (d5 <= d6), c),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * t_ab[:, None]),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * t_ac[:, None]),
        ((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), b + (c - b) * t_bc[:, None]),
    ]
    done = np.zeros(len(p), dtype=bool)
    for cond, point in cases:
        take = cond & ~done
        out[take] = point[take]
        done |= take
    return out


class MeshDistance:
    """Signed distances to one mesh (module doc).

    Args:
        triangles: (T, 3, 3) the mesh's triangles, mm, wound counter-clockwise seen
            from outside (an STL's order).
        k: candidate triangles per point.
    """

    def __init__(self, triangles: npt.ArrayLike, *, k: int = 16) -> None:
        tri = np.asarray(triangles, dtype=np.float64)
        if tri.ndim != 3 or tri.shape[1:] != (3, 3) or not len(tri):
            raise ValueError(f"triangles must have shape (T, 3, 3), got {tri.shape}")
        self._tri = tri
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        self._normal = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        self._tree = cKDTree(tri.mean(axis=1))
        self._k = min(int(k), len(tri))

    def signed(self, points: npt.ArrayLike, *, chunk: int = 20000) -> Array:
        """(N,) the signed distance of each (N, 3) point to the mesh, mm (positive
        outside); NaN for a point with a NaN coordinate."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.full(len(p), np.nan)
        ok = np.flatnonzero(np.isfinite(p).all(axis=1))
        for s in range(0, ok.size, chunk):
            idx = ok[s:s + chunk]
            out[idx] = self._signed(p[idx])
        return out

    def _signed(self, p: Array) -> Array:
        _, cand = self._tree.query(p, k=self._k)
        cand = np.asarray(cand).reshape(len(p), self._k)
        rep = np.repeat(p, self._k, axis=0)
        t = self._tri[cand.ravel()]
        q = closest_on_triangles(rep, t[:, 0], t[:, 1], t[:, 2])
        d2 = np.sum((rep - q) ** 2, axis=1).reshape(len(p), self._k)
        best = np.argmin(d2, axis=1)
        rows = np.arange(len(p))
        face = cand[rows, best]
        offset = p - q.reshape(len(p), self._k, 3)[rows, best]
        sign = np.sign(np.einsum("ij,ij->i", offset, self._normal[face]))
        return np.sqrt(d2[rows, best]) * np.where(sign == 0, 1.0, sign)
