"""Centre extraction: gray gravity and Steger against known centre rows."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.stripe import extract_centers


@pytest.mark.parametrize("sigma", [1.0, 1.7, 3.2])
def test_gravity_centres_within_005_px_rms(gaussian_frame, sigma: float) -> None:
    """Acceptance 5: unsaturated profiles of known centre rows."""
    frame = gaussian_frame(sigma_px=sigma, amplitude=200.0, noise_dn=1.0, seed=2)
    centers = extract_centers(frame.image, method="gravity")
    assert centers.count == 240
    err = centers.rows - frame.centre_rows[centers.columns]
    assert np.sqrt(np.mean(err**2)) < 0.05


@pytest.mark.parametrize("sigma", [1.0, 2.0])
def test_steger_centres_are_as_accurate(gaussian_frame, sigma: float) -> None:
    frame = gaussian_frame(sigma_px=sigma, amplitude=200.0, noise_dn=1.0, seed=4)
    centers = extract_centers(frame.image, method="steger")
    assert centers.count >= 235
    err = centers.rows - frame.centre_rows[centers.columns]
    assert np.sqrt(np.mean(err**2)) < 0.05


def test_steger_follows_a_steep_stripe(gaussian_frame) -> None:
    cols = np.arange(240)
    frame = gaussian_frame(centre_rows=20.0 + 0.35 * cols + 0.21, sigma_px=1.5, noise_dn=0.5)
    steger = extract_centers(frame.image, method="steger")
    err = steger.rows - frame.centre_rows[steger.columns]
    assert steger.count > 200
    assert np.sqrt(np.mean(err**2)) < 0.05


def test_dark_and_too_wide_columns_give_no_centre(gaussian_frame) -> None:
    lit = np.ones(240, bool)
    lit[:40] = False
    sigma = np.where(np.arange(240) < 200, 1.5, 2.0)
    amp = np.where(np.arange(240) < 200, 200.0, 20000.0)  # hugely over-exposed at the right
    frame = gaussian_frame(sigma_px=sigma, amplitude=amp, lit=lit)
    centers = extract_centers(frame.image, theta_w=25.0)
    np.testing.assert_array_equal(centers.columns, np.arange(40, 200))
    assert centers.dark == 40 and centers.too_wide == 40
    assert (centers.widths <= 25.0).all()


def test_interval_and_method_checks(gaussian_frame) -> None:
    frame = gaussian_frame()
    centers = extract_centers(frame.image, interval=10)
    np.testing.assert_array_equal(centers.columns, np.arange(0, 240, 10))
    with pytest.raises(ValueError, match="unknown centre method"):
        extract_centers(frame.image, method="hough")  # type: ignore[arg-type]
