"""Edge points per scan line: where each profile of a region crosses a height level
(the circle and edge tools)."""

from __future__ import annotations

import numpy as np

from stripescan.measure.cloud import Array, Cloud, Region, select
from stripescan.measure.fit import crossings, mid_level


def line_crossings(cloud: Cloud, region: Region, *, level_mm: float | None,
                   first_only: bool = False) -> tuple[Array, Array, float, int]:
    """(x, y) of the level crossings of each scan line in the region (its points
    sorted by x), the level used (default halfway between the 5th and 95th percentile
    heights) and the region's point count."""
    pts, line = select(cloud, region, min_points=10)
    level = mid_level(pts[:, 2], what=region.describe()) if level_mm is None else float(level_mm)
    xs: list[float] = []
    ys: list[float] = []
    for k in np.unique(line):
        p = pts[line == k]
        p = p[np.argsort(p[:, 0], kind="stable")]
        cx = crossings(p[:, 0], p[:, 2], level)
        if first_only:
            cx = cx[:1]
        for c in cx:
            xs.append(float(c))
            ys.append(float(np.interp(c, p[:, 0], p[:, 1])))
    return np.asarray(xs), np.asarray(ys), level, int(len(pts))
