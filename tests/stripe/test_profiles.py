"""Cross-section profiles: effective columns, extreme-value peaks, 31-px windows."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.stripe.profiles import (
    N_WINDOW,
    check_image,
    column_peaks,
    extract_profiles,
    sampled_columns,
)


@pytest.mark.parametrize("rows", [1, 15, 16, 17, 120, 961, 4500])
@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
def test_column_peaks_equal_argmax(rows: int, dtype: type) -> None:
    rng = np.random.default_rng(rows)
    image = rng.integers(0, 256, size=(rows, 37)).astype(dtype)
    for interval in (1, 3):
        cols, peak_rows, peak = column_peaks(image, interval=interval)
        sub = image[:, ::interval]
        np.testing.assert_array_equal(cols, np.arange(0, 37, interval))
        np.testing.assert_array_equal(peak_rows, sub.argmax(axis=0))
        np.testing.assert_array_equal(peak, sub.max(axis=0))


def test_effective_columns_are_exactly_the_lit_ones(gaussian_frame) -> None:
    lit = np.ones(240, bool)
    lit[30:70] = False
    lit[200:] = False
    frame = gaussian_frame(lit=lit, amplitude=np.linspace(60, 250, 240), noise_dn=1.0)
    prof = extract_profiles(frame.image, theta_g=70)
    expected = np.flatnonzero(lit & (frame.image.max(axis=0) >= 70))
    np.testing.assert_array_equal(prof.columns, expected)
    assert prof.sampled == 240
    assert prof.windows.shape == (expected.size, N_WINDOW)
    # the central pixel is the brightest of the column
    np.testing.assert_array_equal(prof.peak_gray, frame.image[:, prof.columns].max(axis=0))
    np.testing.assert_array_equal(prof.windows[:, 15], prof.peak_gray)


def test_interval_samples_every_nth_column(gaussian_frame) -> None:
    frame = gaussian_frame()
    prof = extract_profiles(frame.image, interval=10)
    np.testing.assert_array_equal(prof.columns, np.arange(0, 240, 10))
    assert prof.sampled == 24
    with pytest.raises(ValueError, match="interval must be >= 1"):
        sampled_columns(100, 0)


def test_windows_at_the_image_edge_are_kept_and_marked(gaussian_frame) -> None:
    centre = np.where(np.arange(240) < 120, 4.0, 114.0)  # 4 rows from the top, 5 from the bottom
    frame = gaussian_frame(centre_rows=centre, sigma_px=1.5)
    prof = extract_profiles(frame.image)
    assert prof.columns.size == 240
    assert prof.edge.all()
    valid = prof.valid
    top = prof.columns < 120
    # rows -11..-1 are outside the image: 11 invalid samples at the start, read as 0
    assert (~valid[top, :11]).all() and valid[top, 11:].all()
    assert (prof.windows[top, :11] == 0).all()
    assert (~valid[~top, -10:]).all() and valid[~top, :-10].all()
    np.testing.assert_array_equal(prof.window_rows[:, 15], prof.peak_rows)


def test_saturated_plateau_is_centred(gaussian_frame) -> None:
    frame = gaussian_frame(amplitude=3000.0, sigma_px=2.0, noise_dn=0.0,
                           centre_rows=np.full(240, 60.0))
    # clipped top: rows 55..65 read 255; the centre is the middle of the run
    prof = extract_profiles(frame.image)
    assert (frame.image[:, 0] == 255).sum() > 5
    np.testing.assert_array_equal(prof.peak_rows, 60)
    np.testing.assert_array_equal(prof.windows, prof.windows[:, ::-1])  # symmetric about it


def test_check_image_says_what_is_wrong() -> None:
    with pytest.raises(ValueError, match="expected a 2-D gray image"):
        check_image(np.zeros((4, 4, 3)))
    with pytest.raises(ValueError, match="empty image"):
        check_image(np.zeros((0, 4)))
    with pytest.raises(ValueError, match="numeric image"):
        check_image(np.array([["a"]]))
