"""Fits the tools share: robust lines and planes, level crossings, circles
(docs/measure.md gives the maths).

Robust here means one least-squares fit, the points further than 3 standard
deviations of its residuals dropped, and a second fit on the rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from stripescan.measure.cloud import Array, MeasureError

REJECT_SIGMA = 3.0
"""Points further than this many residual deviations from a first fit are left out."""


@dataclass(frozen=True)
class Line:
    """v = a + b u, fitted to ``points`` samples."""

    a: float
    b: float
    points: int
    rms: float

    def __call__(self, u: npt.ArrayLike) -> Array:
        return self.a + self.b * np.asarray(u, dtype=np.float64)


@dataclass(frozen=True)
class Plane:
    """z = c0 + cx x + cy y, fitted to ``points`` points; ``residuals`` of those."""

    c0: float
    cx: float
    cy: float
    points: int
    residuals: Array

    def __call__(self, x: npt.ArrayLike, y: npt.ArrayLike) -> Array:
        return self.c0 + self.cx * np.asarray(x, np.float64) + self.cy * np.asarray(y, np.float64)


def _robust_lstsq(design: Array, target: Array) -> tuple[Array, npt.NDArray[np.bool_]]:
    coef = np.asarray(np.linalg.lstsq(design, target, rcond=None)[0], dtype=np.float64)
    res = target - design @ coef
    keep = np.abs(res) <= max(REJECT_SIGMA * float(res.std()), 1e-9)
    if keep.sum() >= design.shape[1] + 1 and not keep.all():
        coef = np.asarray(np.linalg.lstsq(design[keep], target[keep], rcond=None)[0],
                          dtype=np.float64)
    return coef, keep


def fit_line(u: npt.ArrayLike, v: npt.ArrayLike, *, what: str = "line",
             min_points: int = 3) -> Line:
    """The robust line v = a + b u through (N,) samples."""
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    if len(u) < min_points:
        raise MeasureError(f"{what}: {len(u)} points, too few (at least {min_points})")
    coef, keep = _robust_lstsq(np.stack([np.ones_like(u), u], axis=1), v)
    res = v[keep] - (coef[0] + coef[1] * u[keep])
    return Line(a=float(coef[0]), b=float(coef[1]), points=int(keep.sum()),
                rms=float(np.sqrt(np.mean(res**2))))


def fit_plane(points: Array, *, what: str = "plane", min_points: int = 10) -> Plane:
    """The robust plane z = c0 + cx x + cy y through (N, 3) points."""
    if len(points) < min_points:
        raise MeasureError(f"{what}: {len(points)} points, too few (at least {min_points})")
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    design = np.stack([np.ones_like(x), x, y], axis=1)
    coef, keep = _robust_lstsq(design, z)
    res = z[keep] - design[keep] @ coef
    return Plane(c0=float(coef[0]), cx=float(coef[1]), cy=float(coef[2]),
                 points=int(keep.sum()), residuals=res)


def crossings(s: Array, z: Array, level: float, *, gap_factor: float = 3.0) -> Array:
    """Where the (N,) profile z(s), sorted by s, crosses ``level``, mm: linear between
    the two samples either side. Across a hole in the samples (a step over
    ``gap_factor`` times the median spacing: a shadow) the crossing is put half a
    spacing beyond the sample on the high side, where the surface seen ends."""
    if len(s) < 2:
        return np.zeros(0)
    above = z >= level
    idx = np.nonzero(above[1:] != above[:-1])[0]
    ds = np.diff(s)
    pitch = float(np.median(ds)) if len(ds) else 0.0
    out = []
    for i in idx:
        s0, s1, z0, z1 = s[i], s[i + 1], z[i], z[i + 1]
        if s1 - s0 > gap_factor * pitch > 0:
            out.append(s0 + pitch / 2 if z0 >= level else s1 - pitch / 2)
        else:
            out.append(s0 + (level - z0) * (s1 - s0) / (z1 - z0))
    return np.asarray(out, dtype=np.float64)


MIN_CONTRAST_MM = 0.05
"""An edge needs heights that span at least this much (5th to 95th percentile)."""


def mid_level(z: Array, *, what: str = "the region") -> float:
    """Halfway between the 5th and 95th percentiles of the heights, mm.

    Raises:
        MeasureError: they span less than :data:`MIN_CONTRAST_MM`: no edge to find.
    """
    lo, hi = np.percentile(z, [5.0, 95.0])
    if hi - lo < MIN_CONTRAST_MM:
        raise MeasureError(f"no edge in {what}: its heights span {hi - lo:.3f} mm "
                           f"(5th to 95th percentile), less than {MIN_CONTRAST_MM} mm")
    return float((lo + hi) / 2)


def fit_circle(x: Array, y: Array, *, what: str = "circle",
               min_points: int = 6) -> tuple[float, float, float, int]:
    """(cx, cy, r, points used) of the least-squares circle through (N,) edge points:
    the algebraic (Kasa) fit, then Gauss-Newton on the geometric distances, the points
    over 3 deviations dropped before the last iterations."""
    if len(x) < min_points:
        raise MeasureError(f"{what}: {len(x)} edge points, too few (at least {min_points})")
    design = np.stack([x, y, np.ones_like(x)], axis=1)
    sol = np.linalg.lstsq(design, x**2 + y**2, rcond=None)[0]
    cx, cy = sol[0] / 2, sol[1] / 2
    r = float(np.sqrt(max(sol[2] + cx**2 + cy**2, 0.0)))
    keep = np.ones(len(x), dtype=bool)
    for it in range(8):
        dx, dy = x[keep] - cx, y[keep] - cy
        d = np.hypot(dx, dy)
        jac = np.stack([-dx / d, -dy / d, -np.ones_like(d)], axis=1)
        step = np.linalg.lstsq(jac, -(d - r), rcond=None)[0]
        cx, cy, r = cx + step[0], cy + step[1], r + step[2]
        if it == 2:
            res = np.hypot(x - cx, y - cy) - r
            keep = np.abs(res) <= REJECT_SIGMA * max(float(res[keep].std()), 1e-9)
            if keep.sum() < min_points:
                raise MeasureError(f"{what}: the edge points do not lie on a circle")
    return float(cx), float(cy), float(r), int(keep.sum())
