"""Stripe centres to 3D points: the viewing ray meets the laser plane (paper sec. 2).

Each stripe centre (column, sub-pixel row) defines a camera ray; the ray meets the
calibrated laser plane at a point of the intersection profile, in the sensor frame.
The stage position at the frame's exposure then places the profile in the part
frame, so that the profiles of a scan combine into one cloud.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from stripescan.geometry.calibration import Calibration

FloatArray = npt.NDArray[np.float64]


def _centres(columns: npt.ArrayLike, rows: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    col = np.asarray(columns, dtype=np.float64)
    row = np.asarray(rows, dtype=np.float64)
    if col.ndim != 1 or row.shape != col.shape:
        raise ValueError(
            f"columns and rows must be 1-D arrays of one length, got {col.shape} and {row.shape}"
        )
    return col, row


def triangulate_sensor(
    columns: npt.ArrayLike, rows: npt.ArrayLike, calibration: Calibration
) -> FloatArray:
    """Stripe centres to points on the laser plane, sensor frame.

    Args:
        columns: (N,) column of each centre, px (integer or sub-pixel).
        rows: (N,) sub-pixel row of each centre, px.
        calibration: the sensor's camera and laser plane.

    Returns:
        (N, 3) float64 points in the sensor frame, mm; a row is NaN where the ray
        is parallel to the laser plane or meets it behind the camera.
    """
    col, row = _centres(columns, rows)
    return calibration.pixel_to_laser_plane(row, col)


def triangulate(
    columns: npt.ArrayLike,
    rows: npt.ArrayLike,
    calibration: Calibration,
    stage_mm: float | npt.ArrayLike,
) -> FloatArray:
    """Stripe centres of one frame (or several) to part-frame points.

    ``X_p = X_s + stage_mm * scan_dir_s``, with ``X_s`` from :func:`triangulate_sensor`
    (a rotary calibration turns ``X_s`` by the stage angle instead, degrees).

    Args:
        columns: (N,) column of each centre, px.
        rows: (N,) sub-pixel row of each centre, px.
        calibration: the sensor's camera, laser plane and scan direction.
        stage_mm: stage position of the frame, mm: a scalar, or (N,) one per centre
            when centres of several frames are triangulated at once.

    Returns:
        (N, 3) float64 points in the part frame, mm; NaN rows as in
        :func:`triangulate_sensor`.
    """
    X_s = triangulate_sensor(columns, rows, calibration)
    stage = np.asarray(stage_mm, dtype=np.float64)
    if stage.ndim == 0:
        return calibration.sensor_to_part(X_s, float(stage))
    if stage.shape != (X_s.shape[0],):
        raise ValueError(
            f"stage_mm must be a scalar or have shape ({X_s.shape[0]},), got {stage.shape}"
        )
    return calibration.sensor_to_part(X_s, stage)
