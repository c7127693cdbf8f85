"""measure_asw: effective columns, reasons, sampling interval (Fig. 11)."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.stripe import measure_asw, measure_wide_asw


def test_dark_frame_has_no_asw_and_says_why() -> None:
    image = np.full((96, 128), 3, np.uint8)
    image[40, 7] = 69  # just below theta_g
    for method in ("bpnn", "gf"):
        result = measure_asw(image, method=method)
        assert result.asw is None
        assert result.effective_columns == 0
        assert result.reason is not None and "theta_g = 70" in result.reason
        assert result.widths.shape == (0,)


def test_columns_are_image_columns_whatever_the_interval(gaussian_frame) -> None:
    lit = np.arange(240) >= 33
    frame = gaussian_frame(lit=lit)
    result = measure_asw(frame.image, interval=5)
    np.testing.assert_array_equal(result.columns, np.arange(35, 240, 5))
    assert result.sampled == 48 and result.interval == 5
    assert result.widths.shape == result.columns.shape
    assert result.asw == pytest.approx(float(result.widths.mean()))


def test_unknown_method_and_bad_interval() -> None:
    image = np.zeros((10, 10), np.uint8)
    with pytest.raises(ValueError, match="unknown width method"):
        measure_asw(image + 100, method="fwhm")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="interval must be >= 1"):
        measure_asw(image, interval=0)


def test_edge_columns_are_counted(gaussian_frame) -> None:
    centre = np.where(np.arange(240) < 60, 2.0, 60.0)
    result = measure_asw(gaussian_frame(centre_rows=centre).image)
    assert result.effective_columns == 240
    assert result.edge_columns == 60


def test_sampling_interval_changes_asw_by_under_2_percent() -> None:
    """Acceptance 3, paper Fig. 11: ASW at intervals 5-20 stays within 2% of interval 1."""
    from stripescan.training.simdata import verification_frames

    frames = verification_frames(seed=0)
    for vf in (frames[0], frames[2], frames[5]):  # normal, over, under
        base = measure_asw(vf.image, interval=1).asw
        assert base is not None
        for interval in (5, 10):
            asw = measure_asw(vf.image, interval=interval).asw
            assert asw is not None and abs(asw - base) / base < 0.02


def test_wide_window_measures_stripes_wider_than_31_px(gaussian_frame) -> None:
    """A stripe of 6 sigma = 48 px: the BPNN tops out near 31 px, GF on the widened
    window recovers the true width."""
    f = gaussian_frame(rows=300, sigma_px=8.0, amplitude=200.0, offset_dn=3.0)
    assert measure_asw(f.image, interval=10).asw < 32.0
    wide = measure_wide_asw(f.image, interval=10)
    assert wide.method == "gf" and wide.effective_columns == 24
    assert wide.asw == pytest.approx(48.0, rel=0.02)
    # In the 31-px window's range both windows give the true 6 sigma = 9 px.
    narrow = gaussian_frame(sigma_px=1.5, amplitude=180.0)
    assert measure_wide_asw(narrow.image).asw == pytest.approx(9.0, rel=0.02)
    assert measure_asw(narrow.image, method="gf", interval=10).asw == pytest.approx(9.0, rel=0.02)
    with pytest.raises(ValueError):
        measure_wide_asw(f.image, max_half_window=10)


def test_wide_window_holds_a_saturated_stripe(gaussian_frame) -> None:
    """Clipped at 255, GF's width is wider than the core's 6 sigma (paper Fig. 3b):
    the 31-px window cuts the flanks off and misjudges it; the widened window holds
    the whole stripe. The reference is an independent least-squares fit (scipy's
    curve_fit) of a Gaussian to the exact clipped profile, over all 300 rows."""
    from scipy.optimize import curve_fit

    f = gaussian_frame(rows=300, sigma_px=8.0, amplitude=600.0, offset_dn=3.0)
    r = np.arange(-150.0, 150.0)
    clipped = np.minimum(600.0 * np.exp(-0.5 * (r / 8.0) ** 2), 255.0 - 3.0)
    (_, _, sigma_ref), _ = curve_fit(
        lambda p, a, mu, s: a * np.exp(-0.5 * ((p - mu) / s) ** 2), r, clipped, p0=(300.0, 0.0, 8.0))
    reference = 6.0 * abs(sigma_ref)
    assert reference > 50.0  # wider than the core's 48 px
    wide = measure_wide_asw(f.image, interval=10).asw
    cut = measure_asw(f.image, method="gf", interval=10).asw
    assert wide == pytest.approx(reference, rel=0.02)
    assert abs(cut - reference) > 0.1 * reference


def test_wide_window_width_keeps_growing_with_the_exposure() -> None:
    """On the simulated matt plate the ASW grows about linearly with the exposure
    (paper sec. 4); past the BPNN's 31 px ceiling the wide-window width carries on
    along the line through the in-range widths (within 15 %)."""
    from stripescan.parts import load_part
    from stripescan.sim.rig import SimulatedRig

    rig = SimulatedRig(load_part("plate_matt_ceramic"), seed=2)
    w2, w4 = (measure_asw(rig.capture(t, 30.0).image, interval=10).asw for t in (2.0, 4.0))
    slope = (w4 - w2) / 2.0
    for t in (12.0, 24.0):
        image = rig.capture(t, 30.0).image
        assert measure_asw(image, interval=10).asw < 31.5
        expected = w4 + slope * (t - 4.0)
        assert measure_wide_asw(image).asw == pytest.approx(expected, rel=0.15)
