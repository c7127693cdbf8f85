"""Cross-section profiles of a stripe image (paper sec. 3, 3.1).

The stripe runs across the columns, one cross-section profile per column. A
column is *effective* when its maximum gray reaches ``theta_g``; its central
pixel is found by the extreme value method (the brightest pixel; the middle of
the run of near-maximum rows when the top is a flat, saturated plateau), and the profile is the
``2 * half_window + 1 = 31`` pixels centred on it.

Windows that would leave the image (a stripe within 15 rows of the top or
bottom edge) are kept, not dropped: their out-of-image samples read 0 (black)
and :attr:`Profiles.valid` marks them, so the Gaussian fit can ignore them and
the caller can count them (:attr:`Profiles.edge`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

THETA_G = 70
"""Minimum peak gray of an effective column, DN (paper sec. 6.2)."""
HALF_WINDOW = 15
"""Pixels above and below the central pixel; the window is n = 31 pixels."""
N_WINDOW = 2 * HALF_WINDOW + 1

_BLOCK_ROWS = 16  # rows per block of the two-level peak search (<= 255)

IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class Profiles:
    """The effective cross-section profiles of one frame.

    Attributes:
        columns: (V,) int64 image column of each effective profile.
        peak_rows: (V,) int64 row of its central pixel.
        peak_gray: (V,) its maximum gray, image dtype.
        windows: (V, 31) gray of rows ``peak_rows - 15 .. peak_rows + 15``, image
            dtype; 0 where the row is outside the image.
        image_rows: height of the image the profiles come from, px.
        sampled: number of columns examined (all columns at the sampling interval).
    """

    columns: IntArray
    peak_rows: IntArray
    peak_gray: npt.NDArray[Any]
    windows: npt.NDArray[Any]
    image_rows: int
    sampled: int

    @property
    def half_window(self) -> int:
        """Pixels on each side of the central pixel."""
        return (self.windows.shape[1] - 1) // 2

    @property
    def window_rows(self) -> IntArray:
        """(V, 31) int64 image row of each window sample (may be outside the image)."""
        h = self.half_window
        return self.peak_rows[:, None] + np.arange(-h, h + 1)

    @property
    def valid(self) -> npt.NDArray[np.bool_]:
        """(V, 31) bool, the window sample lies inside the image."""
        rows = self.window_rows
        return (rows >= 0) & (rows < self.image_rows)

    @property
    def edge(self) -> npt.NDArray[np.bool_]:
        """(V,) bool, the window crosses the top or bottom edge of the image."""
        h = self.half_window
        return (self.peak_rows < h) | (self.peak_rows > self.image_rows - 1 - h)


def check_image(image: npt.ArrayLike) -> npt.NDArray[Any]:
    """Return ``image`` as a 2-D real array, or raise ValueError with the reason.

    Args:
        image: (H, W) gray image, any real dtype (8-bit gray is 0..255).
    """
    arr = np.asarray(image)
    if arr.ndim != 2:
        raise ValueError(f"expected a 2-D gray image (rows, cols), got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"empty image of shape {arr.shape}")
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise ValueError(f"expected a numeric image, got dtype {arr.dtype}")
    return arr


def sampled_columns(width: int, interval: int) -> IntArray:
    """Columns examined at a sampling interval: 0, interval, 2 * interval, ...

    Args:
        width: image width, px.
        interval: sampling interval, px (1 examines every column; the paper uses 10).
    """
    if interval < 1:
        raise ValueError(f"sampling interval must be >= 1 px, got {interval}")
    return np.arange(0, width, interval, dtype=np.int64)


def column_peaks(
    image: npt.NDArray[Any], *, interval: int = 1
) -> tuple[IntArray, IntArray, npt.NDArray[Any]]:
    """Brightest pixel of each sampled column (extreme value method).

    A two-level search: block maxima of 16 rows, then the first block holding
    the column maximum, then the first row of that block holding it. It returns
    the same row as ``image.argmax(axis=0)`` at a fraction of its cost.

    Args:
        image: (H, W) gray image.
        interval: sampling interval, px.

    Returns:
        columns (S,) int64, first row of the maximum (S,) int64, maximum (S,).
    """
    rows, width = image.shape
    columns = sampled_columns(width, interval)
    sub = image[:, ::interval] if interval > 1 else image
    n_blocks = rows // _BLOCK_ROWS
    main = n_blocks * _BLOCK_ROWS
    if n_blocks:
        block_max = sub[:main].reshape(n_blocks, _BLOCK_ROWS, sub.shape[1]).max(axis=1)
    else:
        block_max = np.empty((0, sub.shape[1]), dtype=image.dtype)
    if main < rows:  # the rows left over form one more, shorter block
        block_max = np.concatenate([block_max, sub[main:].max(axis=0, keepdims=True)])
    peak = block_max.max(axis=0)
    first_block = _first_true(block_max == peak)
    start = first_block * _BLOCK_ROWS
    offsets = np.arange(_BLOCK_ROWS)
    rows_in_block = np.minimum(start[:, None] + offsets, rows - 1)
    block = np.take(image.ravel(), rows_in_block * width + columns[:, None])
    peak_rows = start + _first_true((block == peak[:, None]).T)
    return columns, peak_rows.astype(np.int64), peak


def _first_true(mask: npt.NDArray[np.bool_]) -> IntArray:
    """Index of the first True along axis 0 of a (K, S) mask with K <= 255 (0 if none)."""
    k = mask.shape[0]
    rank = np.arange(k, 0, -1, dtype=np.uint8)[:, None]  # k, k-1, ..., 1
    best = (mask * rank).max(axis=0)
    return (k - best.astype(np.int64)) % k


def gather_windows(
    image: npt.NDArray[Any],
    columns: IntArray,
    centre_rows: IntArray,
    *,
    half_window: int = HALF_WINDOW,
) -> npt.NDArray[Any]:
    """Gray of the window of rows ``centre_rows -/+ half_window`` in each column.

    Args:
        image: (H, W) gray image.
        columns: (V,) int column indices.
        centre_rows: (V,) int central rows.
        half_window: pixels on each side.

    Returns:
        (V, 2 * half_window + 1) image dtype; samples outside the image are 0.
    """
    rows, width = image.shape
    win_rows = centre_rows[:, None] + np.arange(-half_window, half_window + 1)
    inside = (win_rows >= 0) & (win_rows < rows)
    flat = np.clip(win_rows, 0, rows - 1) * width + columns[:, None]
    windows = np.take(image.ravel(), flat)
    if not inside.all():
        windows[~inside] = 0
    return windows


def extract_profiles(
    image: npt.ArrayLike,
    *,
    theta_g: float = THETA_G,
    interval: int = 1,
    half_window: int = HALF_WINDOW,
) -> Profiles:
    """Effective cross-section profiles of a frame, ready for GF or the BPNN.

    Args:
        image: (H, W) gray image (uint8 0..255, or any real dtype on that scale).
        theta_g: minimum peak gray of an effective column, DN.
        interval: sampling interval, px: columns 0, interval, 2 * interval, ...
        half_window: pixels above and below the central pixel (15: n = 31).

    Returns:
        The :class:`Profiles` of the effective columns (V may be 0).
    """
    img = check_image(image)
    columns, first_rows, peak = column_peaks(img, interval=interval)
    sampled = columns.size
    eff = np.flatnonzero(peak >= theta_g)
    columns, first_rows, peak = columns[eff], first_rows[eff], peak[eff]
    windows = gather_windows(img, columns, first_rows, half_window=half_window)
    # A flat (saturated) top holds the maximum, give or take the noise, over a
    # run of rows: centre on the middle of that run.
    shift = _plateau_shift(windows, peak, half_window)
    moved = np.flatnonzero(shift)
    centre = first_rows
    if moved.size:
        centre = first_rows + shift
        windows[moved] = gather_windows(
            img, columns[moved], centre[moved], half_window=half_window
        )
    return Profiles(
        columns=columns,
        peak_rows=centre,
        peak_gray=peak,
        windows=windows,
        image_rows=img.shape[0],
        sampled=sampled,
    )


def _plateau_shift(
    windows: npt.NDArray[Any], peak: npt.NDArray[Any], half_window: int
) -> IntArray:
    """Rows from the first maximum to the middle of the run of near-maximum samples.

    Near-maximum: within 3% of the peak gray (at least 2 DN), so the noise on a
    saturated top does not split the run.
    """
    peak_f = peak.astype(np.float64)
    floor = peak_f - np.maximum(0.03 * peak_f, 2.0)
    near = windows >= floor[:, None]
    after = _run_length(near[:, half_window + 1 :])
    before = _run_length(near[:, half_window - 1 :: -1])
    diff = after - before
    return np.sign(diff) * (np.abs(diff) // 2)  # halved towards zero: a lone neighbour stays


def _run_length(mask: npt.NDArray[np.bool_]) -> IntArray:
    """Length of the run of True at the start of each row of a (V, K) mask."""
    k = mask.shape[1]
    if k == 0:
        return np.zeros(mask.shape[0], dtype=np.int64)
    run = np.argmin(mask, axis=1).astype(np.int64)
    run[mask.all(axis=1)] = k
    return run
