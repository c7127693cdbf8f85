"""``groove``: depth, top width and wall angles of a groove crossing a section."""

from __future__ import annotations

from stripescan.measure.cloud import Cloud, Section, profile
from stripescan.measure.notch import find_notch, notch_marks, wall_angle_deg
from stripescan.measure.result import Measurement


def measure_groove(cloud: Cloud, section: Section) -> Measurement:
    """``depth_mm`` (vertical, from the line through the shoulders to the bottom),
    ``width_mm`` (between the walls' corners with that line), ``left_angle_deg`` and
    ``right_angle_deg`` (each wall from the horizontal); the profile is the band of
    sections around the section line, the groove in its middle half."""
    s, z = profile(cloud, section, min_points=20)
    n = find_notch(s, z, one_shoulder=True)
    return Measurement(values={
        "depth_mm": n.depth_mm, "width_mm": n.right_corner - n.left_corner,
        "left_angle_deg": wall_angle_deg(n.left_wall),
        "right_angle_deg": wall_angle_deg(n.right_wall),
        "centre_mm": (n.left_corner + n.right_corner) / 2}, points=n.points,
        marks=notch_marks(n, float(s[0]), float(s[-1]), "depth"))
