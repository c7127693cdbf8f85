"""Chessboard targets: corners, camera intrinsics, board poses, pixel rays (OpenCV).

Corner arrays follow OpenCV: (N, 2) float64 (col, row) pixels, the corner of
board index (i, j) at position ``j * columns + i``, i along the columns (fast).
Board frame: corner (i, j) at (i * square_mm, j * square_mm, 0).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

_FIND_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-4)
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 40, 1e-12)


def board_points_mm(columns: int, rows: int, square_mm: float) -> FloatArray:
    """(columns * rows, 3) board-frame corner positions, mm, in OpenCV's order."""
    jj, ii = np.mgrid[0:rows, 0:columns]
    pts = np.zeros((rows * columns, 3))
    pts[:, 0] = ii.ravel() * square_mm
    pts[:, 1] = jj.ravel() * square_mm
    return pts


def find_corners(gray: npt.NDArray[np.uint8], columns: int, rows: int) -> FloatArray | None:
    """Sub-pixel inner corners of a chessboard, or None when it is not found whole.

    Args:
        gray: (H, W) uint8 image.
        columns, rows: inner corners along the board's two sides.

    Returns:
        (columns * rows, 2) float64 (col, row) pixels, or None.
    """
    found, corners = cv2.findChessboardCorners(gray, (columns, rows), flags=_FIND_FLAGS)
    if not found or corners is None:
        return None
    # A half-window of a third of the smallest corner spacing (2..11 px).
    pts = corners.reshape(rows, columns, 2).astype(np.float64)
    spacing = min(float(np.min(np.linalg.norm(np.diff(pts, axis=1), axis=2))),
                  float(np.min(np.linalg.norm(np.diff(pts, axis=0), axis=2))))
    half = int(np.clip(spacing / 3.0, 2, 11))
    refined = cv2.cornerSubPix(gray, corners.astype(np.float32), (half, half), (-1, -1),
                               _SUBPIX_CRITERIA)
    return np.asarray(refined, dtype=np.float64).reshape(-1, 2)


@dataclass(frozen=True)
class CameraFit:
    """Intrinsics from chessboard views (``cv2.calibrateCameraExtended``).

    Attributes:
        K: (3, 3) camera matrix.
        dist: (5,) OpenCV distortion (k1, k2, p1, p2, k3).
        rms_px: RMS reprojection error over the corners of the used views, px.
        view_rms_px: (V,) RMS reprojection error of each view, px (dropped views
            measured against the final intrinsics with their own solvePnP pose).
        used: (V,) bool, the views the final fit used.
        drop_limit_px: (V,) the RMS limit a dropped view exceeded when it was
            dropped, px; NaN for the views used.
        std_intrinsics: (4,) standard deviations of fx, fy, cx, cy, px.
        rvecs, tvecs: (V, 3) board -> camera poses (Rodrigues vector, mm).
    """

    K: FloatArray
    dist: FloatArray
    rms_px: float
    view_rms_px: FloatArray
    used: npt.NDArray[np.bool_]
    drop_limit_px: FloatArray
    std_intrinsics: FloatArray
    rvecs: FloatArray
    tvecs: FloatArray


def reprojection_rms_px(
    object_mm: FloatArray, image_px: FloatArray, rvec: FloatArray, tvec: FloatArray,
    K: FloatArray, dist: FloatArray,
) -> float:
    """RMS distance between detected corners and the reprojected board corners, px."""
    projected, _ = cv2.projectPoints(object_mm, rvec, tvec, K, dist)
    err = projected.reshape(-1, 2) - image_px
    return float(np.sqrt(np.mean(np.sum(err**2, axis=1))))


RADIAL_ONLY = cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3
"""``calibrate_camera`` flags of a radial-only lens model (k1, k2; p1 = p2 = k3 = 0)."""


def _calibrate(
    object_mm: Sequence[FloatArray], image_px: Sequence[FloatArray], size_wh: tuple[int, int],
    flags: int = 0,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    obj = [np.asarray(o, dtype=np.float32) for o in object_mm]
    img = [np.asarray(p, dtype=np.float32).reshape(-1, 1, 2) for p in image_px]
    # the initial K and dist are ignored without CALIB_USE_INTRINSIC_GUESS
    _, K, dist, rvecs, tvecs, std_in, _, _ = cv2.calibrateCameraExtended(
        obj, img, size_wh, np.eye(3), np.zeros(5), flags=flags)
    return (np.asarray(K, dtype=np.float64), np.asarray(dist, dtype=np.float64).ravel()[:5],
            np.asarray(std_in, dtype=np.float64).ravel()[:4],
            np.asarray(rvecs, dtype=np.float64).reshape(-1, 3),
            np.asarray(tvecs, dtype=np.float64).reshape(-1, 3))


def calibrate_camera(
    object_mm: Sequence[FloatArray],
    image_px: Sequence[FloatArray],
    size_wh: tuple[int, int],
    *,
    outlier_factor: float = 3.0,
    outlier_floor_px: float = 0.5,
    min_views: int = 3,
    flags: int = 0,
) -> CameraFit:
    """Intrinsics and distortion from chessboard views, outlier views dropped.

    A view whose RMS reprojection error exceeds ``max(outlier_factor * median,
    outlier_floor_px)`` is dropped and the camera calibrated again without it
    (repeated until no view is dropped, keeping at least ``min_views``).

    Args:
        object_mm: V arrays (N_v, 3) of board-frame corners, mm.
        image_px: V arrays (N_v, 2) of detected (col, row) corners, px.
        size_wh: image (width, height), px.
        outlier_factor, outlier_floor_px: the outlier rule above.
        min_views: fewest views a fit may use.
        flags: OpenCV calibration flags (0: k1, k2, p1, p2, k3; :data:`RADIAL_ONLY`).

    Returns:
        The :class:`CameraFit`; per-view errors are true RMS distances
        (``cv2.projectPoints``), not only OpenCV's summary.
    """
    obj, img = list(object_mm), list(image_px)
    if len(obj) < min_views:
        raise ValueError(f"{len(obj)} board views; intrinsics need at least {min_views}")
    used = np.ones(len(obj), dtype=bool)
    drop_limit = np.full(len(obj), np.nan)
    while True:
        keep = [int(i) for i in np.flatnonzero(used)]
        K, dist, std_in, rv, tv = _calibrate([obj[i] for i in keep], [img[i] for i in keep],
                                             size_wh, flags)
        rvecs, tvecs = np.zeros((used.size, 3)), np.zeros((used.size, 3))
        rvecs[keep], tvecs[keep] = rv, tv
        for i in np.flatnonzero(~used):
            rvecs[i], tvecs[i] = board_pose(obj[int(i)], img[int(i)], K, dist)
        view_rms = np.array([reprojection_rms_px(obj[i], img[i], rvecs[i], tvecs[i], K, dist)
                             for i in range(used.size)])
        limit = max(outlier_factor * float(np.median(view_rms[used])), outlier_floor_px)
        worse = used & (view_rms > limit)
        if not worse.any() or used.sum() - worse.sum() < min_views:
            break
        used &= ~worse
        drop_limit[worse] = limit
    sq = sum(float(view_rms[i]) ** 2 * len(img[i]) for i in keep)
    rms = float(np.sqrt(sq / sum(len(img[i]) for i in keep)))
    return CameraFit(K=K, dist=dist, rms_px=rms, view_rms_px=view_rms, used=used,
                     drop_limit_px=drop_limit, std_intrinsics=std_in, rvecs=rvecs, tvecs=tvecs)


def board_pose(
    object_mm: FloatArray, image_px: FloatArray, K: FloatArray, dist: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Board -> camera pose by ``cv2.solvePnP``: (rvec (3,), tvec (3,) mm)."""
    ok, rvec, tvec = cv2.solvePnP(np.asarray(object_mm, dtype=np.float64),
                                  np.asarray(image_px, dtype=np.float64).reshape(-1, 1, 2),
                                  K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise ValueError("solvePnP found no board pose")
    return np.asarray(rvec, dtype=np.float64).ravel(), np.asarray(tvec, dtype=np.float64).ravel()


def board_plane_camera(rvec: FloatArray, tvec: FloatArray) -> tuple[FloatArray, float]:
    """The board plane in the camera frame: ``n . X_c = d_mm`` with ``d_mm > 0``.

    Returns:
        (n (3,), d_mm): ``n`` is the board's unit normal pointing away from the
        optical centre, ``d_mm`` the distance from the optical centre to the plane.
    """
    R, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))
    n = np.asarray(R[:, 2], dtype=np.float64)
    d = float(n @ tvec)
    return (n, d) if d > 0 else (-n, -d)


def board_normal_toward_camera(rvec: FloatArray, tvec: FloatArray) -> FloatArray:
    """(3,) unit normal of the board plane pointing toward the optical centre."""
    n, _ = board_plane_camera(rvec, tvec)
    return -n


def normalized_rays(
    cols: npt.ArrayLike, rows: npt.ArrayLike, K: FloatArray, dist: FloatArray
) -> FloatArray:
    """Undistorted viewing rays ``(x, y, 1)`` of pixels, camera frame.

    Args:
        cols, rows: (N,) pixel coordinates.
        K: (3, 3) camera matrix; dist: OpenCV distortion coefficients.

    Returns:
        (N, 3) rays with z = 1; exactly the pinhole formula when ``dist`` is all zero.
    """
    c = np.asarray(cols, dtype=np.float64).ravel()
    r = np.asarray(rows, dtype=np.float64).ravel()
    d = np.asarray(dist, dtype=np.float64).ravel()
    if c.size == 0 or not np.any(d):
        x, y = (c - K[0, 2]) / K[0, 0], (r - K[1, 2]) / K[1, 1]
    else:
        src = np.stack([c, r], axis=-1).reshape(-1, 1, 2)
        und = cv2.undistortPoints(src, K, d, None, None, None,
                                  _UNDISTORT_CRITERIA).reshape(-1, 2)
        x, y = und[:, 0], und[:, 1]
    return np.stack([x, y, np.ones_like(x)], axis=-1)
