"""``angle``: the slope of a fitted line (in a section) or plane (in a region) along
the x or y axis."""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from stripescan.measure.cloud import Cloud, MeasureError, Region, Section, profile, select
from stripescan.measure.fit import fit_line, fit_plane
from stripescan.measure.result import Measurement, mark

Axis = Literal["x", "y"]


def measure_angle(cloud: Cloud, *, axis: Axis, region: Region | None = None,
                  section: Section | None = None) -> Measurement:
    """``angle_deg``: atan(dz/dx) or atan(dz/dy) of the plane fitted to the region, or
    of the line fitted to the section's profile (whose direction must be ``axis``)."""
    marks: tuple[dict[str, Any], ...] = ()
    if section is not None:
        if (axis == "y") != section.along:
            raise MeasureError(f"axis {axis}: a {section.describe()} runs along "
                               f"{'y' if section.along else 'x'}")
        s, z = profile(cloud, section)
        line = fit_line(s, z, what="angle line", min_points=5)
        slope, used = line.b, line.points
        ends = (float(s[0]), float(s[-1]))
        marks = (mark("line", *((e, float(line(e))) for e in ends)),)
    elif region is not None:
        pts, _ = select(cloud, region, min_points=10)
        plane = fit_plane(pts)
        slope, used = (plane.cx if axis == "x" else plane.cy), plane.points
    else:
        raise MeasureError("needs a region or a section")
    return Measurement(values={"angle_deg": float(np.degrees(np.arctan(slope)))}, points=used,
                       marks=marks)
