"""``circle``: the centre and diameter of a hole or boss."""

from __future__ import annotations

from stripescan.measure.cloud import Cloud, Pose, Region
from stripescan.measure.edges import line_crossings
from stripescan.measure.fit import fit_circle
from stripescan.measure.result import Measurement


def measure_circle(cloud: Cloud, region: Region, *,
                   level_mm: float | None = None) -> Measurement:
    """``diameter_mm``, ``x_mm``, ``y_mm``: the least-squares circle through the points
    where the scan lines in the region cross ``level_mm`` (default: halfway between
    the region's 5th and 95th percentile heights). An anchor: its frame has its origin
    at the centre and the axes of the tool's frame."""
    x, y, _, _ = line_crossings(cloud, region, level_mm=level_mm)
    cx, cy, r, used = fit_circle(x, y, what=f"circle in {region.describe()}")
    return Measurement(values={"diameter_mm": 2 * r, "x_mm": cx, "y_mm": cy},
                       points=used, pose=Pose(cx, cy, 0.0))
