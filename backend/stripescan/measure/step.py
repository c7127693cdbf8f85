"""``step``: the height difference between two regions, planes fitted to each."""

from __future__ import annotations

import numpy as np

from stripescan.measure.cloud import Cloud, Region, select
from stripescan.measure.fit import fit_plane
from stripescan.measure.result import Measurement


def measure_step(cloud: Cloud, reference: Region, target: Region, *,
                 at_mm: tuple[float, float] | None = None) -> Measurement:
    """``step_mm``: the target's height above the reference's fitted plane, vertical:
    the mean over the target's inlier points of z - plane_ref(x, y), or with ``at_mm``
    the two fitted planes' difference at that point (x, y)."""
    ref_pts, _ = select(cloud, reference, min_points=10, what="reference " + reference.describe())
    tgt_pts, _ = select(cloud, target, min_points=10, what="target " + target.describe())
    ref = fit_plane(ref_pts, what="reference plane")
    tgt = fit_plane(tgt_pts, what="target plane")
    if at_mm is not None:
        x, y = at_mm
        step = float(tgt(x, y) - ref(x, y))
    else:
        inliers = tgt_pts[np.abs(tgt_pts[:, 2] - tgt(tgt_pts[:, 0], tgt_pts[:, 1]))
                          <= 3 * max(float(tgt.residuals.std()), 1e-9)]
        step = float(np.mean(inliers[:, 2] - ref(inliers[:, 0], inliers[:, 1])))
    return Measurement(values={"step_mm": step}, points=ref.points + tgt.points)
