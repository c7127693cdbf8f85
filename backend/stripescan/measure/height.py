"""``height``: the mean z of a region, with its spread."""

from __future__ import annotations

import numpy as np

from stripescan.measure.cloud import Cloud, Region, select
from stripescan.measure.fit import REJECT_SIGMA
from stripescan.measure.result import Measurement


def measure_height(cloud: Cloud, region: Region) -> Measurement:
    """``height_mm``: the mean z of the region's points (those over 3 deviations from
    the first mean left out); ``spread_mm`` their standard deviation."""
    pts, _ = select(cloud, region, min_points=3)
    z = pts[:, 2]
    keep = np.abs(z - z.mean()) <= max(REJECT_SIGMA * float(z.std()), 1e-9)
    z = z[keep]
    return Measurement(values={"height_mm": float(z.mean()), "spread_mm": float(z.std())},
                       points=int(len(z)))
