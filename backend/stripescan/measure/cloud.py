"""What the measurement tools work on: a cloud with its scan lines, regions, sections,
and the pose of an anchor (docs/measure.md).

Pure: arrays in, arrays out. Coordinates are the part frame of ``cloud.csv`` (x_mm across
the laser line, y_mm along the scan, z_mm up), or an anchor's frame: the part frame
turned by the anchor's angle about z and moved to the anchor's origin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


class MeasureError(ValueError):
    """A tool cannot measure: the message says why (a region outside the scan, too few
    points, a feature not found)."""


@dataclass(frozen=True)
class Pose:
    """Where an anchor's frame lies in the part frame: local = R(-angle) (p - origin).

    Attributes:
        x_mm, y_mm: the frame's origin in the part frame, mm.
        angle_rad: its turn about z (counter-clockwise seen from above), rad.
    """

    x_mm: float = 0.0
    y_mm: float = 0.0
    angle_rad: float = 0.0

    def to_part(self, x_mm: float, y_mm: float) -> tuple[float, float]:
        """A point of this frame in the part frame."""
        c, s = np.cos(self.angle_rad), np.sin(self.angle_rad)
        return (self.x_mm + c * x_mm - s * y_mm, self.y_mm + s * x_mm + c * y_mm)

    def child(self, x_mm: float, y_mm: float, angle_rad: float = 0.0) -> Pose:
        """The pose of a frame at (x, y), turned by ``angle_rad``, given in this frame."""
        ox, oy = self.to_part(x_mm, y_mm)
        return Pose(ox, oy, self.angle_rad + angle_rad)


@dataclass(frozen=True)
class Cloud:
    """A run's points and the scan line (profile) each came from.

    Attributes:
        points: (N, 3) float64 x, y, z, mm.
        line: (N,) int64 the profile of each point (its frame, or its stage position).
    """

    points: Array
    line: npt.NDArray[np.int64]

    @staticmethod
    def of(points: npt.ArrayLike, line: npt.ArrayLike | None = None) -> Cloud:
        """A cloud of (N, 3) points; without ``line`` the profiles are the distinct y
        (to 1 um), which is the stage position of a straight scan."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        p = p[np.isfinite(p).all(axis=1)] if line is None else p
        if line is None:
            _, ids = np.unique(np.round(p[:, 1], 3), return_inverse=True)
            line = ids
        return Cloud(points=p, line=np.asarray(line, dtype=np.int64).reshape(-1))

    def in_frame(self, pose: Pose) -> Cloud:
        """The same cloud in the frame of ``pose``."""
        if pose == Pose():
            return self
        c, s = np.cos(pose.angle_rad), np.sin(pose.angle_rad)
        dx = self.points[:, 0] - pose.x_mm
        dy = self.points[:, 1] - pose.y_mm
        local = np.stack([c * dx + s * dy, -s * dx + c * dy, self.points[:, 2]], axis=1)
        return Cloud(points=local, line=self.line)

    def bounds(self) -> tuple[float, float, float, float]:
        """(x_lo, x_hi, y_lo, y_hi) of the points, mm."""
        if not len(self.points):
            return (0.0, 0.0, 0.0, 0.0)
        lo = self.points[:, :2].min(axis=0)
        hi = self.points[:, :2].max(axis=0)
        return (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))


@dataclass(frozen=True)
class Region:
    """A rectangle x in [x_lo, x_hi], y in [y_lo, y_hi] (mm) of the tool's frame."""

    x_mm: tuple[float, float]
    y_mm: tuple[float, float]

    def describe(self) -> str:
        return (f"region x [{self.x_mm[0]:g}, {self.x_mm[1]:g}] "
                f"y [{self.y_mm[0]:g}, {self.y_mm[1]:g}] mm")

    def centre(self) -> tuple[float, float]:
        return ((self.x_mm[0] + self.x_mm[1]) / 2, (self.y_mm[0] + self.y_mm[1]) / 2)

    def area_mm2(self) -> float:
        return (self.x_mm[1] - self.x_mm[0]) * (self.y_mm[1] - self.y_mm[0])


@dataclass(frozen=True)
class Section:
    """A line of the tool's frame with a band around it: across the laser line at
    ``y_mm`` (``along`` False: the profile runs along x over ``span_mm``) or along the
    scan at ``x_mm`` (``along`` True: it runs along y).

    Attributes:
        at_mm: the section's y (across) or x (along), mm.
        span_mm: (lo, hi) of the profile coordinate, mm.
        along: True for a section along the scan.
        band_mm: the points within ``band_mm / 2`` of the line are the profile's.
    """

    at_mm: float
    span_mm: tuple[float, float]
    along: bool = False
    band_mm: float = 1.0

    def region(self) -> Region:
        half = self.band_mm / 2
        band = (self.at_mm - half, self.at_mm + half)
        return Region(x_mm=band, y_mm=self.span_mm) if self.along else \
            Region(x_mm=self.span_mm, y_mm=band)

    def describe(self) -> str:
        axis, other = ("x", "y") if self.along else ("y", "x")
        return (f"section {axis} = {self.at_mm:g} mm, {other} [{self.span_mm[0]:g}, "
                f"{self.span_mm[1]:g}] mm")


def select(cloud: Cloud, region: Region, *, min_points: int = 3,
           what: str | None = None) -> tuple[Array, npt.NDArray[np.int64]]:
    """The (M, 3) points of ``region`` and their scan lines.

    Raises:
        MeasureError: the region lies outside the scanned area, or holds fewer than
            ``min_points`` points.
    """
    label = what or region.describe()
    p = cloud.points
    x0, x1, y0, y1 = cloud.bounds()
    if (region.x_mm[1] < x0 or region.x_mm[0] > x1 or region.y_mm[1] < y0
            or region.y_mm[0] > y1 or not len(p)):
        raise MeasureError(
            f"{label} is outside the scanned area (x [{x0:.1f}, {x1:.1f}] "
            f"y [{y0:.1f}, {y1:.1f}] mm)")
    inside = ((p[:, 0] >= region.x_mm[0]) & (p[:, 0] <= region.x_mm[1])
              & (p[:, 1] >= region.y_mm[0]) & (p[:, 1] <= region.y_mm[1]))
    n = int(inside.sum())
    if n < min_points:
        raise MeasureError(f"{label} holds {n} points, too few (at least {min_points})")
    return p[inside], cloud.line[inside]


def profile(cloud: Cloud, section: Section, *, min_points: int = 5) -> tuple[Array, Array]:
    """(s, z) of the section's points sorted by s, the coordinate along the section."""
    pts, _ = select(cloud, section.region(), min_points=min_points, what=section.describe())
    s = pts[:, 1] if section.along else pts[:, 0]
    order = np.argsort(s, kind="stable")
    return s[order], pts[order, 2]
