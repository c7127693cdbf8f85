"""``flatness``: peak-to-valley and RMS of a region's residuals from its fitted plane."""

from __future__ import annotations

import numpy as np

from stripescan.measure.cloud import Cloud, Region, select
from stripescan.measure.fit import fit_plane
from stripescan.measure.result import Measurement


def measure_flatness(cloud: Cloud, region: Region) -> Measurement:
    """``pv_mm`` (max - min) and ``rms_mm`` of the residuals of the region's points
    from their plane (least squares, the points over 3 deviations left out)."""
    pts, _ = select(cloud, region, min_points=10)
    plane = fit_plane(pts)
    res = plane.residuals
    return Measurement(values={"pv_mm": float(res.max() - res.min()),
                               "rms_mm": float(np.sqrt(np.mean(res**2)))},
                       points=plane.points)
