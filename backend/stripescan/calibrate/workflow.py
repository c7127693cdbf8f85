"""``run_calibration``: intrinsics, laser plane and scan direction from a manifest.

Steps: the chessboard in every board image (``geometry.chessboard``); the camera
from all boards found, outlier views dropped; the laser views' board poses
(solvePnP); their stripe centres on the board (:mod:`.stripes`) as undistorted
rays meeting the board plane; the laser plane through all those points
(RANSAC, then least squares); the scan direction from the board origins of each
placement against stage_mm; the sensor frame (``geometry.sensorframe``).
"""

from __future__ import annotations

import dataclasses
import datetime as dt
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from stripescan.calibrate.manifest import CalibrationError, Manifest, read_manifest
from stripescan.calibrate.result import CalibrationResult, ViewReport
from stripescan.calibrate.sensor import laser_and_stage, read_image
from stripescan.calibrate.turntablefit import TurntableResult, fit_turntable
from stripescan.geometry.calibration import Calibration
from stripescan.geometry.chessboard import (
    RADIAL_ONLY,
    CameraFit,
    board_points_mm,
    calibrate_camera,
    find_corners,
)
from stripescan.geometry.sensorframe import measured_calibration
from stripescan.geometry.turntable import turntable_calibration

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class CalibrationLimits:
    """What a calibration needs, and what it refuses.

    Attributes:
        min_board_views: fewest views with a chessboard found, for the intrinsics.
        min_laser_views: fewest laser views whose line is on the board, for the plane.
        min_spread_deg: the board normals must spread over at least this angle.
        max_plane_sigma_mm: largest accepted RMS residual of the laser plane, mm.
        ransac_threshold_mm: inlier distance of the laser-plane RANSAC, mm.
        min_line_points: fewest stripe centres on the board of a laser view (fewer: the
            view is dropped).
        outlier_factor, outlier_floor_px: a view is dropped when its RMS error is
            above max(factor x median, floor).
        max_placement_rotation_deg: views of one placement may differ in rotation
            by at most this much (the stage translates the board only).
    """

    min_board_views: int = 3
    min_laser_views: int = 3
    min_spread_deg: float = 3.0
    max_plane_sigma_mm: float = 0.5
    ransac_threshold_mm: float = 1.0
    min_line_points: int = 20
    outlier_factor: float = 3.0
    outlier_floor_px: float = 0.5
    max_placement_rotation_deg: float = 1.0


def _boards(m: Manifest) -> tuple[list[FloatArray | None], tuple[int, int]]:
    """Corners of each view's board (None: not found) and the image size (w, h)."""
    corners: list[FloatArray | None] = []
    size: tuple[int, int] | None = None
    found_in: dict[Path, FloatArray | None] = {}  # each image read and searched once
    for view in m.views:
        if view.board in found_in:
            corners.append(found_in[view.board])
            continue
        gray = read_image(view.board, "board image")
        wh = (gray.shape[1], gray.shape[0])
        if size is not None and wh != size:
            raise CalibrationError(f"board image {view.board.name} is {wh[0]} x {wh[1]} px, "
                                   f"the first one {size[0]} x {size[1]} px")
        size = wh
        found_in[view.board] = find_corners(gray, m.pattern.columns, m.pattern.rows)
        corners.append(found_in[view.board])
    assert size is not None
    p = m.pattern
    found = [c for c in corners if c is not None]
    if not found:
        raise CalibrationError(f"no chessboard of {p.columns} x {p.rows} inner corners found "
                               f"in any of the {len(corners)} views")
    for view, c in zip(m.views, corners, strict=True):
        if c is None and view.laser is not None:
            raise CalibrationError(f"laser view {view.name}: no chessboard of {p.columns} x "
                                   f"{p.rows} inner corners found in its board image")
    return corners, size


def _spread_deg(normals: FloatArray) -> float:
    """Largest angle between two of the (V, 3) unit normals, deg."""
    cos = np.clip(np.abs(normals @ normals.T), -1.0, 1.0)
    return float(np.degrees(np.arccos(cos.min())))


def _normal(rvec: FloatArray) -> FloatArray:
    R, _ = cv2.Rodrigues(rvec)
    return np.asarray(R[:, 2], dtype=np.float64)


def _camera(m: Manifest, corners: list[FloatArray | None], size: tuple[int, int],
            limits: CalibrationLimits) -> tuple[CameraFit, list[int]]:
    idx = [i for i, c in enumerate(corners) if c is not None]
    # Views naming the same board image share its corners: it is fitted once, and its
    # pose and error are theirs (the joint fit's cost grows faster than its views).
    slot: dict[Path, int] = {}
    image: list[FloatArray] = []
    for i in idx:
        corner = corners[i]
        if m.views[i].board not in slot and corner is not None:
            slot[m.views[i].board] = len(image)
            image.append(corner)
    if len(slot) < limits.min_board_views:
        n = len(slot)
        shared = "" if n == len(idx) else f" ({len(idx)} views of {n} image{'s' * (n != 1)})"
        raise CalibrationError(
            f"only {n} board view{'s' if n != 1 else ''} with a chessboard found{shared}; "
            f"the intrinsics need at least {limits.min_board_views}")
    obj = board_points_mm(m.pattern.columns, m.pattern.rows, m.pattern.square_mm)
    try:
        fit = calibrate_camera([obj] * len(image), image, size,
                               outlier_factor=limits.outlier_factor,
                               outlier_floor_px=limits.outlier_floor_px,
                               min_views=limits.min_board_views,
                               flags=RADIAL_ONLY if m.distortion == "radial" else 0)
    except (ValueError, cv2.error) as exc:
        raise CalibrationError(f"camera calibration failed: {exc}") from None
    of = np.array([slot[m.views[i].board] for i in idx], dtype=np.int64)
    fit = dataclasses.replace(fit, view_rms_px=fit.view_rms_px[of], used=fit.used[of],
                              drop_limit_px=fit.drop_limit_px[of], rvecs=fit.rvecs[of],
                              tvecs=fit.tvecs[of])
    spread = _spread_deg(np.array([_normal(r) for r in fit.rvecs[fit.used]]))
    if spread < limits.min_spread_deg:
        raise CalibrationError(
            f"all {int(fit.used.sum())} board views are parallel (normals within "
            f"{spread:.1f} deg; at least {limits.min_spread_deg:g} needed): tilt the board")
    return fit, idx


def _view_reports(m: Manifest, corners: list[FloatArray | None], fit: CameraFit,
                  idx: list[int], limits: CalibrationLimits) -> list[ViewReport]:
    reports: list[ViewReport] = []
    k = {v: j for j, v in enumerate(idx)}
    for i, view in enumerate(m.views):
        if corners[i] is None:
            reports.append(ViewReport(view.name, None, False, "board not found"))
            continue
        rms = float(fit.view_rms_px[k[i]])
        used = bool(fit.used[k[i]])
        limit = float(fit.drop_limit_px[k[i]])
        reason = "" if used else (f"outlier: rms {rms:.3f} px > {limit:.3f} px "
                                  f"(max of {limits.outlier_factor:g} x median, "
                                  f"{limits.outlier_floor_px:g} px)")
        reports.append(ViewReport(view.name, rms, used, reason))
    return reports


def run_calibration(
    manifest_path: str | Path, *, limits: CalibrationLimits | None = None
) -> CalibrationResult:
    """Calibrate the camera (and, with laser views, the sensor) from a manifest.

    Raises:
        CalibrationError: bad manifest, missing or corrupt image, board not found,
            too few views, degenerate poses, or a laser plane above the sigma limit.
    """
    limits = limits or CalibrationLimits()
    m = read_manifest(manifest_path)
    corners, size = _boards(m)
    fit, idx = _camera(m, corners, size, limits)
    reports = _view_reports(m, corners, fit, idx, limits)
    laser = [i for i, v in enumerate(m.views) if v.laser is not None]
    plane = sigma = scan_dir = stage_top = None
    calibration: Calibration | None = None
    points = np.zeros((0, 3))
    stripes: dict[int, FloatArray] = {}
    if laser:
        sensor = laser_and_stage(m, corners, fit.K, fit.dist, laser, limits)
        reports = [r if i not in sensor.lines else replace(
            r, laser_points=sensor.lines[i].points_c.shape[0], stripe=sensor.lines[i].orientation,
            laser_reason=sensor.lines[i].reason,
            width_limit_px=sensor.lines[i].width_limit_px) for i, r in enumerate(reports)]
        plane, sigma, points = sensor.plane, sensor.sigma_mm, sensor.points
        stripes = sensor.stripes_px
        scan_dir, stage_top = sensor.scan_dir_c, sensor.stage_top
        if m.turntable is None:
            try:
                calibration = measured_calibration(
                    fit.K, fit.dist, size, laser_normal_c=plane[0], laser_d_mm=plane[1],
                    stage_up_c=sensor.stage_up_c, stage_height_mm=sensor.stage_height_mm,
                    scan_dir_c=scan_dir)
            except ValueError as exc:
                raise CalibrationError(str(exc)) from None
    turntable = None
    if m.turntable is not None:
        turntable, reports = _turntable(m, corners, fit, idx, plane, reports)
        if plane is not None:
            calibration = turntable_calibration(
                (float(fit.K[0, 0]), float(fit.K[1, 1]), float(fit.K[0, 2]), float(fit.K[1, 2])),
                tuple(float(v) for v in fit.dist), width=size[0], height=size[1],
                laser_normal_c=plane[0], laser_d_mm=plane[1], turntable=turntable.turntable)
            stage_top = "turntable"
    return CalibrationResult(
        calibration=calibration, K=fit.K, dist=fit.dist, size_wh=size,
        std_intrinsics=fit.std_intrinsics, rms_px=fit.rms_px, views=tuple(reports),
        laser_plane_camera=plane, plane_sigma_mm=sigma, laser_points=points,
        scan_dir_camera=scan_dir, stage_top=stage_top, manifest=m.path.name,
        created=dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        corners_px=tuple(corners), stripes_px=stripes, turntable=turntable,
    )


def _turntable(m: Manifest, corners: list[FloatArray | None], fit: CameraFit, idx: list[int],
               plane: tuple[FloatArray, float] | None, reports: list[ViewReport]
               ) -> tuple[TurntableResult, list[ViewReport]]:
    """The turntable's axis, and the view reports with their axis residuals."""
    used = [False] * len(m.views)
    for k, i in enumerate(idx):
        used[i] = bool(fit.used[k])
    result = fit_turntable(m, corners, fit.K, fit.dist, used, plane)
    by_view = {v.view: v for v in result.views}
    out = []
    for i, r in enumerate(reports):
        deg = m.views[i].turntable_deg
        v = by_view.get(i)
        out.append(r if deg is None else replace(
            r, turntable_deg=deg, axis_rms_px=None if v is None else v.rms_px,
            axis_rms_mm=None if v is None else v.rms_mm))
    return result, out
