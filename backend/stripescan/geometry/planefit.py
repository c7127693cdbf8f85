"""Planes and lines fitted to measured points: the laser plane, the board plane, the stage.

A plane is a unit normal ``n`` and an offset ``d_mm`` with ``n . X = d_mm`` for its
points; :func:`oriented_plane` flips ``n`` so that ``d_mm >= 0`` (then ``d_mm`` is
the distance from the frame's origin, e.g. the optical centre, to the plane).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class PlaneFit:
    """A plane fitted to points, with its residuals.

    Attributes:
        normal: (3,) unit normal, oriented so that ``d_mm >= 0``.
        d_mm: offset, mm: ``normal . X = d_mm`` on the plane.
        sigma_mm: RMS signed distance of the inliers to the plane, mm.
        inliers: (N,) bool, the points the least-squares fit used.
    """

    normal: FloatArray
    d_mm: float
    sigma_mm: float
    inliers: npt.NDArray[np.bool_]

    @property
    def inlier_count(self) -> int:
        return int(self.inliers.sum())


def oriented_plane(normal: npt.ArrayLike, d_mm: float) -> tuple[FloatArray, float]:
    """The same plane with a unit normal and ``d_mm >= 0``."""
    n = np.asarray(normal, dtype=np.float64)
    length = float(np.linalg.norm(n))
    if length == 0.0:
        raise ValueError("a plane needs a non-zero normal")
    n, d = n / length, float(d_mm) / length
    return (-n, -d) if d < 0 else (n, d)


def fit_plane_lsq(points: npt.ArrayLike) -> tuple[FloatArray, float]:
    """Total least-squares plane through points (SVD of the centred points).

    Args:
        points: (N, 3) points, N >= 3, not all on one line.

    Returns:
        (normal (3,), d_mm), oriented by :func:`oriented_plane`.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 3:
        raise ValueError(f"a plane needs (N >= 3, 3) points, got shape {pts.shape}")
    centre = pts.mean(axis=0)
    _, sv, vt = np.linalg.svd(pts - centre, full_matrices=False)
    if sv[1] <= 1e-9 * max(sv[0], 1e-300):
        raise ValueError("the points lie on one line: no plane through them")
    n = vt[2]
    return oriented_plane(n, float(n @ centre))


def plane_distances(points: npt.ArrayLike, normal: npt.ArrayLike, d_mm: float) -> FloatArray:
    """(N,) signed distances of (N, 3) points to the plane ``n . X = d_mm``, mm."""
    return np.asarray(points, dtype=np.float64) @ np.asarray(normal, dtype=np.float64) - d_mm


def fit_plane_ransac(
    points: npt.ArrayLike,
    *,
    threshold_mm: float = 0.5,
    iterations: int = 500,
    seed: int = 0,
) -> PlaneFit:
    """Robust plane: RANSAC on 3-point samples, then least squares on the inliers.

    Args:
        points: (N, 3) points, mm, N >= 3.
        threshold_mm: a point within this distance of a candidate plane is an inlier.
        iterations: number of random 3-point samples.
        seed: seed of the sampler (the fit is deterministic for a seed).

    Returns:
        The :class:`PlaneFit` of the least-squares plane through the largest
        consensus set (re-selected once with the refined plane).
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 3:
        raise ValueError(f"a plane needs (N >= 3, 3) points, got shape {pts.shape}")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, pts.shape[0], size=(iterations, 3))
    a, b, c = pts[idx[:, 0]], pts[idx[:, 1]], pts[idx[:, 2]]
    normals = np.cross(b - a, c - a)
    length = np.linalg.norm(normals, axis=1)
    good = length > 1e-12
    if not good.any():
        raise ValueError("the points lie on one line: no plane through them")
    normals = normals[good] / length[good, None]
    offsets = np.einsum("ij,ij->i", normals, a[good])
    best, best_count = np.zeros(pts.shape[0], dtype=bool), -1
    for start in range(0, normals.shape[0], 64):  # (64, N) distances at a time
        dist = np.abs(normals[start:start + 64] @ pts.T - offsets[start:start + 64, None])
        counts = (dist <= threshold_mm).sum(axis=1)
        k = int(np.argmax(counts))
        if counts[k] > best_count:
            best_count, best = int(counts[k]), dist[k] <= threshold_mm
    n, d = fit_plane_lsq(pts[best])
    inliers = np.abs(plane_distances(pts, n, d)) <= threshold_mm
    if inliers.sum() >= 3:
        n, d = fit_plane_lsq(pts[inliers])
    else:
        inliers = best
    sigma = float(np.sqrt(np.mean(plane_distances(pts[inliers], n, d) ** 2)))
    return PlaneFit(normal=n, d_mm=d, sigma_mm=sigma, inliers=inliers)


def intersect_rays_plane(
    rays: npt.ArrayLike, normal: npt.ArrayLike, d_mm: float
) -> FloatArray:
    """Where rays from the origin meet a plane.

    Args:
        rays: (N, 3) ray directions from the frame's origin (any length).
        normal, d_mm: the plane ``n . X = d_mm``.

    Returns:
        (N, 3) points, mm; NaN where a ray is parallel to the plane or meets it
        behind the origin.
    """
    r = np.asarray(rays, dtype=np.float64)
    denom = r @ np.asarray(normal, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = d_mm / denom
    s = np.where((np.abs(denom) > 1e-12) & (s > 0), s, np.nan)
    return s[:, None] * r


@dataclass(frozen=True)
class LineFit:
    """Positions against a parameter: ``X(s) = origin + s * velocity``.

    Attributes:
        direction: (3,) unit direction of ``velocity``.
        speed: ``|velocity|``, mm of X per unit of s (1.0 for a true mm stage).
        rms_mm: RMS distance of the positions from the fitted line, mm.
    """

    direction: FloatArray
    speed: float
    rms_mm: float


def fit_motion(groups: list[tuple[FloatArray, FloatArray]]) -> LineFit:
    """One common velocity of several point series against their parameter.

    Each group is ``(positions (M, 3), s (M,))``, e.g. the origins of one board at
    its stage positions; each group has its own start, all share the velocity
    (least squares over the groups' centred values).

    Raises:
        ValueError: no group has two different values of s.
    """
    xs, ss = [], []
    for positions, s in groups:
        p = np.asarray(positions, dtype=np.float64)
        t = np.asarray(s, dtype=np.float64)
        xs.append(p - p.mean(axis=0))
        ss.append(t - t.mean())
    x, s = np.concatenate(xs), np.concatenate(ss)
    if float(s @ s) <= 1e-12:
        raise ValueError("the motion needs two different stage positions of one placement")
    velocity = (s @ x) / float(s @ s)
    speed = float(np.linalg.norm(velocity))
    if speed <= 1e-12:
        raise ValueError("the board did not move between its stage positions")
    residual = x - s[:, None] * velocity[None, :]
    return LineFit(direction=velocity / speed, speed=speed,
                   rms_mm=float(np.sqrt(np.mean(np.sum(residual**2, axis=1)))))
