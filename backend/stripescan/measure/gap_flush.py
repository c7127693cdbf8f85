"""``gap_flush``: the gap and the height difference between two surfaces at an edge."""

from __future__ import annotations

from stripescan.measure.cloud import Cloud, Section, profile
from stripescan.measure.notch import find_notch, notch_marks
from stripescan.measure.result import Measurement


def measure_gap_flush(cloud: Cloud, section: Section) -> Measurement:
    """``gap_mm``: between the corners where each surface meets its wall of the gap;
    ``flush_mm``: the right (high s) surface's line minus the left one's, at the gap's
    middle. The outer quarters of the section are the two surfaces."""
    s, z = profile(cloud, section, min_points=20)
    n = find_notch(s, z, one_shoulder=False)
    mid = (n.left_corner + n.right_corner) / 2
    return Measurement(values={"gap_mm": n.right_corner - n.left_corner,
                               "flush_mm": float(n.right(mid) - n.left(mid))},
                       points=n.points, marks=notch_marks(n, float(s[0]), float(s[-1]), "flush"))
