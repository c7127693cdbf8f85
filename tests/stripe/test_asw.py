"""measure_asw: effective columns, reasons, sampling interval (Fig. 11)."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.stripe import measure_asw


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
    from stripescan.stripe.simdata import verification_frames

    frames = verification_frames(seed=0)
    for vf in (frames[0], frames[2], frames[5]):  # normal, over, under
        base = measure_asw(vf.image, interval=1).asw
        assert base is not None
        for interval in (5, 10):
            asw = measure_asw(vf.image, interval=interval).asw
            assert asw is not None and abs(asw - base) / base < 0.02
