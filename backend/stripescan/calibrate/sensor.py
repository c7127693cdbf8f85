"""The laser plane, the stage top and the scan direction, in the camera frame."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
import numpy.typing as npt

from stripescan.calibrate.manifest import CalibrationError, Manifest, ViewSpec
from stripescan.calibrate.stripes import board_region_px, board_stripe
from stripescan.geometry.chessboard import (
    board_plane_camera,
    board_points_mm,
    board_pose,
    normalized_rays,
)
from stripescan.geometry.planefit import fit_motion, fit_plane_ransac, intersect_rays_plane
from stripescan.imageio import ImageReadError, read_stripe_image

if TYPE_CHECKING:
    from stripescan.calibrate.workflow import CalibrationLimits

FloatArray = npt.NDArray[np.float64]


def read_image(file: Path, what: str, **kwargs: object) -> npt.NDArray[np.uint8]:
    try:
        return read_stripe_image(file, **kwargs)  # type: ignore[arg-type]
    except ImageReadError as exc:
        raise CalibrationError(f"{what} {file.name}: {exc}") from None




def laser_image(m: Manifest, view: ViewSpec) -> npt.NDArray[np.uint8]:
    """The view's laser image in the manifest's channel, minus its laser-off frame."""
    assert view.laser is not None
    image = read_image(view.laser, "laser image", channel=m.laser_channel)
    if view.laser_off is None:
        return image
    background = read_image(view.laser_off, "laser-off image", channel=m.laser_channel)
    if background.shape != image.shape:
        raise CalibrationError(f"laser-off image {view.laser_off.name} does not match the "
                               f"size of {view.laser.name}")
    return np.clip(image.astype(np.int16) - background, 0, 255).astype(np.uint8)


@dataclass(frozen=True)
class LaserLine:
    """One laser view's line on its board.

    Attributes:
        points_c: (N, 3) camera-frame points of the line on the board plane, mm.
        centres_px: (N, 2) pixel (col, row) centres they came from.
        orientation: "horizontal" or "vertical" (how the stripe ran).
        width_limit_px: the theta_w the centres were extracted with, px.
        reason: why the view is dropped ("" when it is used).
    """

    points_c: FloatArray
    centres_px: FloatArray
    orientation: str
    width_limit_px: float
    reason: str = ""


def laser_line(m: Manifest, view: ViewSpec, corners: FloatArray, K: FloatArray,
               dist: FloatArray, limits: CalibrationLimits) -> LaserLine:
    """The view's laser line on its board's area (:func:`board_region_px`): its points,
    or the reason it is dropped (too few centres there)."""
    p = m.pattern
    obj = board_points_mm(p.columns, p.rows, p.square_mm)
    rvec, tvec = board_pose(obj, corners, K, dist)
    region = board_region_px(p.columns, p.rows, p.square_mm, p.board_margin_mm, rvec, tvec,
                             K, dist)
    stripe = board_stripe(laser_image(m, view), corners, K, dist, region_px=region)
    centres_px = np.stack([stripe.cols, stripe.rows], axis=1)
    if stripe.count < limits.min_line_points:
        where = ("board and its margin" if p.board_margin_mm is not None
                 else "board (its squares; give pattern.board_margin_mm for the paper around)")
        return LaserLine(np.zeros((0, 3)), centres_px, stripe.orientation,
                         stripe.width_limit_px,
                         f"{stripe.count} stripe centres on the {where}, at least "
                         f"{limits.min_line_points} needed: the laser line misses the board")
    n, d = board_plane_camera(rvec, tvec)
    rays = normalized_rays(stripe.cols, stripe.rows, K, dist)
    return LaserLine(intersect_rays_plane(rays, n, d), centres_px, stripe.orientation,
                     stripe.width_limit_px)


@dataclass(frozen=True)
class SensorFit:
    """The laser views' results, camera frame.

    Attributes:
        plane: (normal (3,), d_mm) of the laser plane, d > 0.
        sigma_mm: RMS distance of the inlier points from the plane, mm.
        points: (N, 3) inlier laser points, mm.
        lines: laser view index -> its :class:`LaserLine` (used or dropped).
        stripes_px: used view index -> (N, 2) pixel (col, row) stripe centres on its board.
        stage_up_c, stage_height_mm: the stage top ``n . X_c = h``, n toward the camera.
        stage_top: "reference view" or "first laser view".
        scan_dir_c: (3,) unit scan direction (``X_s = X_p - stage_mm * scan_dir``), or None.
    """

    plane: tuple[FloatArray, float]
    sigma_mm: float
    points: FloatArray
    lines: dict[int, LaserLine]
    stripes_px: dict[int, FloatArray]
    stage_up_c: FloatArray
    stage_height_mm: float
    stage_top: str
    scan_dir_c: FloatArray | None


def _poses(m: Manifest, corners: list[FloatArray | None], K: FloatArray, dist: FloatArray
           ) -> dict[int, tuple[FloatArray, FloatArray]]:
    obj = board_points_mm(m.pattern.columns, m.pattern.rows, m.pattern.square_mm)
    return {i: board_pose(obj, c, K, dist) for i, c in enumerate(corners) if c is not None}


def _check_spread(views: list[int], poses: dict[int, tuple[FloatArray, FloatArray]],
                  limits: CalibrationLimits) -> None:
    normals = np.array([board_plane_camera(*poses[i])[0] for i in views])
    cos = np.clip(np.abs(normals @ normals.T), 0.0, 1.0)
    spread = float(np.degrees(np.arccos(cos.min())))
    if spread < limits.min_spread_deg:
        raise CalibrationError(
            f"the {len(views)} laser views' boards are parallel (normals within {spread:.1f} "
            f"deg; at least {limits.min_spread_deg:g} needed): the laser lines do not span a "
            "plane; tilt the board between placements")


def _scan_direction(m: Manifest, poses: dict[int, tuple[FloatArray, FloatArray]],
                    limits: CalibrationLimits) -> FloatArray | None:
    """The scan direction from each placement's board origins against stage_mm."""
    groups: dict[str, list[int]] = {}
    for i, view in enumerate(m.views):
        if view.stage_mm is not None and i in poses:
            groups.setdefault(view.placement, []).append(i)
    series = []
    for name, views in groups.items():
        if len({m.views[i].stage_mm for i in views}) < 2:
            continue
        R0, _ = cv2.Rodrigues(poses[views[0]][0])
        for i in views[1:]:
            Ri, _ = cv2.Rodrigues(poses[i][0])
            angle = float(np.degrees(np.arccos(np.clip((np.trace(R0.T @ Ri) - 1) / 2, -1, 1))))
            if angle > limits.max_placement_rotation_deg:
                raise CalibrationError(
                    f"placement {name!r}: the board turned {angle:.2f} deg between "
                    f"{m.views[views[0]].name} and {m.views[i].name} (at most "
                    f"{limits.max_placement_rotation_deg:g}); the stage must only translate it")
        series.append((np.array([poses[i][1] for i in views]),
                       np.array([m.views[i].stage_mm for i in views], dtype=np.float64)))
    if not series:
        return None
    # A point on the stage moves by -stage_mm * scan_dir (geometry.calibration).
    return -fit_motion(series).direction


def _laser_name(view: ViewSpec) -> str:
    assert view.laser is not None
    return f"{Path(view.name).name} + {view.laser.name}"


def laser_and_stage(m: Manifest, corners: list[FloatArray | None], K: FloatArray,
                    dist: FloatArray, laser: list[int], limits: CalibrationLimits) -> SensorFit:
    """Fit the laser plane over the laser views and find the stage top and scan direction."""
    if len(laser) < limits.min_laser_views:
        raise CalibrationError(
            f"{len(laser)} laser view{'s' if len(laser) != 1 else ''}; the laser plane needs "
            f"at least {limits.min_laser_views} at different board tilts")
    poses = _poses(m, corners, K, dist)
    lines = {}
    for i in laser:
        corner = corners[i]
        assert corner is not None
        lines[i] = laser_line(m, m.views[i], corner, K, dist, limits)
    used = [i for i in laser if not lines[i].reason]
    if len(used) < limits.min_laser_views:
        dropped = "; ".join(f"{_laser_name(m.views[i])}: {lines[i].reason}" for i in laser
                            if lines[i].reason)
        raise CalibrationError(
            f"{len(used)} of {len(laser)} laser views have their line on the board; the laser "
            f"plane needs at least {limits.min_laser_views}. Dropped: {dropped}")
    _check_spread(used, poses, limits)
    chunks = [lines[i].points_c for i in used]
    stripes = {i: lines[i].centres_px for i in used}
    points = np.concatenate(chunks)
    points = points[np.isfinite(points).all(axis=1)]
    fit = fit_plane_ransac(points, threshold_mm=limits.ransac_threshold_mm)
    if fit.sigma_mm > limits.max_plane_sigma_mm:
        raise CalibrationError(f"the laser plane's residual sigma is {fit.sigma_mm:.3f} mm, "
                               f"above the {limits.max_plane_sigma_mm:g} mm accepted")
    refs = [i for i in laser if m.views[i].reference]
    ref = refs[0] if refs else laser[0]
    n_away, d = board_plane_camera(*poses[ref])
    up = -n_away  # toward the camera: up from the stage; the plane is up . X = -d
    height = -d - m.pattern.board_thickness_mm
    return SensorFit(
        plane=(fit.normal, fit.d_mm), sigma_mm=fit.sigma_mm, points=points[fit.inliers],
        lines=lines, stripes_px=stripes, stage_up_c=up, stage_height_mm=height,
        stage_top="reference view" if refs else "first laser view",
        scan_dir_c=_scan_direction(m, poses, limits),
    )
