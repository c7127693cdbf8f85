"""A simulated calibration against the simulator's truth (issue 12, acceptance 1).

:func:`simulated_calibration` renders a calibration set
(``sim.target.render_calibration_set``) into a temporary folder, calibrates
it with :func:`~stripescan.calibrate.run_calibration` and compares the result with
the set's truth.json (:func:`calibration_errors`). The truth is what the simulator
renders with, independent of the calibration code.

The laser plane's offset is compared three ways: ``d`` at the camera centre (the
issue's number; it amplifies a small tilt by the 150 mm lever from the camera to
the line), the gap between the two planes where the laser points are, and the
largest gap over the field of view at part heights 0-20 mm (where a scan
triangulates).
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from stripescan.calibrate.result import CalibrationResult
from stripescan.calibrate.workflow import CalibrationLimits, run_calibration
from stripescan.geometry.calibration import Calibration
from stripescan.sim.target import MAX_BOARD_VIEWS as MAX_BOARD_VIEWS  # the request's bound
from stripescan.sim.target import render_calibration_set as render_calibration_set

FloatArray = npt.NDArray[np.float64]

FIELD_HEIGHTS_MM = (0.0, 20.0)
"""Part heights above the stage top over which the field-of-view gap is taken, mm."""
FIELD_STEP_PX = 8
"""Pixel spacing of the grid that samples the field of view."""


@dataclass(frozen=True)
class CalibrationErrors:
    """A measured calibration against the truth (signed: measured minus true).

    Attributes:
        seed: the calibration set's noise seed.
        fx_pct, fy_pct: focal length errors, % of the truth.
        cx_px, cy_px: principal point errors, px.
        normal_deg: angle between the measured and true laser plane normals, deg.
        offset_centre_mm: d_measured - d_true, the planes' distances from the
            camera centre, mm.
        offset_points_mm: mean distance from the true plane of the measured plane
            at the laser points (each point's foot on the measured plane), mm.
        offset_field_max_mm: largest distance from the measured plane of the true
            plane's points seen in the image at part heights 0-20 mm, mm.
        scan_dir_deg: angle between the measured and true scan directions, deg.
        centre_mm: distance between the measured and true camera centres in the
            sensor frame (t_sensor_camera), mm.
        rotation_deg: angle of R_measured R_true^T (the sensor frames' axes), deg.
        field_rms_mm: RMS distance between the points the two calibrations
            triangulate from the same pixels (the true laser plane seen at part
            heights 0-20 mm), sensor frame, mm: what a scan sees.
        field_x_mean_mm, field_z_mean_mm: mean x_s and z_s (height) components of
            that difference, mm.
        rms_px: the calibration's RMS reprojection error, px.
        plane_sigma_mm: the laser plane fit's residual sigma, mm.
        views_used: board views the intrinsics used.
    """

    seed: int
    fx_pct: float
    fy_pct: float
    cx_px: float
    cy_px: float
    normal_deg: float
    offset_centre_mm: float
    offset_points_mm: float
    offset_field_max_mm: float
    scan_dir_deg: float
    centre_mm: float
    rotation_deg: float
    field_rms_mm: float
    field_x_mean_mm: float
    field_z_mean_mm: float
    rms_px: float
    plane_sigma_mm: float
    views_used: int

    def to_dict(self) -> dict[str, float | int]:
        return asdict(self)


@dataclass(frozen=True)
class SimulatedCalibration:
    """A calibration of a rendered set, the truth it was rendered with, and the errors.

    Attributes:
        result: what :func:`run_calibration` measured.
        truth: the simulator's calibration (truth.json's ``calibration``).
        errors: :func:`calibration_errors` of the two.
    """

    result: CalibrationResult
    truth: Calibration
    errors: CalibrationErrors

    @property
    def calibration(self) -> Calibration:
        """The measured sensor calibration (the set has laser views)."""
        assert self.result.calibration is not None
        return self.result.calibration


def angle_deg(a: FloatArray, b: FloatArray) -> float:
    """Angle between two (3,) vectors, deg (0..180: a flipped sign shows)."""
    cos = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def rotation_angle_deg(R_a: FloatArray, R_b: FloatArray) -> float:
    """Angle of the rotation R_a R_b^T between two (3, 3) rotations, deg."""
    cos = (np.trace(R_a @ R_b.T) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def plane_camera(cal: Calibration) -> tuple[FloatArray, float]:
    """The laser plane of ``cal`` in its camera frame: (unit normal (3,), d_mm > 0)."""
    n_s = np.asarray(cal.laser_normal_s, dtype=np.float64)
    n_c, d_c = cal.R.T @ n_s, float(cal.laser_d_mm - n_s @ cal.t)
    return (-n_c, -d_c) if d_c < 0 else (n_c, d_c)


def plane_gap_mm(points_c: FloatArray, plane_a: tuple[FloatArray, float],
                 plane_b: tuple[FloatArray, float]) -> FloatArray:
    """Distance from plane b of each point's foot on plane a, mm.

    Args:
        points_c: (N, 3) points near plane a, camera frame, mm.
        plane_a, plane_b: (unit normal (3,), d_mm) with n . X = d.

    Returns:
        (N,) distances, mm.
    """
    (n_a, d_a), (n_b, d_b) = plane_a, plane_b
    feet = points_c - (points_c @ n_a - d_a)[:, None] * n_a[None, :]
    return np.asarray(np.abs(feet @ n_b - d_b))


def field_pixels(truth: Calibration, *, heights_mm: tuple[float, float] = FIELD_HEIGHTS_MM,
                 step_px: int = FIELD_STEP_PX) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Pixels (a grid of ``step_px``) that see the true laser plane at sensor heights
    within ``heights_mm``: (rows (N,), cols (N,), their true points X_s (N, 3) mm)."""
    rows, cols = np.mgrid[0:truth.height:step_px, 0:truth.width:step_px]
    r, c = rows.ravel().astype(np.float64), cols.ravel().astype(np.float64)
    X_s = truth.pixel_to_laser_plane(r, c)
    keep = np.isfinite(X_s).all(axis=1) & (X_s[:, 2] >= heights_mm[0]) & (
        X_s[:, 2] <= heights_mm[1])
    if not keep.any():
        raise ValueError("the true laser plane shows nowhere in the image at "
                         f"{heights_mm[0]:g}-{heights_mm[1]:g} mm")
    return r[keep], c[keep], X_s[keep]


def calibration_errors(result: CalibrationResult, truth: Calibration, *,
                       seed: int = 0) -> CalibrationErrors:
    """Compare a measured sensor calibration with the truth it was rendered with.

    Raises:
        ValueError: ``result`` has no laser plane or no scan direction.
    """
    cal = result.calibration
    if cal is None or result.laser_plane_camera is None or result.scan_dir_camera is None:
        raise ValueError("the calibration has no laser plane or scan direction to compare")
    n_m, d_m = result.laser_plane_camera
    measured = (np.asarray(n_m, dtype=np.float64), float(d_m))
    true = plane_camera(truth)
    rows, cols, X_true = field_pixels(truth)
    field_c = (X_true - truth.t) @ truth.R  # R^T (X_s - t): the true plane, camera frame
    diff = cal.pixel_to_laser_plane(rows, cols) - X_true
    K = result.K
    return CalibrationErrors(
        seed=seed,
        fx_pct=float(100.0 * (K[0, 0] - truth.fx) / truth.fx),
        fy_pct=float(100.0 * (K[1, 1] - truth.fy) / truth.fy),
        cx_px=float(K[0, 2] - truth.cx), cy_px=float(K[1, 2] - truth.cy),
        normal_deg=angle_deg(measured[0], true[0]),
        offset_centre_mm=measured[1] - true[1],
        offset_points_mm=float(plane_gap_mm(result.laser_points, measured, true).mean()),
        offset_field_max_mm=float(plane_gap_mm(field_c, true, measured).max()),
        scan_dir_deg=angle_deg(result.scan_dir_camera, truth.R.T @ truth.scan_dir),
        centre_mm=float(np.linalg.norm(cal.t - truth.t)),
        rotation_deg=rotation_angle_deg(cal.R, truth.R),
        field_rms_mm=float(np.sqrt(np.mean(np.sum(diff**2, axis=1)))),
        field_x_mean_mm=float(diff[:, 0].mean()), field_z_mean_mm=float(diff[:, 2].mean()),
        rms_px=result.rms_px,
        plane_sigma_mm=float(result.plane_sigma_mm or 0.0),
        views_used=result.views_used,
    )


def simulated_calibration(seed: int = 0, *, board_views: int = 12, laser_views: int = 6,
                          limits: CalibrationLimits | None = None) -> SimulatedCalibration:
    """Render a calibration set (in a temporary folder, removed after), calibrate it
    and compare with its truth.

    Raises:
        ValueError: counts out of range (``render_calibration_set``).
        CalibrationError: the calibration refused the set.
    """
    with tempfile.TemporaryDirectory(prefix="stripescan-simcal-") as folder:
        manifest = render_calibration_set(Path(folder), seed=seed, board_views=board_views,
                                          laser_views=laser_views)
        result = run_calibration(manifest, limits=limits)
        truth = Calibration.from_dict(json.loads((Path(folder) / "truth.json").read_text())[
            "calibration"])
    return SimulatedCalibration(result, truth, calibration_errors(result, truth, seed=seed))


@dataclass(frozen=True)
class TurntableErrors:
    """A measured turntable calibration against the simulated turntable's truth.

    Attributes:
        seed: the set's noise seed.
        axis_deg: angle between the joint fit's axis and the true one, deg (a flipped
            axis shows as about 180).
        axis_mm: distance from the true axis of the fitted axis where it crosses the
            true plate top, mm.
        origin_mm: distance between the fitted and true turntable origins, mm (the
            height along the axis included).
        circle_axis_deg, circle_axis_mm: the same two for the circle fit.
        normal_deg: angle between the measured and true laser plane normals, deg.
        offset_points_mm: mean distance of the measured plane from the true one at the
            laser points, mm.
        field_rms_mm: RMS distance between the turntable-frame points the two rotary
            calibrations triangulate from the same pixels (the true laser plane seen on
            the plate's cylinder, radius <= 60 mm, 0-60 mm high), mm: what a scan sees.
        rms_px: the intrinsics fit's RMS reprojection error, px.
        axis_rms_px, axis_rms_mm: the joint axis fit's RMS residuals.
        views: turntable views the axis fit used.
    """

    seed: int
    axis_deg: float
    axis_mm: float
    origin_mm: float
    circle_axis_deg: float
    circle_axis_mm: float
    normal_deg: float
    offset_points_mm: float
    field_rms_mm: float
    rms_px: float
    axis_rms_px: float
    axis_rms_mm: float
    views: int

    def to_dict(self) -> dict[str, float | int]:
        return asdict(self)


def axis_gap_mm(direction_c: FloatArray, point_c: FloatArray, true_origin_c: FloatArray,
                true_axis_c: FloatArray) -> float:
    """Distance from the true origin of the point where the axis (direction, point)
    crosses the true plate top (the plane through the true origin normal to the true
    axis), camera frame, mm."""
    s = float((true_origin_c - point_c) @ true_axis_c / (direction_c @ true_axis_c))
    return float(np.linalg.norm(point_c + s * direction_c - true_origin_c))


def turntable_errors(result: CalibrationResult, truth: Calibration, *,
                     seed: int = 0) -> TurntableErrors:
    """Compare a measured rotary calibration with the simulated turntable's truth.

    Raises:
        ValueError: ``result`` has no turntable or no laser plane.
    """
    tt, cal = result.turntable, result.calibration
    if tt is None or cal is None or result.laser_plane_camera is None:
        raise ValueError("the calibration has no turntable axis or laser plane to compare")
    true_axis, true_origin = truth.R.T[:, 2], -truth.R.T @ truth.t
    circle_axis, circle_origin = tt.circle[0], tt.circle[1]
    n_m, d_m = result.laser_plane_camera
    measured, true = (np.asarray(n_m, dtype=np.float64), float(d_m)), plane_camera(truth)
    rows, cols, X_true = field_pixels(truth, heights_mm=(0.0, 60.0), step_px=FIELD_STEP_PX)
    near = np.hypot(X_true[:, 0], X_true[:, 1]) <= 60.0
    diff = cal.pixel_to_laser_plane(rows[near], cols[near]) - X_true[near]
    return TurntableErrors(
        seed=seed, axis_deg=angle_deg(tt.axis_camera, true_axis),
        axis_mm=axis_gap_mm(tt.axis_camera, tt.turntable.t, true_origin, true_axis),
        origin_mm=float(np.linalg.norm(tt.turntable.t - true_origin)),
        circle_axis_deg=angle_deg(circle_axis, true_axis),
        circle_axis_mm=axis_gap_mm(circle_axis, circle_origin, true_origin, true_axis),
        normal_deg=angle_deg(measured[0], true[0]),
        offset_points_mm=float(plane_gap_mm(result.laser_points, measured, true).mean()),
        field_rms_mm=float(np.sqrt(np.mean(np.sum(diff**2, axis=1)))),
        rms_px=result.rms_px, axis_rms_px=tt.rms_px, axis_rms_mm=tt.rms_mm,
        views=len(tt.views))


@dataclass(frozen=True)
class SimulatedTurntableCalibration:
    """A calibration of a rendered turntable set, its truth and the errors."""

    result: CalibrationResult
    truth: Calibration
    errors: TurntableErrors

    @property
    def calibration(self) -> Calibration:
        """The measured rotary calibration."""
        assert self.result.calibration is not None
        return self.result.calibration


def simulated_turntable_calibration(seed: int = 0, *, poses: int = 12, span_deg: float = 180.0,
                                    board_views: int = 12, distortion: str = "radial",
                                    limits: CalibrationLimits | None = None
                                    ) -> SimulatedTurntableCalibration:
    """Render a turntable calibration set (``calibrate.turntableset``, in a temporary
    folder), calibrate it and compare with the simulated turntable's truth.

    Raises:
        ValueError: counts out of range (``render_turntable_set``).
        CalibrationError: the calibration refused the set.
    """
    from stripescan.calibrate.turntableset import render_turntable_set

    with tempfile.TemporaryDirectory(prefix="stripescan-simturn-") as folder:
        manifest = render_turntable_set(Path(folder), seed=seed, poses=poses,
                                        span_deg=span_deg, board_views=board_views,
                                        distortion=distortion)
        result = run_calibration(manifest, limits=limits)
        truth = Calibration.from_dict(json.loads((Path(folder) / "truth.json").read_text())[
            "calibration"])
    return SimulatedTurntableCalibration(result, truth,
                                         turntable_errors(result, truth, seed=seed))
