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
from numpy.lib.stride_tricks import as_strided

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

    A two-level search: maxima of blocks of 16 rows (one pass over the frame,
    vectorised across its columns), then the first block holding the column
    maximum, then the first row of that block holding it. It returns the same
    row as ``image[:, ::interval].argmax(axis=0)`` at a fraction of its cost.

    Args:
        image: (H, W) gray image.
        interval: sampling interval, px.

    Returns:
        columns (S,) int64, first row of the maximum (S,) int64, maximum (S,).
    """
    rows, width = image.shape
    columns = sampled_columns(width, interval)
    n_blocks = rows // _BLOCK_ROWS
    main = n_blocks * _BLOCK_ROWS
    blocks = image[:main].reshape(n_blocks, _BLOCK_ROWS, width)
    # block maxima of all columns, then sampled: cheaper than a strided pass
    block_max = blocks.max(axis=1)[:, ::interval] if n_blocks else image[:0, ::interval]
    if main < rows:  # the rows left over form one more, shorter block
        tail = image[main:, ::interval].max(axis=0, keepdims=True)
        block_max = np.concatenate([block_max, tail])
    peak = block_max.max(axis=0)
    first_block = _first_true(block_max == peak)
    in_main = first_block < n_blocks
    if in_main.all():
        block = blocks[first_block, :, columns]  # (S, 16)
    else:
        offsets = np.arange(_BLOCK_ROWS)
        block_rows = np.minimum(first_block[:, None] * _BLOCK_ROWS + offsets, rows - 1)
        block = np.take(image.ravel(), block_rows * width + columns[:, None])
    # argmax along the last axis of a contiguous bool array is fast (not so along axis 0)
    peak_rows = first_block * _BLOCK_ROWS + np.argmax(block == peak[:, None], axis=1)
    return columns, peak_rows.astype(np.int64), peak


def _first_true(mask: npt.NDArray[np.bool_]) -> IntArray:
    """Index of the first True along axis 0 of a (K, S) mask (0 if none).

    ``(mask * rank).max(axis=0)`` with ranks K .. 1 reduces along axis 0 as fast
    as a max does, where ``argmax(axis=0)`` is many times slower.
    """
    k = mask.shape[0]
    rank = np.arange(k, 0, -1, dtype=np.uint8 if k <= 255 else np.uint32)[:, None]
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
    n = 2 * half_window + 1
    start = centre_rows - half_window
    inside = (start >= 0) & (start <= rows - n)
    if rows >= n and inside.all():  # the usual case: a view of all windows, one gather
        s_row, s_col = image.strides
        view = as_strided(  # view[r, c, k] = image[r + k, c], read-only
            image, shape=(rows - n + 1, width, n), strides=(s_row, s_col, s_row), writeable=False
        )
        return np.asarray(view[start, columns])
    win_rows = centre_rows[:, None] + np.arange(-half_window, half_window + 1)
    valid = (win_rows >= 0) & (win_rows < rows)
    flat = np.clip(win_rows, 0, rows - 1) * width + columns[:, None]
    windows = np.take(image.ravel(), flat)
    windows[~valid] = 0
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
    saturated top does not split the run. Only columns whose neighbours of
    the peak are near-maximum are examined.
    """
    peak_f = peak.astype(np.float32)
    floor = peak_f - np.maximum(np.float32(0.03) * peak_f, np.float32(2.0))
    if np.issubdtype(windows.dtype, np.integer):  # compare integers with integers
        floor = np.ceil(floor).astype(np.int16)
    h = half_window
    shift = np.zeros(windows.shape[0], dtype=np.int64)
    cand = np.flatnonzero(
        (windows[:, h + 1] >= floor) | (windows[:, h - 1] >= floor)
    )
    if cand.size == 0:
        return shift
    near = windows[cand] >= floor[cand, None]
    after = _run_length(near[:, h + 1 :])
    before = _run_length(near[:, h - 1 :: -1])
    diff = after - before
    shift[cand] = np.sign(diff) * (np.abs(diff) // 2)  # halved towards zero: a lone neighbour stays
    return shift


def _run_length(mask: npt.NDArray[np.bool_]) -> IntArray:
    """Length of the run of True at the start of each row of a (V, K) mask."""
    k = mask.shape[1]
    if k == 0:
        return np.zeros(mask.shape[0], dtype=np.int64)
    stop = ~mask
    run = np.argmax(stop, axis=1).astype(np.int64)
    run[~stop.any(axis=1)] = k
    return run
