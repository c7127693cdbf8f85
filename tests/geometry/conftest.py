"""Fixtures for the geometry tests: a calibrated sensor like the simulated rig's."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.geometry.calibration import Calibration, look_at_rotation


@pytest.fixture
def calibration() -> Calibration:
    """Camera at (0, -150, 260) mm looking at the sensor origin; laser plane y = 0."""
    camera_s = np.array([0.0, -150.0, 260.0])
    R = look_at_rotation(camera_s, np.zeros(3), np.array([0.0, 1.0, 0.0]))
    return Calibration(
        fx=2200.0, fy=2200.0, cx=639.5, cy=479.5, width=1280, height=960,
        R_sensor_camera=tuple((float(r[0]), float(r[1]), float(r[2])) for r in R),
        t_sensor_camera=(0.0, -150.0, 260.0),
        laser_normal_s=(0.0, 1.0, 0.0),
        laser_d_mm=0.0,
    )
