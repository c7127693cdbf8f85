"""A column's cross-section against a synthetic Gaussian of known parameters."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.stripe.crosssection import column_cross_section


def _image(a: float, mu: float, sigma: float, background: float) -> np.ndarray:
    rows = np.arange(960, dtype=np.float64)[:, None]
    col = background + a * np.exp(-0.5 * ((rows - mu) / sigma) ** 2)
    return np.clip(np.rint(np.repeat(col, 1280, axis=1)), 0, 255).astype(np.uint8)


def test_a_synthetic_gaussian_column_gives_back_its_parameters() -> None:
    image = _image(180.0, 400.3, 2.5, 4.0)
    cs = column_cross_section(image, 700)
    assert cs.intensities.tolist() == image[:, 700].tolist()
    assert cs.saturated_rows == 0 and cs.peak_dn == int(image[:, 700].max())
    fit = cs.fit
    assert fit is not None and fit.converged
    assert fit.centre_row == pytest.approx(400.3, abs=0.05)
    assert fit.sigma_px == pytest.approx(2.5, abs=0.05)
    assert fit.gf_width_px == pytest.approx(15.0, abs=0.3)
    assert fit.amplitude_dn == pytest.approx(180.0, abs=3.0)
    assert fit.background_dn == pytest.approx(4.0, abs=0.5)
    assert fit.window_rows == (fit.peak_row - 15, fit.peak_row + 15) and fit.peak_row == 400


def test_a_clipped_column_counts_its_saturated_rows_and_a_dark_one_has_no_fit() -> None:
    image = _image(600.0, 300.0, 2.0, 3.0)
    cs = column_cross_section(image, 0)
    assert cs.saturated_rows == int(np.count_nonzero(image[:, 0] == 255)) > 3
    assert cs.fit is not None and cs.fit.sigma_px > 2.0  # clipped top widens the fit
    dark = column_cross_section(_image(30.0, 300.0, 2.0, 3.0), 5)
    assert dark.fit is None
    with pytest.raises(ValueError, match="column 1280 is outside the image"):
        column_cross_section(image, 1280)
