"""The laser line on the board: stripe centres, kept inside the board, on one line.

The stripe may run across the columns or down the rows (a portrait camera, as
on the Ciclop); both are tried and the orientation that puts more centres on the
board wins. Of those, the centres on one straight line in the undistorted image
are kept (a plane meets the board plane in a line): a second laser or a
reflection leaves points off it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
import numpy.typing as npt

from stripescan.geometry.chessboard import normalized_rays
from stripescan.stripe import BpnnModel, extract_centers

FloatArray = npt.NDArray[np.float64]
Orientation = Literal["horizontal", "vertical"]

LINE_TOLERANCE_PX = 2.0
"""A centre farther than this from the board's laser line is not on it, px."""


@dataclass(frozen=True)
class BoardStripe:
    """Stripe centres of one laser image on the board.

    Attributes:
        cols, rows: (N,) float64 pixel coordinates of the centres kept.
        orientation: "horizontal" (across the columns) or "vertical" (down the rows).
        found: centres of the whole image in that orientation.
        on_board: of those, inside the board's quadrilateral.
        line_rms_px: RMS distance of the kept centres from their line, px.
    """

    cols: FloatArray
    rows: FloatArray
    orientation: Orientation
    found: int
    on_board: int
    line_rms_px: float

    @property
    def count(self) -> int:
        return int(self.cols.size)


def _centres(image: npt.NDArray[np.uint8], orientation: Orientation,
             model: BpnnModel | None) -> tuple[FloatArray, FloatArray]:
    """(cols, rows) of the image's stripe centres in one orientation."""
    if orientation == "horizontal":
        c = extract_centers(image, model=model)
        return c.columns.astype(np.float64), c.rows
    c = extract_centers(np.ascontiguousarray(image.T), model=model)
    return c.rows, c.columns.astype(np.float64)


def inside_board(cols: FloatArray, rows: FloatArray, corners_px: FloatArray) -> npt.NDArray[
        np.bool_]:
    """(N,) bool: the points lie inside the convex hull of the board's corners."""
    hull = cv2.convexHull(np.asarray(corners_px, dtype=np.float32)).reshape(-1, 2)
    return np.array([cv2.pointPolygonTest(hull, (float(c), float(r)), False) >= 0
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
    model: BpnnModel | None = None,
) -> BoardStripe:
    """The laser line's centres on the board of one view.

    Args:
        laser: (H, W) uint8 laser image, background already subtracted.
        corners_px: (N, 2) (col, row) board corners detected in the view.
        K, dist: camera matrix and distortion (the line is fitted undistorted).
        model: BPNN weights for the centres' widths (the shipped ones when None).

    Returns:
        The :class:`BoardStripe` (possibly with no centres).
    """
    best: tuple[int, Orientation, FloatArray, FloatArray, int] | None = None
    for orientation in ("horizontal", "vertical"):
        cols, rows = _centres(laser, orientation, model)
        inside = inside_board(cols, rows, corners_px)
        if best is None or int(inside.sum()) > best[0]:
            best = (int(inside.sum()), orientation, cols[inside], rows[inside], cols.size)
    assert best is not None
    on_board, orientation, cols, rows, found = best
    if on_board < 2:
        return BoardStripe(cols, rows, orientation, found, on_board, float("nan"))
    f = float(np.sqrt(K[0, 0] * K[1, 1]))
    xy = normalized_rays(cols, rows, K, dist)[:, :2] * f  # undistorted, px
    keep = _line_inliers(xy, LINE_TOLERANCE_PX)
    centre = xy[keep].mean(axis=0)
    _, _, vt = np.linalg.svd(xy[keep] - centre, full_matrices=False)
    rms = float(np.sqrt(np.mean(((xy[keep] - centre) @ vt[1]) ** 2)))
    return BoardStripe(cols[keep], rows[keep], orientation, found, on_board, rms)
