"""The sensor frame of a measured calibration, built from camera-frame results.

From the laser plane ``n_l . X_c = d_l``, the stage top ``z_s . X_c = h`` (``z_s``
its unit normal toward the camera) and the scan direction, all in the camera
frame ``c`` (OpenCV), the sensor frame ``s`` is:

- ``z_s``: the stage top's normal, up (toward the camera);
- ``x_s = normalize(n_l x z_s)``, the sign chosen so that ``x_s . x_c > 0``: the
  laser line on the stage top runs along ``x_s``; ``y_s = z_s x x_s``;
- origin: the point of the line (laser plane ∩ stage top) whose x_s-coordinate
  is the camera centre's.

So the laser plane holds the sensor origin and ``x_s`` (n_s . X_s = 0) and the
stage top is z_s = 0, as on the simulated rig (``sim.rig.make_calibration``).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from stripescan.geometry.calibration import Calibration

FloatArray = npt.NDArray[np.float64]

MIN_LASER_STAGE_ANGLE_DEG = 5.0
"""The laser plane must cross the stage top at least this steeply to define x_s."""


def _unit(v: npt.ArrayLike) -> FloatArray:
    a = np.asarray(v, dtype=np.float64)
    return a / np.linalg.norm(a)


def sensor_rotation(laser_normal_c: FloatArray, stage_up_c: FloatArray) -> FloatArray:
    """(3, 3) R_sensor_camera: its rows are x_s, y_s, z_s in the camera frame.

    Raises:
        ValueError: the laser plane is (nearly) parallel to the stage top.
    """
    z = _unit(stage_up_c)
    n_l = _unit(laser_normal_c)
    cross = np.cross(n_l, z)
    sin = float(np.linalg.norm(cross))
    if sin < np.sin(np.radians(MIN_LASER_STAGE_ANGLE_DEG)):
        raise ValueError(
            f"the laser plane is within {np.degrees(np.arcsin(min(sin, 1.0))):.1f} deg of the "
            f"stage top; it must cross it (>= {MIN_LASER_STAGE_ANGLE_DEG:g} deg)")
    x = cross / sin
    if x[0] < 0:
        x = -x
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=0)


def sensor_origin_c(
    R_sensor_camera: FloatArray, laser_normal_c: FloatArray, laser_d_mm: float,
    stage_height_mm: float,
) -> FloatArray:
    """(3,) sensor origin in the camera frame, mm.

    Solves ``x_s . o = 0`` (the camera centre's x_s-coordinate), ``n_l . o = d_l``
    (on the laser plane) and ``z_s . o = h`` (on the stage top).
    """
    A = np.stack([R_sensor_camera[0], _unit(laser_normal_c), R_sensor_camera[2]])
    b = np.array([0.0, laser_d_mm / np.linalg.norm(laser_normal_c), stage_height_mm])
    return np.asarray(np.linalg.solve(A, b), dtype=np.float64)


def measured_calibration(
    K: FloatArray,
    dist: npt.ArrayLike,
    size_wh: tuple[int, int],
    *,
    laser_normal_c: FloatArray,
    laser_d_mm: float,
    stage_up_c: FloatArray,
    stage_height_mm: float,
    scan_dir_c: FloatArray | None,
) -> Calibration:
    """A :class:`Calibration` in the sensor frame above.

    Args:
        K: (3, 3) camera matrix; dist: (5,) OpenCV distortion.
        size_wh: image (width, height), px.
        laser_normal_c, laser_d_mm: the laser plane ``n . X_c = d``, camera frame.
        stage_up_c, stage_height_mm: the stage top ``z . X_c = h`` with ``z`` its unit
            normal toward the camera (so ``h < 0``).
        scan_dir_c: (3,) unit scan direction in the camera frame, in the sense of
            :class:`Calibration` (``X_s = X_p - stage_mm * scan_dir_s``); None: y_s.

    Returns:
        The calibration; its laser plane is ``n_s . X_s = 0`` with ``n_s . y_s >= 0``.
    """
    R = sensor_rotation(laser_normal_c, stage_up_c)
    origin_c = sensor_origin_c(R, laser_normal_c, laser_d_mm, stage_height_mm)
    t = -R @ origin_c
    n_s = R @ _unit(laser_normal_c)
    if n_s[1] < 0:  # d = 0: either sign is the plane; +y_s as on the simulated rig
        n_s = -n_s
    scan_s = R @ _unit(scan_dir_c) if scan_dir_c is not None else np.array([0.0, 1.0, 0.0])
    coeffs = tuple(float(v) for v in np.asarray(dist, dtype=np.float64).ravel())
    return Calibration(
        fx=float(K[0, 0]), fy=float(K[1, 1]), cx=float(K[0, 2]), cy=float(K[1, 2]),
        width=int(size_wh[0]), height=int(size_wh[1]),
        R_sensor_camera=tuple((float(r[0]), float(r[1]), float(r[2])) for r in R),
        t_sensor_camera=(float(t[0]), float(t[1]), float(t[2])),
        laser_normal_s=(float(n_s[0]), float(n_s[1]), float(n_s[2])),
        laser_d_mm=0.0,
        scan_dir_s=(float(scan_s[0]), float(scan_s[1]), float(scan_s[2])),
        dist_coeffs=coeffs,
    )
