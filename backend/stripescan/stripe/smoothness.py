"""Smoothness of an extracted centre line (paper sec. 6.2, Table 2).

The centre line is fitted by moving least squares (MLS): at each centre, a
quadratic in the column is fitted to the centres within ``radius_px`` columns
of the same segment, weighted by a Wendland kernel ``(1 - d/R)^4 (4 d/R + 1)``;
the residual is the centre's distance from its local fit. The line is cut
into segments where it jumps (a step of the part, a shadow edge): a gap of
more than ``max_gap_px`` columns or a row step of more than ``max_jump_px``
between neighbouring centres, so that a true step of the surface does not
count as noise. AVR is the mean absolute residual and RMSE the root mean
square; a noisy (over- or under-exposed) line scores higher.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Smoothness:
    """Residuals of a centre line from its moving least squares fit.

    Attributes:
        avr_px: mean absolute residual (the paper's AVR), px.
        rmse_px: root mean square residual, px.
        residuals_px: (N,) centre row minus fitted row, px (NaN where the
            neighbourhood held fewer than 4 centres).
        fitted_rows: (N,) the MLS fit at each centre's column, px.
        count: centres that entered AVR and RMSE.
    """

    avr_px: float
    rmse_px: float
    residuals_px: FloatArray
    fitted_rows: FloatArray
    count: int


def segment_ids(
    columns: npt.ArrayLike,
    rows: npt.ArrayLike,
    *,
    max_gap_px: float = 5.0,
    max_jump_px: float = 3.0,
) -> npt.NDArray[np.int64]:
    """Segment number of each centre; a new segment starts at a gap or a jump.

    Args:
        columns: (N,) column of each centre, px (any order).
        rows: (N,) centre row, px.
        max_gap_px: largest column gap inside a segment.
        max_jump_px: largest row step between neighbouring centres inside a segment.

    Returns:
        (N,) int64 segment ids, increasing with the column.
    """
    x = np.asarray(columns, dtype=np.float64)
    y = np.asarray(rows, dtype=np.float64)
    order = np.argsort(x, kind="stable")
    xs, ys = x[order], y[order]
    cut = (np.diff(xs) > max_gap_px) | (np.abs(np.diff(ys)) > max_jump_px)
    ids = np.empty(x.size, dtype=np.int64)
    ids[order] = np.concatenate([[0], np.cumsum(cut)]) if x.size else np.zeros(0, np.int64)
    return ids


def mls_fit(
    columns: npt.ArrayLike,
    rows: npt.ArrayLike,
    *,
    radius_px: float = 15.0,
    degree: int = 2,
    segments: npt.ArrayLike | None = None,
) -> FloatArray:
    """Moving least squares fit of a centre line, evaluated at its own columns.

    Args:
        columns: (N,) column of each centre, px.
        rows: (N,) centre row, px.
        radius_px: support radius of the weight kernel, columns.
        degree: degree of the local polynomial.
        segments: (N,) segment id of each centre; only centres of the same
            segment enter a local fit (one segment by default).

    Returns:
        (N,) float64 fitted rows; NaN where fewer than ``degree + 2`` centres
        lie inside the support.
    """
    x = np.asarray(columns, dtype=np.float64)
    y = np.asarray(rows, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"columns and rows must be equal (N,) arrays, got {x.shape}, {y.shape}")
    if radius_px <= 0:
        raise ValueError(f"radius_px must be > 0, got {radius_px}")
    n = x.size
    fitted = np.full(n, np.nan)
    if n == 0:
        return fitted
    seg = np.zeros(n, np.int64) if segments is None else np.asarray(segments, np.int64)
    order = np.argsort(x, kind="stable")
    xs, ys, ss = x[order], y[order], seg[order]
    k = degree + 1
    # Neighbours within the support are at most `span` places away in sorted order:
    # gather them as (N, 2 span + 1) windows and accumulate the local normal
    # equations from weighted power sums (O(N span k^2), no dense N x N matrix).
    lo = np.searchsorted(xs, xs - radius_px, side="left")
    hi = np.searchsorted(xs, xs + radius_px, side="right")
    span = int(max((np.arange(n) - lo).max(), (hi - 1 - np.arange(n)).max()))
    offs = np.arange(-span, span + 1)
    idx = np.arange(n)[:, None] + offs[None, :]
    inside = (idx >= 0) & (idx < n)
    idx = np.clip(idx, 0, n - 1)
    u = (xs[idx] - xs[:, None]) / radius_px
    q = np.clip(1.0 - np.abs(u), 0.0, None)
    w = q**4 * (4.0 * np.abs(u) + 1.0) * inside * (ss[idx] == ss[:, None])
    upow = np.ones_like(u)
    moments = []  # sum w u^p, p = 0 .. 2 degree
    rhs = np.empty((n, k))
    for p in range(2 * k - 1):
        moments.append((w * upow).sum(axis=1))
        if p < k:
            rhs[:, p] = (w * upow * ys[idx]).sum(axis=1)
        upow = upow * u
    normal = np.empty((n, k, k))
    for i in range(k):
        for j in range(k):
            normal[:, i, j] = moments[i + j]
    support = (w > 0).sum(axis=1)
    good = support >= degree + 2
    normal[~good] = np.eye(k)
    rhs[~good] = 0.0
    coef = np.linalg.solve(normal, rhs[..., None])[..., 0]
    out = coef[:, 0]  # the local polynomial at u = 0
    out[~good] = np.nan
    fitted[order] = out
    return fitted


def smoothness(
    columns: npt.ArrayLike,
    rows: npt.ArrayLike,
    *,
    radius_px: float = 15.0,
    degree: int = 2,
    max_gap_px: float = 5.0,
    max_jump_px: float = 3.0,
) -> Smoothness:
    """AVR and RMSE of a centre line about its moving least squares fit (Table 2).

    Args:
        columns: (N,) column of each centre, px.
        rows: (N,) sub-pixel centre row, px.
        radius_px: support radius of the MLS kernel, columns.
        degree: degree of the local polynomial.
        max_gap_px, max_jump_px: where the line is cut into segments (see
            :func:`segment_ids`).

    Returns:
        The :class:`Smoothness`; AVR and RMSE are NaN when no centre could be fitted.
    """
    y = np.asarray(rows, dtype=np.float64)
    seg = segment_ids(columns, y, max_gap_px=max_gap_px, max_jump_px=max_jump_px)
    fitted = mls_fit(columns, y, radius_px=radius_px, degree=degree, segments=seg)
    resid = y - fitted
    ok = np.isfinite(resid)
    count = int(ok.sum())
    if count == 0:
        return Smoothness(float("nan"), float("nan"), resid, fitted, 0)
    r = resid[ok]
    return Smoothness(
        avr_px=float(np.mean(np.abs(r))),
        rmse_px=float(np.sqrt(np.mean(r * r))),
        residuals_px=resid,
        fitted_rows=fitted,
        count=count,
    )
