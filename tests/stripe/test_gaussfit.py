"""Gaussian fitting (GF): accuracy against ground truth, saturation, background, batching."""

from __future__ import annotations

import numpy as np

from stripescan.stripe import measure_asw
from stripescan.stripe.gaussfit import column_background, gaussian_fit
from stripescan.stripe.profiles import extract_profiles


def test_gf_asw_within_2_percent_of_true_six_sigma(gaussian_frame) -> None:
    """Acceptance 1: exact Gaussians, sigma 1.0-3.2 px, dark offset, read noise, unsaturated."""
    cols = 320
    lit = np.ones(cols, bool)
    lit[100:140] = False  # a dark gap (shadow)
    sigma = np.linspace(1.0, 3.2, cols)
    frame = gaussian_frame(
        rows=160, cols=cols, sigma_px=sigma, amplitude=np.linspace(120, 240, cols),
        offset_dn=3.0, noise_dn=1.0, lit=lit, seed=3,
    )
    result = measure_asw(frame.image, method="gf")
    np.testing.assert_array_equal(result.columns, np.flatnonzero(lit))
    true_asw = float(np.mean(6.0 * sigma[lit]))
    assert result.asw is not None
    assert abs(result.asw - true_asw) / true_asw < 0.02
    # and column by column, the fit is close too
    rel = np.abs(result.widths / (6.0 * sigma[lit]) - 1.0)
    assert np.percentile(rel, 95) < 0.05


def test_noise_free_profiles_are_recovered_exactly() -> None:
    p = np.arange(31.0)
    amp = np.array([50.0, 120.0, 200.0, 240.0])
    mu = np.array([15.0, 14.6, 15.3, 16.2])
    sigma = np.array([0.9, 1.7, 2.5, 4.0])
    windows = 3.0 + amp[:, None] * np.exp(-0.5 * ((p - mu[:, None]) / sigma[:, None]) ** 2)
    fit = gaussian_fit(windows, background=3.0)
    np.testing.assert_allclose(fit.amplitude, amp, rtol=1e-6)
    np.testing.assert_allclose(fit.mu, mu, atol=1e-6)
    np.testing.assert_allclose(fit.width_px, 6.0 * sigma, rtol=1e-6)
    assert fit.converged.all()


def test_background_does_not_bias_the_width(gaussian_frame) -> None:
    widths = []
    for offset in (0.0, 3.0, 25.0):
        frame = gaussian_frame(sigma_px=2.0, offset_dn=offset, noise_dn=0.5, seed=1)
        widths.append(measure_asw(frame.image, method="gf").asw)
    np.testing.assert_allclose(widths, 12.0, rtol=0.01)


def test_saturated_profiles_fit_above_the_clipped_top() -> None:
    """Paper Fig. 3b: the fit rises above 255, its flanks follow the edges, and it widens."""
    p = np.arange(31.0)
    sigma = 1.5
    widths = []
    for amp in (400.0, 800.0, 1600.0):
        clipped = np.clip(3.0 + amp * np.exp(-0.5 * ((p - 15.2) / sigma) ** 2), 0, 255)
        fit = gaussian_fit(clipped[None], background=3.0)
        assert fit.amplitude[0] > 255.0
        model = fit.amplitude[0] * np.exp(-0.5 * ((p - fit.mu[0]) / fit.sigma[0]) ** 2) + 3.0
        edge = (clipped > 30.0) & (clipped < 250.0)  # the rising and falling edges
        assert np.max(np.abs(model[edge] - clipped[edge])) < 0.25 * 255
        assert abs(fit.mu[0] - 15.2) < 0.15
        widths.append(fit.width_px[0])
    assert widths[0] > 6.0 * sigma
    assert widths[0] < widths[1] < widths[2]  # the width grows with exposure


def test_out_of_image_samples_are_ignored(gaussian_frame) -> None:
    frame = gaussian_frame(centre_rows=np.full(240, 3.0), sigma_px=1.5, noise_dn=0.5)
    prof = extract_profiles(frame.image)
    fit = gaussian_fit(prof.windows, background=column_background(frame.image, prof.columns),
                       valid=prof.valid)
    np.testing.assert_allclose(np.median(fit.width_px), 9.0, rtol=0.03)
    np.testing.assert_allclose(np.median(prof.peak_rows - 15 + fit.mu), 3.0, atol=0.05)


def test_batched_fit_equals_fitting_each_profile_alone(gaussian_frame) -> None:
    frame = gaussian_frame(sigma_px=np.linspace(1.0, 4.0, 240),
                           amplitude=np.linspace(100, 900, 240), seed=5)
    prof = extract_profiles(frame.image)
    bg = column_background(frame.image, prof.columns)
    batch = gaussian_fit(prof.windows, background=bg)
    for i in range(0, prof.columns.size, 37):
        one = gaussian_fit(prof.windows[i : i + 1], background=bg[i : i + 1])
        np.testing.assert_allclose(one.sigma[0], batch.sigma[i], rtol=1e-12)
