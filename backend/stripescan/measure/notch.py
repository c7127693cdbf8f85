"""A notch in a profile: two shoulders, two walls and a bottom (the groove and the
gap-and-flush tools). docs/measure.md gives the maths."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from stripescan.measure.cloud import Array, MeasureError
from stripescan.measure.fit import Line, fit_line
from stripescan.measure.result import mark

SHOULDER_FRACTION = 0.25
"""The outer quarter of the section at each end is shoulder."""
WALL_BAND = (0.2, 0.8)
"""The wall points are those between 20 % and 80 % of the way from the bottom up to
their shoulder (clear of the rounded corners and mixed pixels)."""


@dataclass(frozen=True)
class Notch:
    """What :func:`find_notch` found on a profile (s along the section, z up), mm.

    Attributes:
        left, right: the shoulder lines z = a + b s (the same line for a groove).
        left_corner, right_corner: s where each wall meets its shoulder.
        left_wall, right_wall: the wall lines s = a + b z.
        depth_mm: the mean vertical distance of the bottom points below the shoulder line
            (the left one where the two differ).
        points: the shoulder, wall and bottom points used.
    """

    left: Line
    right: Line
    left_corner: float
    right_corner: float
    left_wall: Line
    right_wall: Line
    depth_mm: float
    points: int


def _corner(wall: Line, shoulder: Line) -> float:
    """s where the wall s = a + b z meets the shoulder z = c + d s."""
    return (wall.a + wall.b * shoulder.a) / (1.0 - wall.b * shoulder.b)


def wall_angle_deg(wall: Line) -> float:
    """A wall's angle from the horizontal (90 vertical), deg."""
    return float(np.degrees(np.arctan2(1.0, abs(wall.b))))


def find_notch(s: Array, z: Array, *, one_shoulder: bool) -> Notch:
    """The notch of a sorted (N,) profile: shoulder lines on the outer quarters (one
    line through both for ``one_shoulder``), the bottom (the middle half, along s, of the points
    deeper than 90 % of the notch's depth below the nearer shoulder), the walls (20-80 % of the way up), and
    their corners with the shoulders."""
    lo, hi = float(s[0]), float(s[-1])
    span = hi - lo
    on_left = s <= lo + SHOULDER_FRACTION * span
    on_right = s >= hi - SHOULDER_FRACTION * span
    if one_shoulder:
        both = on_left | on_right
        left = right = fit_line(s[both], z[both], what="shoulders", min_points=6)
    else:
        left = fit_line(s[on_left], z[on_left], what="left surface", min_points=3)
        right = fit_line(s[on_right], z[on_right], what="right surface", min_points=3)
    ref = np.minimum(left(s), right(s))
    below = ref - z
    depth_max = float(np.percentile(below, 99))
    if depth_max <= max(10 * left.rms, 0.02):
        raise MeasureError("no groove or gap below the shoulders in the section")
    core = below > 0.5 * depth_max
    centre = float(np.median(s[core]))
    deep = below > 0.9 * depth_max
    q1, q3 = np.percentile(s[deep], [25.0, 75.0])
    bottom = deep & (s >= q1) & (s <= q3)  # the middle of the deep part: no wall
    z_bottom = float(np.median(z[bottom]))
    left_wall = _wall(s, z, left, z_bottom, s < centre, "left wall")
    right_wall = _wall(s, z, right, z_bottom, s > centre, "right wall")
    depth = float(np.mean(left(s[bottom]) - z[bottom]))
    used = left.points + (0 if one_shoulder else right.points) + left_wall.points \
        + right_wall.points + int(bottom.sum())
    return Notch(left=left, right=right, left_corner=_corner(left_wall, left),
                 right_corner=_corner(right_wall, right), left_wall=left_wall,
                 right_wall=right_wall, depth_mm=depth, points=used)


def _wall(s: Array, z: Array, shoulder: Line, z_bottom: float,
          side: np.ndarray, what: str) -> Line:
    height = shoulder(s) - z_bottom
    frac = (z - z_bottom) / np.where(height > 0, height, np.nan)
    on = side & (frac > WALL_BAND[0]) & (frac < WALL_BAND[1])
    return fit_line(z[on], s[on], what=what, min_points=3)


def notch_marks(n: Notch, lo: float, hi: float, middle: str) -> tuple[dict[str, Any], ...]:
    """The notch to draw on its profile from s = ``lo`` to ``hi``: each shoulder line
    up to its corner, the corners, the walls down to the bottom (the left shoulder
    line less the depth, at the notch's middle) and the bottom between them, and at the
    middle a vertical ``middle`` mark: the depth below the left shoulder line ("depth")
    or the right line's height over the left one ("flush")."""
    lc, rc = n.left_corner, n.right_corner
    mid = (lc + rc) / 2
    z_b = float(n.left(mid)) - n.depth_mm
    lb, rb = float(n.left_wall(z_b)), float(n.right_wall(z_b))
    zl, zr = float(n.left(lc)), float(n.right(rc))
    to = (mid, float(n.left(mid)) - n.depth_mm) if middle == "depth" else (mid, float(n.right(mid)))
    return (mark("shoulder", (lo, float(n.left(lo))), (lc, zl)),
            mark("shoulder", (rc, zr), (hi, float(n.right(hi)))),
            mark("wall", (lc, zl), (lb, z_b), (rb, z_b), (rc, zr)),
            mark("corner", (lc, zl)), mark("corner", (rc, zr)),
            mark(middle, (mid, float(n.left(mid))), to))
