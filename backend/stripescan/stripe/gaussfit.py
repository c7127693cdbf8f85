"""Gaussian fitting (GF) of cross-section profiles: the reference width C* = 6 sigma.

The paper (sec. 3.2, eq. 4-8) fits ``I_p = A0 exp(-(p - mu0)^2 / (2 sigma0^2))``
by Gauss-Newton from a least-squares start. Its substitution
``a0 exp(a1 p^2 + a2 p + a3)`` carries the amplitude twice (``a0`` and
``exp(a3)``), so the 4 x 4 normal matrix ``J^T J`` of eq. 8 is singular and the
iteration is undefined. We fit the three independent parameters
``(A, mu, sigma)`` instead, which is the same model.

Dark level: a camera adds a black offset (2-5 DN) and dark signal to every
pixel. Fitted as part of the Gaussian it would pull the tails up and widen
sigma, and a free background term is ill-determined on a wide stripe whose
tails leave the 31-pixel window. So the background ``b`` of each column is
estimated outside the fit (:func:`column_background`: the median of the
column, where the stripe covers a few percent of the rows) and subtracted;
the model is ``I_p - b = A exp(-(p - mu)^2 / (2 sigma^2))``.

Saturation: clipped samples (255) stay in the fit, as in the paper's Fig. 3b:
the fitted Gaussian rises above the clipped top, its flanks follow the rising
and falling edges, and its sigma is wider than that of the unclipped core;
this is why the width grows with exposure beyond saturation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

_SIGMA_MIN_PX = 0.2
_SIGMA_MAX_PX = 20.0


@dataclass(frozen=True)
class GaussFit:
    """Gaussian fits of V profiles; positions are in window samples (0..P-1).

    Attributes:
        amplitude: (V,) A above the background, DN (above 255 for saturated profiles).
        mu: (V,) centre, window samples (sub-pixel; the window's middle is (P - 1) / 2).
        sigma: (V,) standard deviation, px.
        background: (V,) background subtracted before the fit, DN.
        sse: (V,) squared fitting error F of eq. 6 at the solution, DN^2.
        iterations: (V,) Gauss-Newton iterations used.
        converged: (V,) the change of F fell below the threshold before the cap.
    """

    amplitude: FloatArray
    mu: FloatArray
    sigma: FloatArray
    background: FloatArray
    sse: FloatArray
    iterations: npt.NDArray[np.int64]
    converged: npt.NDArray[np.bool_]

    @property
    def width_px(self) -> FloatArray:
        """(V,) reference width C* = 6 sigma, px (paper sec. 3.2)."""
        return 6.0 * self.sigma


def column_background(
    image: npt.NDArray[Any], columns: npt.NDArray[np.int64], *, row_step: int = 4
) -> FloatArray:
    """Dark level of each column: the median of every ``row_step``-th pixel, DN.

    Args:
        image: (H, W) gray image.
        columns: (V,) column indices.
        row_step: row subsampling of the median (the stripe covers few rows).

    Returns:
        (V,) float64 background, DN.
    """
    if columns.size == 0:
        return np.zeros(0)
    return np.median(image[::row_step, columns].astype(np.float32), axis=0).astype(np.float64)


def initial_fit(
    profiles: FloatArray, weights: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Starting coefficients alpha(0) by least squares on the log of the profile (eq. 4-5).

    ``ln y = c0 + c1 p + c2 p^2`` is solved per profile, weighted by ``y^2``
    (Guo's weighting, which keeps the noisy low tail from dominating), on the
    samples above 5% of the profile's maximum. Profiles for which the parabola
    does not open downwards, or whose sigma is off the half-maximum width by
    more than a factor 2 (a flat, saturated top), start from their moments instead.

    Args:
        profiles: (V, P) background-subtracted gray, DN.
        weights: (V, P) 1 for samples to use, 0 for samples outside the image.

    Returns:
        amplitude (V,) DN, mu (V,) samples, sigma (V,) px.
    """
    v, p_len = profiles.shape
    p = np.arange(p_len, dtype=np.float64) - (p_len - 1) / 2.0
    peak = np.max(profiles * weights, axis=1)
    use = (profiles > np.maximum(0.05 * peak, 1.0)[:, None]) & (weights > 0)
    y = np.where(use, profiles, 1.0)
    w = np.where(use, y * y, 0.0)
    log_y = np.log(y)
    basis = np.stack([np.ones_like(p), p, p * p], axis=1)  # (P, 3)
    normal = np.einsum("vp,pi,pj->vij", w, basis, basis)
    rhs = np.einsum("vp,pi,vp->vi", w, basis, log_y)
    enough = use.sum(axis=1) >= 3
    normal[~enough] = np.eye(3)
    rhs[~enough] = 0.0
    coef = _solve(normal, rhs)
    c0, c1, c2 = coef[:, 0], coef[:, 1], coef[:, 2]
    good = enough & (c2 < -1e-6)
    c2_safe = np.where(good, c2, -1.0)
    sigma = np.sqrt(-0.5 / c2_safe)
    mu = -c1 / (2.0 * c2_safe)
    amp = np.exp(np.clip(c0 - c1 * c1 / (4.0 * c2_safe), -50.0, 50.0))
    # Half-maximum width, a robust check on the log fit (a flat saturated top
    # makes the parabola nearly flat and sigma far too wide).
    half = (profiles * weights) > 0.5 * peak[:, None]
    sigma_hm = np.maximum(half.sum(axis=1), 1) / 2.3548
    good &= (np.abs(mu) < p_len / 2.0) & (sigma < 2.0 * sigma_hm) & (sigma > 0.5 * sigma_hm)
    if not good.all():  # moments of the positive part
        pos = np.clip(profiles, 0.0, None) * weights
        total = np.maximum(pos.sum(axis=1), 1e-9)
        m_mu = (pos * p).sum(axis=1) / total
        m_var = (pos * (p - m_mu[:, None]) ** 2).sum(axis=1) / total
        bad = ~good
        mu[bad] = m_mu[bad]
        sigma[bad] = np.minimum(np.sqrt(np.maximum(m_var[bad], 0.25)), sigma_hm[bad])
        amp[bad] = np.maximum(peak[bad], 1.0)
    sigma = np.clip(sigma, _SIGMA_MIN_PX, _SIGMA_MAX_PX)
    return amp, mu + (p_len - 1) / 2.0, sigma


def gaussian_fit(
    windows: npt.ArrayLike,
    *,
    background: npt.ArrayLike = 0.0,
    valid: npt.ArrayLike | None = None,
    max_iter: int = 30,
    tol: float = 1e-6,
) -> GaussFit:
    """Batched Gauss-Newton Gaussian fit of V profiles at once (eq. 4-8).

    Each iteration solves all V 3 x 3 normal equations ``(J^T J) d = J^T eps``
    in one call (eq. 8); a step that raises the squared error F (eq. 6) is
    halved until it does not (damped Gauss-Newton), which keeps the iteration
    stable from poor starts without changing its fixed point. A profile stops
    when F changes by less than ``tol * max(F, 1)`` or at ``max_iter``.

    Args:
        windows: (V, P) gray, DN (P = 31 for the paper's window).
        background: scalar or (V,) dark level subtracted first, DN.
        valid: (V, P) bool, samples to fit (False: outside the image); all by default.
        max_iter: iteration cap.
        tol: relative threshold on the change of F.

    Returns:
        The :class:`GaussFit`; ``width_px`` is C* = 6 sigma.
    """
    win = np.asarray(windows, dtype=np.float64)
    if win.ndim != 2:
        raise ValueError(f"expected (V, P) profiles, got shape {win.shape}")
    v, p_len = win.shape
    bg = np.broadcast_to(np.asarray(background, dtype=np.float64), (v,)).copy()
    weights = (
        np.ones((v, p_len)) if valid is None else np.asarray(valid, dtype=np.float64)
    )
    y = (win - bg[:, None]) * weights
    p = np.arange(p_len, dtype=np.float64)
    amp, mu, sigma = initial_fit(y, weights)
    sse = _sse(y, weights, p, amp, mu, sigma)
    iterations = np.zeros(v, dtype=np.int64)
    converged = np.zeros(v, dtype=bool)
    active = np.arange(v)
    for _ in range(max_iter):
        if active.size == 0:
            break
        ya, wa = y[active], weights[active]
        a, m, s = amp[active], mu[active], sigma[active]
        d = p - m[:, None]
        e = np.exp(-0.5 * (d / s[:, None]) ** 2)
        resid = (ya - a[:, None] * e) * wa  # eps of eq. 5, sign flipped: J below is of the model
        jac = np.stack(
            [e, a[:, None] * e * d / s[:, None] ** 2, a[:, None] * e * d * d / s[:, None] ** 3],
            axis=2,
        ) * wa[:, :, None]
        normal = np.einsum("vpi,vpj->vij", jac, jac)
        rhs = np.einsum("vpi,vp->vi", jac, resid)
        step = _solve(normal + 1e-12 * np.eye(3), rhs)
        old = sse[active]
        scale = np.ones(active.size)
        pending = np.ones(active.size, dtype=bool)
        new_a, new_m, new_s, new_f = a.copy(), m.copy(), s.copy(), old.copy()
        for _halving in range(8):
            idx = np.flatnonzero(pending)
            if idx.size == 0:
                break
            ta = a[idx] + scale[idx] * step[idx, 0]
            tm = m[idx] + scale[idx] * step[idx, 1]
            ts = s[idx] + scale[idx] * step[idx, 2]
            feasible = (
                (ta > 0)
                & (ts >= _SIGMA_MIN_PX)
                & (ts <= _SIGMA_MAX_PX)
                & (tm > -p_len / 2.0)
                & (tm < 1.5 * p_len)
            )
            ts = np.clip(ts, _SIGMA_MIN_PX, _SIGMA_MAX_PX)
            tf = _sse(ya[idx], wa[idx], p, ta, tm, ts)
            ok = feasible & (tf <= old[idx])
            acc = idx[ok]
            new_a[acc], new_m[acc], new_s[acc], new_f[acc] = ta[ok], tm[ok], ts[ok], tf[ok]
            pending[acc] = False
            scale[idx[~ok]] *= 0.5
        amp[active], mu[active], sigma[active], sse[active] = new_a, new_m, new_s, new_f
        iterations[active] += 1
        done = np.abs(old - new_f) <= tol * np.maximum(new_f, 1.0)
        converged[active[done]] = True
        active = active[~done]
    return GaussFit(
        amplitude=amp,
        mu=mu,
        sigma=sigma,
        background=bg,
        sse=sse,
        iterations=iterations,
        converged=converged,
    )


def _sse(
    y: FloatArray, w: FloatArray, p: FloatArray, a: FloatArray, m: FloatArray, s: FloatArray
) -> FloatArray:
    """Squared fitting error F (eq. 6) of each profile."""
    model = a[:, None] * np.exp(-0.5 * ((p - m[:, None]) / s[:, None]) ** 2)
    return np.sum(((y - model) * w) ** 2, axis=1)


def _solve(normal: FloatArray, rhs: FloatArray) -> FloatArray:
    """Solve V small systems ``normal @ x = rhs``; singular ones give x = 0."""
    if normal.shape[0] == 0:
        return np.zeros_like(rhs)
    try:
        return np.asarray(np.linalg.solve(normal, rhs[..., None])[..., 0], dtype=np.float64)
    except np.linalg.LinAlgError:
        out = np.zeros_like(rhs)
        det = np.linalg.det(normal)
        ok = np.abs(det) > 1e-300
        if ok.any():
            out[ok] = np.linalg.solve(normal[ok], rhs[ok][..., None])[..., 0]
        return out
