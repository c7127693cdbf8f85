"""A calibration set made from the real Ciclop images (tests/data/real_calibration):
the real laser view, a copy of it with the board masked away from the line, and
laser lines painted on real board views.

The real images hold one laser pose only, and a laser plane needs three views: the
other laser views are real board frames with a line painted on them, where a plane P
meets each board. P is built from the real images alone, without the calibration
code: it holds the real line of ``pattern.png`` (found per row, the board's pose by
OpenCV) and is turned as near as it can be to the plane of Horus's own laser points
(``laser_on_pattern_points.ply``) about that line. The masked copy replaces the
laser image by its laser-off frame over the board's squares and one more square
around: its line lies off the board only.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from plyfile import PlyData

REAL = Path(__file__).resolve().parents[1] / "data" / "real_calibration"
COLUMNS, ROWS, SQUARE_MM = 11, 6, 13.0
PATTERN, LASER = "pattern.png", "pattern_laser-0-255-255-8.png"
LASER_OFF = "pattern_laser-background-0-255-255-8.png"
PAINTED = (3, 7, 15)
"""The real frames that get a painted line (the plane crosses their squares)."""
MASKED = "masked_laser.png"


@dataclass(frozen=True)
class RealSet:
    """The manifest written, the plane painted (n . X_c = d, camera frame) and names."""

    manifest: Path
    plane: tuple[np.ndarray, float]
    K: np.ndarray
    dist: np.ndarray
    views: list[dict[str, Any]]


def _object_points() -> np.ndarray:
    j, i = np.mgrid[0:ROWS, 0:COLUMNS]
    return np.stack([i.ravel(), j.ravel(), np.zeros(i.size)], axis=1) * SQUARE_MM


def _corners(gray: np.ndarray) -> np.ndarray:
    found, corners = cv2.findChessboardCorners(
        gray, (COLUMNS, ROWS), flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    assert found
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
    return np.asarray(cv2.cornerSubPix(gray, corners, (7, 7), (-1, -1), crit)).reshape(-1, 2)


def _pose(gray: np.ndarray, K: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ok, rvec, tvec = cv2.solvePnP(_object_points(), _corners(gray), K, dist)
    assert ok
    R, _ = cv2.Rodrigues(rvec)
    return R, tvec.ravel()


def _rays(cols: np.ndarray, rows: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    pts = np.stack([cols, rows], axis=1).astype(np.float64).reshape(-1, 1, 2)
    xy = cv2.undistortPoints(pts, K, dist, criteria=(cv2.TERM_CRITERIA_COUNT
                                                     | cv2.TERM_CRITERIA_EPS, 50, 1e-9))
    xy = xy.reshape(-1, 2)
    return np.column_stack([xy, np.ones(len(xy))])


def _on_board(rays: np.ndarray, R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera points and board (u, v) where the rays meet the board plane."""
    n = R[:, 2]
    X = rays * ((n @ t) / (rays @ n))[:, None]
    return X, (X - t) @ R


def _real_line(K: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(point, unit direction) of the real laser line on pattern.png's board, camera frame:
    per image row the brightest pixel of laser minus laser-off (red) on the board's
    inner corners' field, the rows of the brighter of the two lines."""
    R, t = _pose(cv2.imread(str(REAL / PATTERN), cv2.IMREAD_GRAYSCALE), K, dist)
    on = cv2.imread(str(REAL / LASER))[..., 2].astype(np.int16)
    off = cv2.imread(str(REAL / LASER_OFF))[..., 2].astype(np.int16)
    diff = np.clip(on - off, 0, 255)
    rows = np.arange(diff.shape[0])
    cols = np.argmax(diff, axis=1)
    lit = diff[rows, cols] > 100
    X, uv = _on_board(_rays(cols[lit], rows[lit], K, dist), R, t)
    inside = ((uv[:, 0] > 0) & (uv[:, 0] < (COLUMNS - 1) * SQUARE_MM)
              & (uv[:, 1] > 0) & (uv[:, 1] < (ROWS - 1) * SQUARE_MM))
    # The frame shows both of the Ciclop's lasers: the brighter line, upright on the
    # board (along its v), holds most rows; the rows of the other one are left out.
    main = inside & (np.abs(uv[:, 0] - np.median(uv[inside, 0])) < 3.0)
    X = X[main]
    centre = np.median(X, axis=0)
    _, _, vt = np.linalg.svd(X - centre)
    return centre, vt[0]


def _horus_normal() -> np.ndarray:
    v = PlyData.read(str(REAL / "laser_on_pattern_points.ply"))["vertex"]
    pts = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
    _, _, vt = np.linalg.svd(pts - pts.mean(axis=0))
    return np.asarray(vt[2])


def painted_plane(K: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, float]:
    """P: through the real line, its normal the Horus normal made perpendicular to it."""
    p0, u = _real_line(K, dist)
    n_h = _horus_normal()
    n = n_h - (n_h @ u) * u
    n /= np.linalg.norm(n)
    d = float(n @ p0)
    return (n, d) if d > 0 else (-n, -d)


def paint(frame: np.ndarray, K: np.ndarray, dist: np.ndarray,
          plane: tuple[np.ndarray, float]) -> tuple[np.ndarray, np.ndarray]:
    """(laser on, laser off) BGR images of a real board frame: the room dimmed to 30 %,
    and the plane's line on the board's squares as a red Gaussian (sigma 0.25 mm)."""
    R, t = _pose(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY), K, dist)
    rows, cols = np.mgrid[0:frame.shape[0], 0:frame.shape[1]]
    X, uv = _on_board(_rays(cols.ravel(), rows.ravel(), K, dist), R, t)
    inside = ((uv[:, 0] >= -SQUARE_MM) & (uv[:, 0] <= COLUMNS * SQUARE_MM)
              & (uv[:, 1] >= -SQUARE_MM) & (uv[:, 1] <= ROWS * SQUARE_MM))
    n, d = plane
    stripe = np.where(inside, 220.0 * np.exp(-0.5 * ((X @ n - d) / 0.25) ** 2), 0.0)
    off = np.round(frame * 0.3).astype(np.uint8)
    on = off.copy()
    on[..., 2] = np.clip(off[..., 2] + stripe.reshape(frame.shape[:2]), 0, 255).astype(np.uint8)
    return on, off


def mask_board(K: np.ndarray, dist: np.ndarray, *, grow_squares: float = 2.0) -> np.ndarray:
    """The real laser image with its laser-off frame's pixels over the board's squares
    grown by ``grow_squares`` squares: the line is left off the board only."""
    R, t = _pose(cv2.imread(str(REAL / PATTERN), cv2.IMREAD_GRAYSCALE), K, dist)
    g = grow_squares * SQUARE_MM
    x0, x1, y0, y1 = -g, (COLUMNS - 1) * SQUARE_MM + g, -g, (ROWS - 1) * SQUARE_MM + g
    s = np.linspace(0.0, 1.0, 32)
    outline = np.concatenate([np.stack([x0 + (x1 - x0) * s, np.full_like(s, y0)], 1),
                              np.stack([np.full_like(s, x1), y0 + (y1 - y0) * s], 1),
                              np.stack([x1 - (x1 - x0) * s, np.full_like(s, y1)], 1),
                              np.stack([np.full_like(s, x0), y1 - (y1 - y0) * s], 1)])
    px, _ = cv2.projectPoints(np.column_stack([outline, np.zeros(len(outline))]),
                              cv2.Rodrigues(R)[0], t, K, dist)
    mask = np.zeros(cv2.imread(str(REAL / PATTERN)).shape[:2], np.uint8)
    cv2.fillPoly(mask, [np.round(px).astype(np.int32).reshape(-1, 1, 2)], 1)
    on, off = cv2.imread(str(REAL / LASER)), cv2.imread(str(REAL / LASER_OFF))
    return np.where(mask[..., None] > 0, off, on)


def board_views() -> list[dict[str, Any]]:
    """The set's views before painting: the real frames not painted, then the laser views."""
    views: list[dict[str, Any]] = [{"board": str(REAL / f"frame{i}.jpg")} for i in range(16)
                                   if i not in PAINTED]
    views += [{"board": str(REAL / f"frame{i}.jpg"), "laser": f"on{i}.png",
               "laser_off": f"off{i}.png"} for i in PAINTED]
    views.append({"board": str(REAL / PATTERN), "laser": str(REAL / LASER),
                  "laser_off": str(REAL / LASER_OFF)})
    views.append({"board": str(REAL / PATTERN), "laser": MASKED,
                  "laser_off": str(REAL / LASER_OFF)})
    return views


def camera_manifest(folder: Path) -> Path:
    """A camera-only manifest of the set's board images, in its order: its intrinsics
    are the set's (the laser images take no part in them)."""
    path = folder / "camera.json"
    path.write_text(json.dumps({"pattern": {"columns": COLUMNS, "rows": ROWS,
                                            "square_mm": SQUARE_MM},
                                "views": [{"board": v["board"]} for v in board_views()]}))
    return path


def make_real_set(folder: Path, K: np.ndarray, dist: np.ndarray) -> RealSet:
    """Write the set into ``folder`` for the camera (K, dist) calibrated from
    :func:`camera_manifest`."""
    plane = painted_plane(K, dist)
    for i in PAINTED:
        frame = cv2.imread(str(REAL / f"frame{i}.jpg"))
        on, off = paint(frame, K, dist, plane)
        assert cv2.imwrite(str(folder / f"on{i}.png"), on)
        assert cv2.imwrite(str(folder / f"off{i}.png"), off)
    assert cv2.imwrite(str(folder / MASKED), mask_board(K, dist))
    views = board_views()
    manifest = folder / "manifest.json"
    manifest.write_text(json.dumps({"pattern": {"columns": COLUMNS, "rows": ROWS,
                                                "square_mm": SQUARE_MM},
                                    "laser_channel": "red", "views": views}))
    return RealSet(manifest, plane, K, dist, views)
