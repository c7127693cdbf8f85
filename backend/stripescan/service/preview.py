"""The live stripe picture sent to the browser: a downscaled JPEG and its centres."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

PREVIEW_SCALE = 2
"""Downscale factor of the preview (1280 x 960 -> 640 x 480)."""
MAX_PREVIEW_CENTERS = 640
JPEG_QUALITY = 80


def encode_preview(
    image: npt.NDArray[np.uint8],
    center_cols: npt.NDArray[np.int64],
    center_rows: npt.NDArray[np.float64],
    *,
    scale: int = PREVIEW_SCALE,
    max_centers: int = MAX_PREVIEW_CENTERS,
) -> tuple[int, int, list[tuple[float, float]], bytes]:
    """JPEG of a stripe image shrunk by ``scale``, and its centres in the JPEG's pixels.

    Args:
        image: (H, W) uint8 stripe image.
        center_cols: (K,) columns of the frame's centres.
        center_rows: (K,) their sub-pixel rows.
        scale: integer downscale factor.
        max_centers: at most this many centres, evenly picked.

    Returns:
        (width, height, [(col, row), ...], JPEG bytes).
    """
    h, w = image.shape
    small = cv2.resize(image, (w // scale, h // scale), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise RuntimeError("JPEG encoding of the preview failed")
    cols = np.asarray(center_cols, dtype=np.float64)
    rows = np.asarray(center_rows, dtype=np.float64)
    if cols.size > max_centers:
        pick = np.linspace(0, cols.size - 1, max_centers).round().astype(np.int64)
        cols, rows = cols[pick], rows[pick]
    # A pixel's centre k maps to (k + 0.5) / scale - 0.5 in the shrunk image.
    cs = np.round((cols + 0.5) / scale - 0.5, 1)
    rs = np.round((rows + 0.5) / scale - 0.5, 1)
    centers = [(float(c), float(r)) for c, r in zip(cs, rs, strict=True)]
    return int(small.shape[1]), int(small.shape[0]), centers, buf.tobytes()
