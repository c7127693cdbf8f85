"""Triangulation: stripe centres back to the points that made them (paper sec. 2)."""

from __future__ import annotations

import numpy as np
import pytest

from stripescan.geometry import Calibration, triangulate, triangulate_sensor


def _laser_plane_points(n: int, seed: int = 0) -> np.ndarray:
    """(n, 3) sensor-frame points on the laser plane y = 0, in the field of view."""
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [rng.uniform(-50, 50, n), np.zeros(n), rng.uniform(-20, 40, n)]
    )


def test_round_trip_sensor_frame(calibration: Calibration) -> None:
    X_s = _laser_plane_points(2000)
    row, col, depth = calibration.project_sensor(X_s)
    assert (depth > 0).all()
    assert ((col >= 0) & (col < 1280) & (row >= 0) & (row < 960)).all()
    back = triangulate_sensor(col, row, calibration)
    assert back.shape == (2000, 3) and back.dtype == np.float64
    assert np.abs(back - X_s).max() < 1e-9


def test_round_trip_part_frame_with_stage_offset(calibration: Calibration) -> None:
    stage_mm = 37.25
    X_p = _laser_plane_points(500, seed=1) + [0.0, stage_mm, 0.0]  # laser at part y = stage
    X_s = calibration.part_to_sensor(X_p, stage_mm)
    row, col, _ = calibration.project_sensor(X_s)
    back = triangulate(col, row, calibration, stage_mm)
    assert np.abs(back - X_p).max() < 1e-9
    assert np.allclose(back[:, 1], stage_mm, atol=1e-9)


def test_per_point_stage_positions(calibration: Calibration) -> None:
    """Centres of several frames at once: one stage position per centre."""
    X_s = _laser_plane_points(300, seed=2)
    stage = np.repeat([0.0, 0.5, 1.0], 100)
    row, col, _ = calibration.project_sensor(X_s)
    back = triangulate(col, row, calibration, stage)
    assert np.abs(back - (X_s + stage[:, None] * [0.0, 1.0, 0.0])).max() < 1e-9
    one_by_one = np.concatenate(
        [triangulate(col[i:i + 100], row[i:i + 100], calibration, s)
         for i, s in ((0, 0.0), (100, 0.5), (200, 1.0))]
    )
    assert np.array_equal(back, one_by_one)


def test_integer_columns_and_lists(calibration: Calibration) -> None:
    cols = list(range(0, 1280, 64))
    rows = [479.5] * len(cols)
    pts = triangulate(cols, rows, calibration, 0.0)
    assert pts.shape == (len(cols), 3)
    assert np.allclose(pts[:, 1], 0.0, atol=1e-9)  # on the laser plane
    step = np.diff(pts[:, 0])  # the laser line runs along x: columns map to x monotonically
    assert np.all(step > 0) or np.all(step < 0)


def test_ray_parallel_to_plane_is_nan(calibration: Calibration) -> None:
    # A camera in the laser plane looking along it: every ray is parallel to the plane.
    flat = Calibration(
        fx=1000.0, fy=1000.0, cx=10.0, cy=0.0, width=20, height=1,
        R_sensor_camera=((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, -1.0, 0.0)),
        t_sensor_camera=(0.0, 0.0, 100.0), laser_normal_s=(0.0, 1.0, 0.0), laser_d_mm=0.0,
    )
    pts = triangulate([3.0, 12.0], [0.0, 0.0], flat, 5.0)
    assert np.isnan(pts).all()


def test_shape_errors(calibration: Calibration) -> None:
    with pytest.raises(ValueError, match="columns and rows must be 1-D arrays of one length"):
        triangulate([1.0, 2.0], [1.0], calibration, 0.0)
    with pytest.raises(ValueError, match=r"stage_mm must be a scalar or have shape \(2,\)"):
        triangulate([1.0, 2.0], [1.0, 2.0], calibration, [0.0, 1.0, 2.0])
