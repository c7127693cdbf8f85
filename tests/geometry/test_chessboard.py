"""Chessboard maths against a synthetic camera: cv2.projectPoints of known board poses."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from stripescan.geometry.calibration import Calibration
from stripescan.geometry.chessboard import (
    board_plane_camera,
    board_points_mm,
    board_pose,
    calibrate_camera,
    normalized_rays,
    reprojection_rms_px,
)

K = np.array([[1200.0, 0.0, 645.0], [0.0, 1195.0, 478.0], [0.0, 0.0, 1.0]])
DIST = np.array([-0.12, 0.08, 0.001, -0.0008, 0.0])
SIZE = (1280, 960)
OBJ = board_points_mm(11, 6, 13.0)


def _views(count: int, seed: int, noise_px: float) -> tuple[list[np.ndarray], list, list]:
    """Board corners of ``count`` tilted poses, projected with K and DIST, plus noise."""
    rng = np.random.default_rng(seed)
    images, rvecs, tvecs = [], [], []
    for _ in range(count):
        rvec = np.radians(rng.uniform(-30, 30, 3)) * np.array([1.0, 1.0, 0.5])
        R, _ = cv2.Rodrigues(rvec)
        centre = np.array([rng.uniform(-40, 40), rng.uniform(-30, 30), rng.uniform(280, 420)])
        tvec = centre - R @ OBJ.mean(axis=0)
        px, _ = cv2.projectPoints(OBJ, rvec, tvec, K, DIST)
        images.append(px.reshape(-1, 2) + rng.normal(0, noise_px, (OBJ.shape[0], 2)))
        rvecs.append(rvec)
        tvecs.append(tvec)
    return images, rvecs, tvecs


def test_board_points_follow_opencv_order() -> None:
    assert OBJ.shape == (66, 3)
    np.testing.assert_array_equal(OBJ[1], [13.0, 0.0, 0.0])  # i (columns) runs fast
    np.testing.assert_array_equal(OBJ[11], [0.0, 13.0, 0.0])
    np.testing.assert_array_equal(OBJ[-1], [130.0, 65.0, 0.0])


def test_calibration_recovers_the_camera_and_reports_true_rms() -> None:
    images, _, _ = _views(12, seed=1, noise_px=0.1)
    fit = calibrate_camera([OBJ] * 12, images, SIZE)
    assert fit.used.all()
    np.testing.assert_allclose(fit.K[[0, 1], [0, 1]], K[[0, 1], [0, 1]], rtol=3e-3)
    np.testing.assert_allclose(fit.K[:2, 2], K[:2, 2], atol=2.0)
    # true RMS of 2-D Gaussian noise of 0.1 px a coordinate: 0.1 * sqrt(2), less the fit's dof
    assert fit.rms_px == pytest.approx(0.1 * np.sqrt(2), rel=0.1)
    own = [reprojection_rms_px(OBJ, images[i], fit.rvecs[i], fit.tvecs[i], fit.K, fit.dist)
           for i in range(12)]
    np.testing.assert_allclose(fit.view_rms_px, own)
    assert (fit.std_intrinsics > 0).all() and (fit.std_intrinsics < 2.0).all()


def test_an_outlier_view_is_dropped_and_the_rest_recalibrated() -> None:
    images, _, _ = _views(10, seed=2, noise_px=0.1)
    rng = np.random.default_rng(3)
    images[4] = images[4] + rng.normal(0, 3.0, images[4].shape)  # a smeared detection
    fit = calibrate_camera([OBJ] * 10, images, SIZE)
    assert list(np.flatnonzero(~fit.used)) == [4]
    assert np.isnan(fit.drop_limit_px[fit.used]).all()
    assert fit.view_rms_px[4] > fit.drop_limit_px[4] >= 0.5
    assert fit.view_rms_px[4] > 3.0 * np.median(fit.view_rms_px[fit.used])
    assert fit.rms_px < 0.2
    np.testing.assert_allclose(fit.K[0, 0], K[0, 0], rtol=3e-3)


def test_too_few_views_are_refused() -> None:
    images, _, _ = _views(2, seed=4, noise_px=0.1)
    with pytest.raises(ValueError, match="at least 3"):
        calibrate_camera([OBJ] * 2, images, SIZE)


def test_solvepnp_pose_and_board_plane() -> None:
    images, rvecs, tvecs = _views(3, seed=5, noise_px=0.0)
    rvec, tvec = board_pose(OBJ, images[0], K, DIST)
    np.testing.assert_allclose(rvec, rvecs[0], atol=1e-6)
    np.testing.assert_allclose(tvec, tvecs[0], atol=1e-4)
    n, d = board_plane_camera(rvec, tvec)
    R, _ = cv2.Rodrigues(rvecs[0])
    corners_c = OBJ @ R.T + tvecs[0]
    assert d > 0 and np.abs(corners_c @ n - d).max() < 1e-4


def test_undistorted_rays_invert_projectpoints() -> None:
    rng = np.random.default_rng(6)
    X = np.column_stack([rng.uniform(-150, 150, 200), rng.uniform(-110, 110, 200),
                         rng.uniform(300, 400, 200)])
    px, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), K, DIST)
    px = px.reshape(-1, 2)
    rays = normalized_rays(px[:, 0], px[:, 1], K, DIST)
    np.testing.assert_allclose(rays, X / X[:, 2:3], atol=1e-9)


def _calibration(dist: tuple[float, ...]) -> Calibration:
    R = cv2.Rodrigues(np.array([0.3, -0.2, 0.1]))[0]
    return Calibration(fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2], width=1280, height=960,
                       R_sensor_camera=tuple(tuple(float(v) for v in r) for r in R),
                       t_sensor_camera=(1.0, -150.0, 260.0), laser_normal_s=(0.0, 1.0, 0.0),
                       laser_d_mm=0.0, dist_coeffs=dist)


def test_rays_sensor_without_distortion_is_the_pinhole_formula_bit_for_bit() -> None:
    """The simulated rig's path (all-zero dist_coeffs) is unchanged."""
    cal = _calibration((0.0, 0.0, 0.0, 0.0, 0.0))
    rows, cols = np.meshgrid(np.linspace(-3.5, 963.2, 7), np.linspace(0.25, 1279.0, 9))
    d_c = np.stack([(cols - cal.cx) / cal.fx, (rows - cal.cy) / cal.fy, np.ones_like(cols)],
                   axis=-1)
    d_s = d_c @ cal.R.T
    expected = d_s / np.linalg.norm(d_s, axis=-1, keepdims=True)
    assert np.array_equal(cal.rays_sensor(rows, cols), expected)


def test_rays_sensor_with_distortion_points_at_the_true_points() -> None:
    cal = _calibration(tuple(float(v) for v in DIST))
    rng = np.random.default_rng(7)
    X_c = np.column_stack([rng.uniform(-150, 150, 30), rng.uniform(-110, 110, 30),
                           rng.uniform(300, 400, 30)]).reshape(5, 6, 3)
    px, _ = cv2.projectPoints(X_c.reshape(-1, 3), np.zeros(3), np.zeros(3), K, DIST)
    px = px.reshape(5, 6, 2)
    rays = cal.rays_sensor(px[..., 1], px[..., 0])
    assert rays.shape == (5, 6, 3)
    truth = X_c @ cal.R.T
    truth /= np.linalg.norm(truth, axis=-1, keepdims=True)
    np.testing.assert_allclose(rays, truth, atol=1e-9)
    one_row = cal.rays_sensor(px[0, 0, 1], px[0, :, 0])  # a scalar row broadcasts
    assert one_row.shape == (6, 3) and np.allclose(one_row[0], truth[0, 0], atol=1e-9)
    plain = _calibration((0.0,) * 5).rays_sensor(px[..., 1], px[..., 0])
    assert np.abs(plain - truth).max() > 1e-3  # the distortion matters at this size
