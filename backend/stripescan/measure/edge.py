"""``edge``: a straight edge running along the scan, found in a region (an anchor for
a part turned on the stage)."""

from __future__ import annotations

import numpy as np

from stripescan.measure.cloud import Cloud, Pose, Region
from stripescan.measure.edges import line_crossings
from stripescan.measure.fit import fit_line
from stripescan.measure.result import Measurement


def measure_edge(cloud: Cloud, region: Region, *,
                 level_mm: float | None = None) -> Measurement:
    """``x_mm``: where the line x = a + b y fitted to the first level crossing of each
    scan line in the region lies at the region's middle y; ``angle_deg``: the edge's
    turn about z from the y axis, counter-clockwise (-atan b). An anchor: its frame
    has its origin at that point and is turned by that angle."""
    x, y, _, _ = line_crossings(cloud, region, level_mm=level_mm, first_only=True)
    line = fit_line(y, x, what=f"edge in {region.describe()}", min_points=5)
    y_mid = region.centre()[1]
    x_mid = float(line(y_mid))
    turn = float(-np.arctan(line.b))
    return Measurement(values={"x_mm": x_mid, "angle_deg": float(np.degrees(turn))},
                       points=line.points, pose=Pose(x_mid, y_mid, turn))
