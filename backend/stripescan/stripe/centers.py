"""Sub-pixel stripe centres, one per usable column (paper sec. 6.2, 6.4).

A column gives a centre when its peak reaches ``theta_g`` and its width C_v is
at most ``theta_w`` = 25 px (wider profiles are extremely over-exposed and give
no point). Two methods:

- ``"gravity"``: the gray gravity method on the 31-pixel window of the paper.
  The gray above a threshold ``b + 0.1 (peak - b)`` is weighted, ``b`` being the
  window's dark level (the darker of its two 3-pixel ends): without it the
  dark offset pulls every centre towards the integer peak and the read noise
  of 31 samples at up to 15 px lever arm dominates the error.
- ``"steger"``: Steger's method (IEEE PAMI 1998): the Hessian of the
  Gaussian-smoothed image at the peak gives the stripe's normal ``n`` and the
  sub-pixel extremum along it, ``t = -(n . grad) / (n^T Hess n)``; the centre
  row is where the stripe's tangent through that point meets the column.
  Within the kernel radius of the left and right image borders it uses the
  column's profile alone (the normal taken along the column).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from stripescan.stripe.bpnn import BpnnModel, default_model
from stripescan.stripe.profiles import THETA_G, Profiles, extract_profiles

THETA_W_PX = 25.0
"""Maximum width C_v of a profile that gives a centre, px (paper sec. 6.2)."""

CenterMethod = Literal["gravity", "steger"]

_GRAVITY_FRACTION = 0.1


@dataclass(frozen=True)
class Centers:
    """Stripe centres of one frame.

    Attributes:
        columns: (N,) int64 image column of each centre.
        rows: (N,) float64 sub-pixel row of the stripe centre in that column.
        widths: (N,) float64 BPNN width C_v of those columns, px.
        method: "gravity" or "steger".
        sampled: columns examined at the sampling interval.
        dark: sampled columns below theta_g (under-exposed, shadow or self-block).
        too_wide: effective columns skipped because C_v > theta_w.
    """

    columns: npt.NDArray[np.int64]
    rows: npt.NDArray[np.float64]
    widths: npt.NDArray[np.float64]
    method: CenterMethod
    sampled: int
    dark: int
    too_wide: int

    @property
    def count(self) -> int:
        """N, the number of centres."""
        return int(self.columns.size)


def gravity_rows(profiles: Profiles) -> npt.NDArray[np.float64]:
    """Gray gravity centre of each profile's 31-pixel window, image rows.

    Args:
        profiles: V effective profiles.

    Returns:
        (V,) float64 sub-pixel rows.
    """
    win = profiles.windows.astype(np.float32)
    if win.shape[0] == 0:
        return np.zeros(0)
    h = profiles.half_window
    dark = np.minimum(win[:, :3].mean(axis=1), win[:, -3:].mean(axis=1))
    peak = profiles.peak_gray.astype(np.float32)
    threshold = dark + np.float32(_GRAVITY_FRACTION) * (peak - dark)
    weight = win - threshold[:, None]
    np.maximum(weight, 0.0, out=weight)
    offsets = np.arange(-h, h + 1, dtype=np.float32)
    total = weight.sum(axis=1)
    moment = weight @ offsets
    shift = moment / np.maximum(total, np.float32(1e-6))
    return profiles.peak_rows + shift.astype(np.float64)


@dataclass(frozen=True)
class _GaussKernels:
    """1-D sampled Gaussian kernels of Steger's method, 2r+1 taps each.

    Attributes:
        radius: r = ceil(3 sigma), px.
        smooth: (2r+1,) float64 Gaussian, unit sum.
        d1: (2r+1,) its first derivative.
        d2: (2r+1,) its second derivative, zero mean (a flat image has no curvature).
        impulse: (2r+1,) unit impulse at the centre tap (no smoothing across).
        pairs: (row kernel, column kernel) of the smoothed derivatives "r", "c",
            "rr", "cc" and "rc" of a patch (odd kernels reversed: patch values
            I(r + i, c + j) are weighted by k_row(-i) k_col(-j)).
    """

    radius: int
    smooth: npt.NDArray[np.float64]
    d1: npt.NDArray[np.float64]
    d2: npt.NDArray[np.float64]
    impulse: npt.NDArray[np.float64]
    pairs: dict[str, tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]]


def _gauss_kernels(sigma_px: float) -> _GaussKernels:
    """The Gaussian derivative kernels at scale ``sigma_px`` (px)."""
    radius = int(np.ceil(3.0 * sigma_px))
    t = np.arange(-radius, radius + 1, dtype=np.float64)
    g = np.exp(-0.5 * (t / sigma_px) ** 2)
    g /= g.sum()
    g1 = -t / sigma_px**2 * g
    g2 = (t * t / sigma_px**4 - 1.0 / sigma_px**2) * g
    g2 -= g2.mean()
    impulse = np.zeros_like(t)
    impulse[radius] = 1.0
    pairs = {"r": (-g1, g), "c": (g, -g1), "rr": (g2, g), "cc": (g, g2), "rc": (-g1, -g1)}
    return _GaussKernels(radius=radius, smooth=g, d1=g1, d2=g2, impulse=impulse, pairs=pairs)


def _hessian_fit(patch: npt.NDArray[np.float32], kernels: _GaussKernels) -> tuple[
        npt.NDArray[np.float64], ...]:
    """The line's normal and derivatives along it from the 2-D Hessian of each patch.

    The normal is the eigenvector of the Hessian's most negative eigenvalue.

    Args:
        patch: (V, 2r+1, 2r+1) neighbourhoods centred on the evaluation pixels.
        kernels: the Gaussian kernels.

    Returns:
        (V,) float64 arrays: nr (the normal's row component), lam (that
        eigenvalue), curv (second derivative along the normal) and grad_n
        (first derivative along the normal).
    """
    d = {k: np.einsum("vij,i,j->v", patch, kr, kc) for k, (kr, kc) in kernels.pairs.items()}
    hrr, hcc, hrc = d["rr"], d["cc"], d["rc"]
    half_diff = 0.5 * (hrr - hcc)
    root = np.sqrt(half_diff**2 + hrc**2)
    lam = 0.5 * (hrr + hcc) - root
    nr, nc = hrc, lam - hrr  # (H - lam I) n = 0, first row
    alt = np.abs(nr) + np.abs(nc) < 1e-12
    nr = np.where(alt, lam - hcc, nr)
    nc = np.where(alt, hrc, nc)
    norm = np.hypot(nr, nc)
    norm[norm == 0] = 1.0
    nr, nc = nr / norm, nc / norm
    curv = nr * nr * hrr + 2.0 * nr * nc * hrc + nc * nc * hcc
    grad_n = nr * d["r"] + nc * d["c"]
    return nr, lam, curv, grad_n


def _row_offsets(patch: npt.NDArray[np.float32], edge: npt.NDArray[np.bool_],
                 kernels: _GaussKernels) -> npt.NDArray[np.float64]:
    """Row offset of the bright line's centre from each patch's centre pixel.

    The extremum along the normal, t = -(n . grad) / (n^T Hess n), moved along
    the stripe's tangent back onto the column: t / n_row. On ``edge`` patches the
    derivatives are taken along the column only (normal = the column).

    Args:
        patch: (V, 2r+1, 2r+1) neighbourhoods centred on the evaluation pixels.
        edge: (V,) bool, within the kernel radius of the left or right border.
        kernels: the Gaussian kernels.

    Returns:
        (V,) float64 offsets, px; inf where no bright line was found (not a
        maximum, or a normal too close to the row direction).
    """
    nr, lam, curv, grad_n = _hessian_fit(patch, kernels)
    if edge.any():
        p1 = patch[edge]
        r1 = np.einsum("vij,i,j->v", p1, -kernels.d1, kernels.impulse)
        rr1 = np.einsum("vij,i,j->v", p1, kernels.d2, kernels.impulse)
        nr[edge], lam[edge], curv[edge], grad_n[edge] = 1.0, rr1, rr1, r1
    safe = (lam < 0) & (curv < 0) & (np.abs(nr) > 0.2)
    tt = np.where(safe, -grad_n / np.where(curv < 0, curv, -1.0), 0.0)
    return np.where(safe, tt / np.where(np.abs(nr) > 0.2, nr, 1.0), np.inf)


def steger_rows(
    image: npt.NDArray[Any],
    columns: npt.NDArray[np.int64],
    peak_rows: npt.NDArray[np.int64],
    *,
    sigma_px: float,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    """Steger's sub-pixel line centre at each column (row where the line crosses it).

    Evaluated at the peak pixel; where the centre lies 0.5..1.5 px away, once
    more at the pixel it points to.

    Args:
        image: (H, W) gray image.
        columns: (V,) columns.
        peak_rows: (V,) integer rows to start from (the column peaks).
        sigma_px: scale of the Gaussian derivatives, px (>= the half-width of a
            flat top / sqrt 3).

    Returns:
        rows (V,) float64 and ok (V,) bool: a bright line's extremum was found
        within 1 px of the pixel it was evaluated at.
    """
    img = np.asarray(image, dtype=np.float32)
    kernels = _gauss_kernels(sigma_px)
    radius = kernels.radius
    centre = peak_rows.astype(np.int64).copy()
    rows = np.full(columns.size, np.nan)
    ok = np.zeros(columns.size, dtype=bool)
    # Within the kernel radius of the left or right border the 2-D neighbourhood
    # is cut off; there the profile alone is used (normal along the column).
    border = (columns < radius) | (columns > img.shape[1] - 1 - radius)
    todo = np.arange(columns.size)
    for pass_ in range(2):
        if todo.size == 0:
            break
        patch = _patches(img, columns[todo], centre[todo], radius)
        delta = _row_offsets(patch, border[todo], kernels)
        inside = np.abs(delta) <= (0.5 if pass_ == 0 else 1.0)  # x.5: either pixel will do
        done = todo[inside]
        rows[done] = centre[done] + delta[inside]
        ok[done] = True
        near = np.isfinite(delta) & ~inside & (np.abs(delta) <= 1.5)
        moved = todo[near]
        centre[moved] += np.round(delta[near]).astype(np.int64)
        todo = moved
    return rows, ok


def _patches(
    img: npt.NDArray[np.float32],
    columns: npt.NDArray[np.int64],
    rows: npt.NDArray[np.int64],
    radius: int,
) -> npt.NDArray[np.float32]:
    """(V, 2r+1, 2r+1) neighbourhoods of (rows, columns), the border replicated."""
    h, w = img.shape
    off = np.arange(-radius, radius + 1)
    rr = np.clip(rows[:, None] + off, 0, h - 1)
    cc = np.clip(columns[:, None] + off, 0, w - 1)
    return img[rr[:, :, None], cc[:, None, :]]


def extract_centers(
    image: npt.ArrayLike,
    *,
    method: CenterMethod = "gravity",
    theta_g: float = THETA_G,
    theta_w: float = THETA_W_PX,
    interval: int = 1,
    model: BpnnModel | None = None,
) -> Centers:
    """Sub-pixel stripe centre of each usable column of a frame.

    Args:
        image: (H, W) gray image, 0..255 scale, stripe across the columns.
        method: "gravity" (the paper's, fast) or "steger" (Hessian based).
        theta_g: minimum peak gray of an effective column, DN.
        theta_w: maximum width C_v (BPNN) of a column that gives a centre, px.
        interval: sampling interval, px (1: every column).
        model: BPNN weights for C_v; :func:`~stripescan.stripe.bpnn.default_model` when None.

    Returns:
        The :class:`Centers`.
    """
    img = np.asarray(image)
    profiles = extract_profiles(img, theta_g=theta_g, interval=interval)
    net = model if model is not None else default_model()
    widths = net.widths(profiles.windows, peak=profiles.peak_gray).astype(np.float64)
    keep = np.flatnonzero(widths <= theta_w)
    columns = profiles.columns[keep]
    if method == "gravity":
        rows = gravity_rows(profiles)[keep]
    elif method == "steger":
        # sigma >= w / sqrt(3) for a flat top of half-width w (Steger), and a flat
        # top is under a third of C_v: C_v / 10; no larger, as the bias on a
        # curved stripe grows with sigma^2.
        scale = float(np.median(widths[keep])) / 10.0 if keep.size else 1.0
        rows, ok = steger_rows(
            img, columns, profiles.peak_rows[keep], sigma_px=max(scale, 1.0)
        )
        keep, columns, rows = keep[ok], columns[ok], rows[ok]
    else:
        raise ValueError(f"unknown centre method {method!r}; expected 'gravity' or 'steger'")
    return Centers(
        columns=columns,
        rows=rows,
        widths=widths[keep],
        method=method,
        sampled=profiles.sampled,
        dark=profiles.sampled - profiles.columns.size,
        too_wide=int((widths > theta_w).sum()),
    )
