"""One column of a stripe image as a profiler shows it: its gray against row, and the
Gaussian fit and BPNN width of its 31-row window (paper sec. 3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from stripescan.stripe.bpnn import BpnnModel, default_model
from stripescan.stripe.gaussfit import column_background, gaussian_fit
from stripescan.stripe.profiles import HALF_WINDOW, THETA_G, check_image, extract_profiles

SATURATION_DN = 255
"""The gray of a saturated (clipped) 8-bit pixel."""


@dataclass(frozen=True)
class ColumnFit:
    """The stripe in one column.

    Attributes:
        window_rows: (first, last) image rows of the 31-row window, inclusive (rows
            outside the image are not fitted).
        peak_row: the window's central row (the peak, or the middle of a flat top).
        amplitude_dn: Gaussian amplitude A above the background, DN.
        centre_row: Gaussian centre mu, image rows (sub-pixel).
        sigma_px: Gaussian sigma, px.
        background_dn: the column's dark level subtracted first, DN.
        gf_width_px: C* = 6 sigma, px.
        bpnn_width_px: the BPNN width C_v of the window, px (eq. 2).
        converged: the Gauss-Newton iteration converged.
    """

    window_rows: tuple[int, int]
    peak_row: int
    amplitude_dn: float
    centre_row: float
    sigma_px: float
    background_dn: float
    gf_width_px: float
    bpnn_width_px: float
    converged: bool


@dataclass(frozen=True)
class CrossSection:
    """A column's profile.

    Attributes:
        column: the image column.
        intensities: (H,) uint8 its gray, row 0 first.
        peak_dn: its brightest gray, DN.
        saturated_rows: rows at :data:`SATURATION_DN`.
        fit: the stripe's fit, or None when the column has no stripe (peak under
            ``theta_g``).
    """

    column: int
    intensities: npt.NDArray[np.uint8]
    peak_dn: int
    saturated_rows: int
    fit: ColumnFit | None


def column_cross_section(image: npt.ArrayLike, column: int, *, theta_g: float = THETA_G,
                         model: BpnnModel | None = None) -> CrossSection:
    """The cross-section of ``column`` of an (H, W) uint8 stripe image.

    The window, background and fit are those the GF width of
    :func:`stripescan.stripe.measure_asw` uses for that column (``method="gf"``), and the
    BPNN width that of ``method="bpnn"``.

    Raises:
        ValueError: ``column`` outside the image.
    """
    img = check_image(image)
    width = img.shape[1]
    if not 0 <= column < width:
        raise ValueError(f"column {column} is outside the image (0..{width - 1})")
    values = np.ascontiguousarray(img[:, column]).astype(np.uint8)
    profiles = extract_profiles(img[:, column:column + 1], theta_g=theta_g)
    fit: ColumnFit | None = None
    if profiles.columns.size:
        cols = np.array([column], dtype=np.int64)
        gf = gaussian_fit(profiles.windows, background=column_background(img, cols),
                          valid=profiles.valid)
        net = model if model is not None else default_model()
        bpnn = net.widths(profiles.windows, peak=profiles.peak_gray)
        peak_row = int(profiles.peak_rows[0])
        first = peak_row - HALF_WINDOW
        fit = ColumnFit(
            window_rows=(max(first, 0), min(peak_row + HALF_WINDOW, img.shape[0] - 1)),
            peak_row=peak_row, amplitude_dn=float(gf.amplitude[0]),
            centre_row=float(first + gf.mu[0]), sigma_px=float(gf.sigma[0]),
            background_dn=float(gf.background[0]), gf_width_px=float(gf.width_px[0]),
            bpnn_width_px=float(bpnn[0]), converged=bool(gf.converged[0]))
    return CrossSection(column=int(column), intensities=values, peak_dn=int(values.max()),
                        saturated_rows=int(np.count_nonzero(values >= SATURATION_DN)), fit=fit)
