"""What a tool gives: its values, their units, the points it used, and the verdict
against a nominal and a tolerance (docs/measure.md)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from stripescan.measure.cloud import Pose


@dataclass(frozen=True)
class Measurement:
    """One tool's measurement.

    Attributes:
        values: value name -> number (mm, deg or mm3, by the name's suffix).
        points: how many points (or edge points) the values rest on.
        pose: for a tool other tools can be anchored to, the frame it found, in the
            tool's own frame (None: not an anchor).
        marks: for a section tool, what it found on the section's profile, to draw
            there: polylines ``{"label", "s_mm": [...], "z_mm": [...]}`` in (s, z) of the
            tool's frame (s along the section); one point is a marker.
    """

    values: dict[str, float]
    points: int
    pose: Pose | None = field(default=None)
    marks: tuple[dict[str, Any], ...] = field(default=())


def mark(label: str, *points: tuple[float, float]) -> dict[str, Any]:
    """A mark of :attr:`Measurement.marks`: a polyline (or a marker) through (s, z)."""
    return {"label": label, "s_mm": [float(p[0]) for p in points],
            "z_mm": [float(p[1]) for p in points]}


def unit_of(name: str) -> str:
    """The unit of a value by its name: ``..._deg`` deg, ``..._mm3`` mm3, else mm."""
    if name.endswith("_deg"):
        return "deg"
    if name.endswith("_mm3"):
        return "mm3"
    return "mm"


def verdict(values: Mapping[str, float], nominal: Mapping[str, float],
            tolerance: Mapping[str, Any]) -> bool | None:
    """True when every value with a nominal lies within nominal + [lower, upper];
    None without any nominal. (The job checks the nominal and tolerance keys before.)"""
    if not nominal:
        return None
    for key, want in nominal.items():
        lower, upper = tolerance[key]
        dev = values[key] - want
        if not lower <= dev <= upper:
            return False
    return True
