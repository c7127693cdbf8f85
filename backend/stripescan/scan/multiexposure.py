"""Multiple exposure (HDR) profiles, as LMI Gocator's *Multiple exposure* does.

A multi-exposure run takes N frames (2 to 5) at N exposures, log-spaced around a
base, for every profile, and keeps for each image column one point: from the
frame where that column is best exposed. Best exposed means, among the frames
that have a centre in the column, those whose core is not clipped (column peak
below the sensor's saturation, 255 DN) and of them the one whose width C_v is
nearest the set point C_set; when every frame is clipped there, the clipped one
nearest C_set (a clipped centre is still a centre: fixed runs use them too). On
a tie the shorter exposure wins.

Every frame is counted: a profile costs N frames (``frames``, ``scan_time_s``).
The pure parts are here (:func:`multi_exposures_ms`, :func:`choose_columns`,
:func:`merge_profile`); the scan loop (:mod:`stripescan.scan.engine`) captures.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import numpy.typing as npt

from stripescan.scan.pipeline import FrameOutcome

MIN_EXPOSURES = 2
MAX_EXPOSURES = 5
SATURATION_DN = 255


def multi_exposures_ms(base_ms: float, count: int, ratio: float,
                       limits_ms: tuple[float, float] | None = None) -> tuple[float, ...]:
    """The exposures of one profile, log-spaced around ``base_ms``, shortest first.

    ``base_ms * ratio ** (k - (count - 1) / 2)`` for k = 0 .. count-1, clamped to
    ``limits_ms`` when given.

    Raises:
        ValueError: ``count`` outside 2..5, ``ratio`` below 1 or ``base_ms`` not positive.
    """
    if not MIN_EXPOSURES <= count <= MAX_EXPOSURES:
        raise ValueError(f"exposures must be {MIN_EXPOSURES} to {MAX_EXPOSURES}, got {count}")
    if not (np.isfinite(ratio) and ratio >= 1):
        raise ValueError(f"exposure_ratio must be at least 1, got {ratio}")
    if not (np.isfinite(base_ms) and base_ms > 0):
        raise ValueError(f"exposure_ms must be positive, got {base_ms}")
    out = [base_ms * ratio ** (k - (count - 1) / 2) for k in range(count)]
    if limits_ms is not None:
        out = [min(max(t, limits_ms[0]), limits_ms[1]) for t in out]
    return tuple(float(t) for t in out)


def choose_columns(columns: Sequence[npt.NDArray[np.int64]], widths_px: Sequence[npt.NDArray[np.float64]],
                   peaks_dn: Sequence[npt.NDArray[np.uint8]], *, target_px: float,
                   saturation_dn: int = SATURATION_DN) -> list[npt.NDArray[np.bool_]]:
    """Which centre of each frame a profile keeps (module doc: best exposed per column).

    Args:
        columns: per frame, (K_i,) the columns of its centres.
        widths_px: per frame, (K_i,) their widths C_v, px.
        peaks_dn: per frame, (K_i,) their columns' peak gray, DN.
        target_px: C_set, px.
        saturation_dn: a peak at or above this is clipped, DN.

    Returns:
        Per frame, a (K_i,) bool mask of the centres kept; every column that has a
        centre in some frame is kept in exactly one.
    """
    sizes = [int(np.size(c)) for c in columns]
    if not sum(sizes):
        return [np.zeros(n, dtype=bool) for n in sizes]
    col = np.concatenate([np.asarray(c, dtype=np.int64) for c in columns])
    off = np.abs(np.concatenate([np.asarray(w, dtype=np.float64) for w in widths_px]) - target_px)
    clipped = np.concatenate([np.asarray(p) >= saturation_dn for p in peaks_dn]).astype(np.int8)
    frame = np.repeat(np.arange(len(sizes)), sizes)
    order = np.lexsort((frame, off, clipped, col))  # by column, then unclipped, nearest, first
    _, first = np.unique(col[order], return_index=True)
    keep = np.zeros(col.size, dtype=bool)
    keep[order[first]] = True
    return list(np.split(keep, np.cumsum(sizes)[:-1]))


def merge_profile(outcomes: Sequence[FrameOutcome], *, target_px: float,
                  exposures_ms: Sequence[float]) -> list[FrameOutcome]:
    """The outcomes of one profile's frames with only the centres the profile keeps.

    Each frame's record then counts the points it gave to the profile (``points``,
    ``used`` when it gave any) and names the next exposure of the cycle.
    """
    masks = choose_columns([o.center_cols for o in outcomes],
                           [o.center_widths_px for o in outcomes],
                           [o.center_peaks_dn for o in outcomes], target_px=target_px)
    merged = []
    for k, (o, keep) in enumerate(zip(outcomes, masks, strict=True)):
        n = int(keep.sum())
        record = replace(o.record, points=n, used=n > 0,
                         next_exposure_ms=round(float(exposures_ms[(k + 1) % len(exposures_ms)]), 6))
        points = o.points[keep] if o.points.shape[0] == keep.size else o.points[:0]
        merged.append(replace(
            o, record=record, center_cols=o.center_cols[keep], center_rows=o.center_rows[keep],
            points=points, intensity=o.intensity[keep], center_widths_px=o.center_widths_px[keep],
            center_peaks_dn=o.center_peaks_dn[keep]))
    return merged
