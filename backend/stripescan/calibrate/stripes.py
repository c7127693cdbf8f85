"""The laser line on the board: stripe centres, kept inside the board, on one line.

The stripe may run across the columns or down the rows (a portrait camera, as
on the Ciclop); both are tried and the orientation that puts more centres on the
board wins. Of those, the centres on one straight line in the undistorted image
are kept (a plane meets the board plane in a line): a second laser or a
reflection leaves points off it.

"On the board" is a region of the image: the board's printed area
(:func:`board_region_px`: the corner grid grown by one square, and by the
manifest's ``board_margin_mm`` of white paper when it gives one). The width
limit of the centres follows the view's stripe (:func:`width_limit_px`), not the
scan pipeline's fixed ``THETA_W_PX``: a bright real stripe on white paper is wider
than the simulator's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
import numpy.typing as npt

from stripescan.geometry.chessboard import normalized_rays
from stripescan.stripe import THETA_G, THETA_W_PX, BpnnModel, extract_centers
from stripescan.stripe.profiles import HALF_WINDOW

FloatArray = npt.NDArray[np.float64]
Orientation = Literal["horizontal", "vertical"]

LINE_TOLERANCE_PX = 2.0
"""A centre farther than this from the board's laser line is not on it, px."""
WIDTH_PERCENTILE = 95.0
WIDTH_MARGIN = 1.25
"""The view's width limit: this margin times this percentile of its stripe widths."""
THETA_W_MAX_PX = 120.0
"""The largest width limit, px: 6 sigma at GF's largest sigma (20 px)."""
FWHM_TO_WIDTH = 6.0 / 2.3548
"""C (6 sigma, the BPNN's and GF's width) of a Gaussian per px of its FWHM."""


@dataclass(frozen=True)
class BoardStripe:
    """Stripe centres of one laser image on the board.

    Attributes:
        cols, rows: (N,) float64 pixel coordinates of the centres kept.
        orientation: "horizontal" (across the columns) or "vertical" (down the rows).
        found: centres in that orientation on the board and within 15 px of it.
        on_board: of those, inside the board's quadrilateral.
        line_rms_px: RMS distance of the kept centres from their line, px.
        width_limit_px: the theta_w the centres were extracted with, px.
    """

    cols: FloatArray
    rows: FloatArray
    orientation: Orientation
    found: int
    on_board: int
    line_rms_px: float
    width_limit_px: float = THETA_W_PX

    @property
    def count(self) -> int:
        return int(self.cols.size)


def half_max_widths(image: npt.NDArray[np.uint8], *, theta_g: float = THETA_G) -> FloatArray:
    """Width of the stripe in each column whose peak reaches ``theta_g``, on C's scale, px.

    The run of pixels at or above half the peak over the local dark level (the
    darkest pixel within 2 x 15 px of the peak), around the peak, times
    :data:`FWHM_TO_WIDTH`. Measured on the image itself, without the BPNN's
    31-pixel window: it keeps growing with an over-exposed stripe.

    Args:
        image: (H, W) uint8, the stripe across the columns.

    Returns:
        (V,) float64 widths of the lit columns, px.
    """
    img = np.asarray(image, dtype=np.float32)
    peak_row = np.argmax(img, axis=0)
    cols = np.flatnonzero(img[peak_row, np.arange(img.shape[1])] >= theta_g)
    if cols.size == 0:
        return np.zeros(0)
    img, peak_row = img[:, cols], peak_row[cols]
    index = np.arange(img.shape[0])[:, None]
    reach = np.abs(index - peak_row[None, :]) <= 2 * HALF_WINDOW
    dark = np.where(reach, img, np.inf).min(axis=0)
    peak = img[peak_row, np.arange(cols.size)]
    below = img < (dark + 0.5 * (peak - dark))[None, :]
    above_edge = np.where(below & (index < peak_row), index, -1).max(axis=0)
    below_edge = np.where(below & (index > peak_row), index, img.shape[0]).min(axis=0)
    return (below_edge - above_edge - 1).astype(np.float64) * FWHM_TO_WIDTH


def width_limit_px(image: npt.NDArray[np.uint8]) -> float:
    """The theta_w of a view: :data:`WIDTH_MARGIN` x the :data:`WIDTH_PERCENTILE` of its
    stripe's :func:`half_max_widths`, no less than the pipeline's ``THETA_W_PX`` and
    no more than :data:`THETA_W_MAX_PX`."""
    widths = half_max_widths(image)
    if widths.size == 0:
        return THETA_W_PX
    measured = WIDTH_MARGIN * float(np.percentile(widths, WIDTH_PERCENTILE))
    return float(np.clip(measured, THETA_W_PX, THETA_W_MAX_PX))


def _centres(image: npt.NDArray[np.uint8], orientation: Orientation, theta_w: float | None,
             model: BpnnModel | None) -> tuple[FloatArray, FloatArray, float]:
    """(cols, rows) of the image's stripe centres in one orientation, and theta_w."""
    img = image if orientation == "horizontal" else np.ascontiguousarray(image.T)
    limit = width_limit_px(img) if theta_w is None else theta_w
    c = extract_centers(img, theta_w=limit, model=model)
    if orientation == "horizontal":
        return c.columns.astype(np.float64), c.rows, limit
    return c.rows, c.columns.astype(np.float64), limit


def board_region_px(columns: int, rows: int, square_mm: float, margin_mm: float | None,
                    rvec: FloatArray, tvec: FloatArray, K: FloatArray, dist: FloatArray,
                    *, samples: int = 16) -> FloatArray:
    """(M, 2) polygon (col, row) of the board's printed area in the image.

    The corner grid grown by one square (the outer squares), and by ``margin_mm``
    of paper more when given; each side sampled at ``samples`` points, so that
    the lens distortion bends it as it bends the board's edges.
    """
    grow = square_mm + (margin_mm or 0.0)
    x0, x1 = -grow, (columns - 1) * square_mm + grow
    y0, y1 = -grow, (rows - 1) * square_mm + grow
    t = np.linspace(0.0, 1.0, samples, endpoint=False)
    sides = [np.stack([x0 + (x1 - x0) * t, np.full_like(t, y0)], axis=1),
             np.stack([np.full_like(t, x1), y0 + (y1 - y0) * t], axis=1),
             np.stack([x1 - (x1 - x0) * t, np.full_like(t, y1)], axis=1),
             np.stack([np.full_like(t, x0), y1 - (y1 - y0) * t], axis=1)]
    outline = np.concatenate(sides)
    obj = np.column_stack([outline, np.zeros(len(outline))])
    px, _ = cv2.projectPoints(obj, np.asarray(rvec, dtype=np.float64),
                              np.asarray(tvec, dtype=np.float64), K, dist)
    return np.asarray(px, dtype=np.float64).reshape(-1, 2)


def _masked(laser: npt.NDArray[np.uint8], region_px: FloatArray) -> npt.NDArray[np.uint8]:
    """The image with everything farther than a profile window (15 px) off the region
    set to 0: a brighter stripe off the board does not hide the board's."""
    mask = np.zeros(laser.shape[:2], dtype=np.uint8)
    cv2.fillPoly(mask, [np.round(region_px).astype(np.int32).reshape(-1, 1, 2)], 1)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * HALF_WINDOW + 1,) * 2)
    return np.asarray(laser * cv2.dilate(mask, kernel), dtype=np.uint8)


def inside_board(cols: FloatArray, rows: FloatArray, corners_px: FloatArray) -> npt.NDArray[
        np.bool_]:
    """(N,) bool: the points lie inside the convex hull of the board's corners."""
    return inside_polygon(cols, rows, _hull(corners_px))


def _hull(corners_px: FloatArray) -> FloatArray:
    """(M, 2) convex hull of the board's corners, px."""
    hull = cv2.convexHull(np.asarray(corners_px, dtype=np.float32)).reshape(-1, 2)
    return np.asarray(hull, dtype=np.float64)


def inside_polygon(cols: FloatArray, rows: FloatArray, polygon_px: FloatArray) -> npt.NDArray[
        np.bool_]:
    """(N,) bool: the points lie inside (or on) the (M, 2) polygon."""
    poly = np.asarray(polygon_px, dtype=np.float32).reshape(-1, 1, 2)
    return np.array([cv2.pointPolygonTest(poly, (float(c), float(r)), False) >= 0
                     for c, r in zip(cols, rows, strict=True)], dtype=bool)


def _line_inliers(xy: FloatArray, tolerance: float, seed: int = 0) -> npt.NDArray[np.bool_]:
    """(N,) bool: the points within ``tolerance`` of the line most points lie on."""
    n = xy.shape[0]
    if n < 2:
        return np.ones(n, dtype=bool)
    rng = np.random.default_rng(seed)
    pairs = rng.integers(0, n, size=(300, 2))
    d = xy[pairs[:, 1]] - xy[pairs[:, 0]]
    length = np.linalg.norm(d, axis=1)
    ok = length > 1e-12
    normals = np.stack([-d[ok, 1], d[ok, 0]], axis=1) / length[ok, None]
    if normals.shape[0] == 0:
        return np.ones(n, dtype=bool)
    # (K, N) distances of every point from each candidate line through a sample pair
    dist = np.abs(normals @ xy.T - np.einsum("kj,kj->k", normals, xy[pairs[ok, 0]])[:, None])
    best = dist[int(np.argmax((dist <= tolerance).sum(axis=1)))] <= tolerance
    for _ in range(2):  # refine: total least squares on the inliers, re-select
        centre = xy[best].mean(axis=0)
        _, _, vt = np.linalg.svd(xy[best] - centre, full_matrices=False)
        best = np.abs((xy - centre) @ vt[1]) <= tolerance
    return best


def board_stripe(
    laser: npt.NDArray[np.uint8],
    corners_px: FloatArray,
    K: FloatArray,
    dist: FloatArray,
    *,
    region_px: FloatArray | None = None,
    theta_w: float | None = None,
    model: BpnnModel | None = None,
) -> BoardStripe:
    """The laser line's centres on the board of one view.

    Args:
        laser: (H, W) uint8 laser image, background already subtracted.
        corners_px: (N, 2) (col, row) board corners detected in the view.
        K, dist: camera matrix and distortion (the line is fitted undistorted).
        region_px: (M, 2) polygon of the board's area (:func:`board_region_px`);
            None: the convex hull of ``corners_px``.
        theta_w: the centres' width limit, px; None: :func:`width_limit_px` of the
            stripe on the region, in each orientation.
        model: BPNN weights for the centres' widths (the shipped ones when None).

    Returns:
        The :class:`BoardStripe` (possibly with no centres).
    """
    region = _hull(corners_px) if region_px is None else np.asarray(region_px, dtype=np.float64)
    image = _masked(laser, region)
    best: tuple[int, Orientation, FloatArray, FloatArray, int, float] | None = None
    for orientation in ("horizontal", "vertical"):
        cols, rows, limit = _centres(image, orientation, theta_w, model)
        inside = inside_polygon(cols, rows, region)
        if best is None or int(inside.sum()) > best[0]:
            best = (int(inside.sum()), orientation, cols[inside], rows[inside], cols.size, limit)
    assert best is not None
    on_board, orientation, cols, rows, found, limit = best
    if on_board < 2:
        return BoardStripe(cols, rows, orientation, found, on_board, float("nan"), limit)
    f = float(np.sqrt(K[0, 0] * K[1, 1]))
    xy = normalized_rays(cols, rows, K, dist)[:, :2] * f  # undistorted, px
    keep = _line_inliers(xy, LINE_TOLERANCE_PX)
    centre = xy[keep].mean(axis=0)
    _, _, vt = np.linalg.svd(xy[keep] - centre, full_matrices=False)
    rms = float(np.sqrt(np.mean(((xy[keep] - centre) @ vt[1]) ** 2)))
    return BoardStripe(cols[keep], rows[keep], orientation, found, on_board, rms, limit)
