"""The live profile of one frame, as a profiler shows it: Z against X in mm.

:func:`frame_profile` gives the frame's points in the part frame (the frame of
cloud.ply), decimated for the wire. A frame that gave points (``record.used``: in the
band, or out of it where its centres were kept all the same, as in a fixed or intensity
run or a profile's last take) shows those points, valid; a frame that gave none (an
adaptive run's frame out of the band, retaken or dropped) shows the centres it would
have given, triangulated the same way, invalid, so the operator sees where the stripe
was.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from stripescan.geometry import Calibration, triangulate
from stripescan.recording.records import FrameEvent
from stripescan.stripe import BpnnModel, extract_centers

MAX_PROFILE_POINTS = 320
"""Most points of a live profile (evenly picked along the line)."""


@dataclass(frozen=True)
class Profile:
    """One frame's profile.

    Attributes:
        index: the frame's index.
        columns: (K,) int64 image columns of the points.
        x_mm: (K,) float64 x of each point, part frame, mm (along the laser line).
        y_mm: (K,) float64 y, part frame, mm (along the scan).
        z_mm: (K,) float64 height, part frame, mm.
        valid: (K,) bool the point is in the run's cloud.
        image_columns: the frame's width, px.
    """

    index: int
    columns: npt.NDArray[np.int64]
    x_mm: npt.NDArray[np.float64]
    y_mm: npt.NDArray[np.float64]
    z_mm: npt.NDArray[np.float64]
    valid: npt.NDArray[np.bool_]
    image_columns: int


def frame_profile(event: FrameEvent, *, calibration: Calibration | None = None,
                  model: BpnnModel | None = None,
                  max_points: int = MAX_PROFILE_POINTS) -> Profile:
    """The profile of one frame (module doc), at most ``max_points`` points.

    Args:
        event: the frame as the run published it.
        calibration: the run's calibration, to triangulate a frame that gave no points
            (None: such a frame shows no points).
        model: the BPNN of the run's centres (None: the shipped one).
        max_points: most points kept, evenly picked.
    """
    cols = np.asarray(event.center_cols, dtype=np.int64)
    points = np.asarray(event.new_points, dtype=np.float64).reshape(-1, 3)
    valid = bool(event.record.used and points.shape[0] == cols.size and cols.size)
    if not valid:
        cols, points = _would_give(event, calibration, model)
    if cols.size > max_points:
        pick = np.linspace(0, cols.size - 1, max_points).round().astype(np.int64)
        cols, points = cols[pick], points[pick]
    return Profile(index=event.record.index, columns=cols, x_mm=points[:, 0],
                   y_mm=points[:, 1], z_mm=points[:, 2],
                   valid=np.full(cols.size, valid, dtype=bool),
                   image_columns=int(event.image.shape[1]))


def _would_give(event: FrameEvent, calibration: Calibration | None, model: BpnnModel | None,
                ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """Columns and points of a frame's centres, triangulated (finite points only)."""
    if calibration is None:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 3))
    centers = extract_centers(event.image, model=model)
    if not centers.columns.size:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 3))
    points = triangulate(centers.columns, centers.rows, calibration, event.record.stage_mm)
    keep = np.all(np.isfinite(points), axis=1)
    return centers.columns[keep], points[keep]
