"""Smoothness of an extracted centre line (paper sec. 6.2, Table 2).

The centre line is fitted by moving least squares (MLS): at each centre, a
quadratic in the column is fitted to the centres within ``radius_px`` columns,
weighted by a Wendland kernel ``(1 - d/R)^4 (4 d/R + 1)``; the residual is the
centre's distance from its local fit. AVR is the mean absolute residual and
RMSE the root mean square; a noisy (over- or under-exposed) line scores higher.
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


def mls_fit(
    columns: npt.ArrayLike,
    rows: npt.ArrayLike,
    *,
    radius_px: float = 15.0,
    degree: int = 2,
) -> FloatArray:
    """Moving least squares fit of a centre line, evaluated at its own columns.

    Args:
        columns: (N,) column of each centre, px.
        rows: (N,) centre row, px.
        radius_px: support radius of the weight kernel, columns.
        degree: degree of the local polynomial.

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
    order = np.argsort(x, kind="stable")
    xs, ys = x[order], y[order]
    k = degree + 1
    out = np.full(n, np.nan)
    chunk = 512  # bounds the (chunk, N) weight matrix
    for start in range(0, n, chunk):
        xi = xs[start : start + chunk]
        lo = np.searchsorted(xs, xi[0] - radius_px, side="left")
        hi = np.searchsorted(xs, xi[-1] + radius_px, side="right")
        u = (xs[None, lo:hi] - xi[:, None]) / radius_px  # (C, M) scaled offsets
        q = np.clip(1.0 - np.abs(u), 0.0, None)
        w = q**4 * (4.0 * np.abs(u) + 1.0)
        powers = u[:, :, None] ** np.arange(k)  # (C, M, k)
        normal = np.einsum("cm,cmi,cmj->cij", w, powers, powers)
        rhs = np.einsum("cm,cmi,m->ci", w, powers, ys[lo:hi])
        support = (w > 0).sum(axis=1)
        good = support >= degree + 2
        normal[~good] = np.eye(k)
        rhs[~good] = 0.0
        coef = np.linalg.solve(normal, rhs[..., None])[..., 0]
        val = coef[:, 0]  # the local polynomial at u = 0
        val[~good] = np.nan
        out[start : start + chunk] = val
    fitted[order] = out
    return fitted


def smoothness(
    columns: npt.ArrayLike,
    rows: npt.ArrayLike,
    *,
    radius_px: float = 15.0,
    degree: int = 2,
) -> Smoothness:
    """AVR and RMSE of a centre line about its moving least squares fit (Table 2).

    Args:
        columns: (N,) column of each centre, px.
        rows: (N,) sub-pixel centre row, px.
        radius_px: support radius of the MLS kernel, columns.
        degree: degree of the local polynomial.

    Returns:
        The :class:`Smoothness`; AVR and RMSE are NaN when no centre could be fitted.
    """
    y = np.asarray(rows, dtype=np.float64)
    fitted = mls_fit(columns, y, radius_px=radius_px, degree=degree)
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
