"""The sensor frame built from camera-frame results reproduces a known sensor frame."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.geometry.calibration import Calibration
from stripescan.geometry.sensorframe import measured_calibration, sensor_rotation
from stripescan.sim.render import Optics
from stripescan.sim.rig import RigGeometry, make_calibration
from stripescan.sim.sensor import SensorModel


def _camera_frame(cal: Calibration) -> dict[str, object]:
    """The truth of ``cal`` as a camera-frame calibration would measure it."""
    R, t = cal.R, cal.t  # X_s = R X_c + t
    n_s = np.asarray(cal.laser_normal_s)
    up_c = R.T @ np.array([0.0, 0.0, 1.0])
    return {
        "laser_normal_c": -(R.T @ n_s), "laser_d_mm": float(n_s @ t) - cal.laser_d_mm,
        "stage_up_c": up_c, "stage_height_mm": -float(t[2]),
        "scan_dir_c": R.T @ cal.scan_dir,
    }


def test_the_simulated_rigs_frame_is_reproduced() -> None:
    truth = make_calibration(SensorModel(), Optics(), RigGeometry())
    measured = measured_calibration(truth.K, np.zeros(5), (truth.width, truth.height),
                                    **_camera_frame(truth))  # type: ignore[arg-type]
    np.testing.assert_allclose(measured.R, truth.R, atol=1e-12)
    np.testing.assert_allclose(measured.t, truth.t, atol=1e-9)
    np.testing.assert_allclose(measured.laser_normal_s, truth.laser_normal_s, atol=1e-12)
    assert measured.laser_d_mm == 0.0
    np.testing.assert_allclose(measured.scan_dir, [0.0, 1.0, 0.0], atol=1e-12)
    rows, cols = np.array([100.0, 480.0, 900.0]), np.array([30.0, 640.0, 1250.0])
    np.testing.assert_allclose(measured.pixel_to_laser_plane(rows, cols),
                               truth.pixel_to_laser_plane(rows, cols), atol=1e-9)


def test_a_rotated_offset_sensor_maps_to_the_defined_frame() -> None:
    """A camera turned about z_s and off the laser line's middle: the definitions hold."""
    truth = make_calibration(SensorModel(), Optics(), RigGeometry())
    turn = np.array([[np.cos(0.3), -np.sin(0.3), 0.0], [np.sin(0.3), np.cos(0.3), 0.0],
                     [0.0, 0.0, 1.0]])
    R_c = turn @ truth.R  # the camera turned about z_s and moved along x_s
    cam = Calibration(**{**truth.__dict__, "R_sensor_camera": tuple(map(tuple, R_c)),
                         "t_sensor_camera": (17.0, *truth.t_sensor_camera[1:])})
    m = measured_calibration(cam.K, np.zeros(5), (cam.width, cam.height),
                             **_camera_frame(cam))  # type: ignore[arg-type]
    assert m.t_sensor_camera[0] == pytest.approx(0.0, abs=1e-9)  # camera at x_s = 0
    np.testing.assert_allclose(m.t_sensor_camera[1:], truth.t_sensor_camera[1:], atol=1e-9)
    assert m.R[0] @ np.array([1.0, 0.0, 0.0]) > 0
    # a point of the laser line on the stage top lands on x_s, z_s = 0, y_s = 0
    X_s = cam.R.T @ (np.array([25.0, 0.0, 0.0]) - cam.t)  # camera frame of (25, 0, 0)_s
    np.testing.assert_allclose((m.R @ X_s + m.t)[1:], [0.0, 0.0], atol=1e-9)


def test_a_laser_parallel_to_the_stage_is_refused() -> None:
    with pytest.raises(ValueError, match="stage top"):
        sensor_rotation(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.01, 1.0]))
