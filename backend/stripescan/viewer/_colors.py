"""Colour maps of the 3D view: pure functions from values to (N, 3) uint8 RGB.

The scales are fixed per run (the part's height range, the ASW band), so a
point keeps its colour while the cloud grows and only new points need sending.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from stripescan.control import DEFAULT_BAND_PX
from stripescan.runnames import RUN_PALETTE

FloatArray = npt.NDArray[np.float64]
Rgb = npt.NDArray[np.uint8]

# Viridis at nine evenly spaced stops (matplotlib's table, rounded to 8 bit).
_VIRIDIS = np.array(
    [
        [68, 1, 84],
        [71, 44, 122],
        [59, 81, 139],
        [44, 113, 142],
        [33, 144, 141],
        [39, 173, 129],
        [92, 200, 99],
        [170, 220, 50],
        [253, 231, 37],
    ],
    dtype=np.float64,
)

NARROW_RGB = (40, 70, 200)
"""Colour of a width far below the band (the legend's "narrow")."""
IN_BAND_RGB = (60, 200, 90)
"""Colour of the band's target (the legend's "in band")."""
WIDE_RGB = (220, 40, 40)
"""Colour of a width far above the band (the legend's "wide")."""

# Width map: narrow (blue) -> in band (green) -> wide (red). The band's edges sit at
# the 2nd and 4th stops, so every colour inside the band is a green.
_WIDTH_STOPS = np.array(
    [
        NARROW_RGB,  # far below the band
        [90, 170, 240],  # lower band edge
        IN_BAND_RGB,  # target
        [240, 200, 60],  # upper band edge
        WIDE_RGB,  # far above the band
    ],
    dtype=np.float64,
)

NO_VALUE_RGB = np.array([128, 128, 128], dtype=np.uint8)
"""Colour of points without a value (NaN), e.g. an unknown stripe width."""

def _lookup(t: FloatArray, stops: FloatArray) -> Rgb:
    """Piecewise-linear colour of t in [0, 1] over evenly spaced stops; NaN -> grey."""
    finite = np.isfinite(t)
    tc = np.clip(np.where(finite, t, 0.0), 0.0, 1.0) * (len(stops) - 1)
    i0 = np.minimum(np.floor(tc).astype(np.int64), len(stops) - 2)
    frac = (tc - i0)[:, None]
    rgb = stops[i0] * (1.0 - frac) + stops[i0 + 1] * frac
    out = np.rint(rgb).astype(np.uint8)
    out[~finite] = NO_VALUE_RGB
    return out


def height_colors(z_mm: npt.ArrayLike, *, z_range_mm: tuple[float, float]) -> Rgb:
    """Viridis colours of heights.

    Args:
        z_mm: (N,) heights, mm.
        z_range_mm: (low, high) heights mapped to the ends of the scale, mm.

    Returns:
        (N, 3) uint8 RGB.
    """
    z = np.asarray(z_mm, dtype=np.float64).reshape(-1)
    lo, hi = z_range_mm
    span = max(hi - lo, 1e-9)
    return _lookup((z - lo) / span, _VIRIDIS)


def width_colors(
    asw_px: npt.ArrayLike, *, band_px: tuple[float, float] = DEFAULT_BAND_PX
) -> Rgb:
    """Colours of stripe widths: blue below the band, greens inside, red above.

    Args:
        asw_px: (N,) widths, px; NaN for unknown.
        band_px: (low, high) the valid band, px (default: the paper's [8, 12]).

    Returns:
        (N, 3) uint8 RGB.
    """
    w = np.asarray(asw_px, dtype=np.float64).reshape(-1)
    lo, hi = band_px
    half = max(hi - lo, 1e-9) / 2.0
    # lo - half -> 0, lo -> 0.25, middle -> 0.5, hi -> 0.75, hi + half -> 1.
    t = 0.25 + (w - lo) / (2.0 * half) * 0.5
    return _lookup(t, _WIDTH_STOPS)


def run_color(index: int) -> tuple[int, int, int]:
    """The index-th distinct run colour (cycles after ten); a run's index is fixed by
    its id (:func:`stripescan.runnames.run_color_index`)."""
    return RUN_PALETTE[index % len(RUN_PALETTE)]
