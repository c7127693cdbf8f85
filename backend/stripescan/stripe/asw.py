"""Average stripe width (ASW) of a frame (paper sec. 3, eq. 3)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from stripescan.stripe.bpnn import BpnnModel, default_model
from stripescan.stripe.gaussfit import column_background, gaussian_fit
from stripescan.stripe.profiles import HALF_WINDOW, THETA_G, Profiles, check_image, extract_profiles

WidthMethod = Literal["bpnn", "gf"]


@dataclass(frozen=True)
class AswResult:
    """ASW of one frame and the widths it averages.

    Attributes:
        asw: mean width C_avr of the effective columns, px (eq. 3); None when
            no column is effective.
        widths: (V,) float64 width C_v of each effective column, px.
        columns: (V,) int64 their image columns (whatever the interval).
        method: "bpnn" or "gf".
        interval: sampling interval, px.
        theta_g: effectiveness threshold used, DN.
        sampled: columns examined.
        edge_columns: effective columns whose 31-px window crosses the image edge.
        reason: why ``asw`` is None, else None.
    """

    asw: float | None
    widths: npt.NDArray[np.float64]
    columns: npt.NDArray[np.int64]
    method: WidthMethod
    interval: int
    theta_g: float
    sampled: int
    edge_columns: int
    reason: str | None = None

    @property
    def effective_columns(self) -> int:
        """V, the number of effective columns."""
        return int(self.columns.size)


def profile_widths(
    profiles: Profiles,
    image: npt.NDArray[Any],
    *,
    method: WidthMethod = "bpnn",
    model: BpnnModel | None = None,
) -> npt.NDArray[np.float64]:
    """Width of each effective profile, px: BPNN C_v (eq. 2) or GF C* = 6 sigma.

    Args:
        profiles: the frame's effective profiles.
        image: (H, W) the frame they come from (GF reads its background there).
        method: "bpnn" or "gf".
        model: BPNN weights; :func:`~stripescan.stripe.bpnn.default_model` when None.

    Returns:
        (V,) float64 widths, px.
    """
    if method == "bpnn":
        net = model if model is not None else default_model()
        return net.widths(profiles.windows, peak=profiles.peak_gray).astype(np.float64)
    if method == "gf":
        background = column_background(image, profiles.columns)
        fit = gaussian_fit(profiles.windows, background=background, valid=profiles.valid)
        return fit.width_px
    raise ValueError(f"unknown width method {method!r}; expected 'bpnn' or 'gf'")


def measure_asw(
    image: npt.ArrayLike,
    *,
    method: WidthMethod = "bpnn",
    interval: int = 1,
    theta_g: float = THETA_G,
    model: BpnnModel | None = None,
) -> AswResult:
    """ASW of a stripe image: the mean width over effective columns (eq. 3).

    Args:
        image: (H, W) gray image, 0..255 scale, stripe across the columns.
        method: "bpnn" (real time) or "gf" (the Gaussian-fit reference).
        interval: sampling interval, px (the paper controls at 10).
        theta_g: minimum peak gray of an effective column, DN.
        model: BPNN weights; :func:`~stripescan.stripe.bpnn.default_model` when None.

    Returns:
        The :class:`AswResult`; ``asw`` is None with a ``reason`` when no column
        reaches ``theta_g``.
    """
    img = np.asarray(image)
    profiles = extract_profiles(img, theta_g=theta_g, interval=interval)
    widths = profile_widths(profiles, img, method=method, model=model)
    reason = None
    asw: float | None = None
    if widths.size:
        asw = float(widths.mean())
    else:
        reason = (
            f"no effective column: the brightest pixel of all {profiles.sampled} "
            f"sampled columns is below theta_g = {theta_g:g}"
        )
    return AswResult(
        asw=asw,
        widths=widths,
        columns=profiles.columns,
        method=method,
        interval=interval,
        theta_g=float(theta_g),
        sampled=profiles.sampled,
        edge_columns=int(profiles.edge.sum()),
        reason=reason,
    )


WIDE_MAX_HALF_WINDOW = 120
"""Largest half window of :func:`measure_wide_asw`, px (a 241-pixel window)."""


def measure_wide_asw(
    image: npt.ArrayLike,
    *,
    interval: int = 10,
    theta_g: float = THETA_G,
    max_half_window: int = WIDE_MAX_HALF_WINDOW,
) -> AswResult:
    """ASW of an over-exposed frame: GF on a window that holds the whole stripe.

    The paper's 31-pixel window, and with it the BPNN's output (at most n = 31 px),
    stop measuring a stripe once it is wider than the window: at ten times the
    right exposure every column reads about 31 px. GF needs no window of fixed
    size: here each sampled column's window is widened to hold the lit extent of
    the widest column (first to last pixel >= ``theta_g``) with 8 px to spare
    each side, from 31 up to ``2 * max_half_window + 1`` pixels, so the fitted
    width C* = 6 sigma keeps growing with the exposure as below 31 px
    (docs/control.md), up to GF's bound of 6 x 20 px. Saturated samples stay in
    the fit as in :func:`stripescan.stripe.gaussian_fit` (paper Fig. 3b). It
    costs a GF of the sampled columns (2-10 ms), so the scan loop calls it only
    for frames whose ASW is too wide to trust.

    Returns:
        An :class:`AswResult` with ``method`` "gf"; ``asw`` None when no column
        is effective.
    """
    img = check_image(image)
    if max_half_window < HALF_WINDOW:
        raise ValueError(f"max_half_window must be at least the paper's {HALF_WINDOW} px, "
                         f"got {max_half_window}")
    lit = img[:, ::interval] >= theta_g
    any_lit = lit.any(axis=0)
    half = HALF_WINDOW
    if any_lit.any():
        first = np.argmax(lit, axis=0)
        last = lit.shape[0] - 1 - np.argmax(lit[::-1], axis=0)
        # The widest column sets every window: a window cut short misjudges its
        # column, a wider one costs time only (GF hardly moves for a far glint).
        extent = int((last - first + 1)[any_lit].max())
        half = int(np.clip(extent + 8, HALF_WINDOW, max_half_window))
    profiles = extract_profiles(img, theta_g=theta_g, interval=interval, half_window=half)
    widths = profile_widths(profiles, img, method="gf")
    asw = float(widths.mean()) if widths.size else None
    return AswResult(
        asw=asw, widths=widths, columns=profiles.columns, method="gf", interval=interval,
        theta_g=float(theta_g), sampled=profiles.sampled,
        edge_columns=int(np.count_nonzero(profiles.edge)),
        reason=None if asw is not None else f"no effective column: no sampled column reaches "
                                            f"theta_g = {theta_g:g}",
    )
