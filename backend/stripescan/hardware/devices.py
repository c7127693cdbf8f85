"""Device interfaces and the records they produce.

A real sensor replaces the simulator by implementing these Protocols; nothing
above ``hardware`` knows which one it talks to.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from stripescan.geometry.calibration import Calibration


@dataclass(frozen=True)
class Frame:
    """One camera frame, as the pipeline sees it.

    Attributes:
        image: (960, 1280) uint8 gray image, indexed (row, col).
        exposure_ms: exposure time it was taken with, ms.
        stage_mm: stage position at the middle of the exposure, mm.
        timestamp_s: capture time, seconds on the rig's clock.
        index: running frame number of the device.
    """

    image: npt.NDArray[np.uint8]
    exposure_ms: float
    stage_mm: float
    timestamp_s: float
    index: int


@dataclass(frozen=True)
class FrameTruth:
    """Ground truth of one simulated frame; the pipeline never sees it.

    Attributes:
        row: (W,) float64 true stripe row per column (projection of the lit
            surface point), NaN where nothing is visible.
        visible: (W,) bool, the column shows a lit surface point.
        point_part: (W, 3) float64 true surface point per column, part frame, mm
            (NaN where not visible).
        point_sensor: (W, 3) float64 the same point in the sensor frame, mm.
        reason: (W,) uint8 why a column is dark: 0 visible, 1 off the part,
            2 laser shadow, 3 camera occluded (self-block), 4 outside the image.
        sigma_px: (W,) float64 width (sigma) of the stripe core in the image before
            the sensor, px (NaN where not visible).
        peak_e: (W,) float64 expected electrons at the stripe peak (before
            saturation), e-.
    """

    row: npt.NDArray[np.float64]
    visible: npt.NDArray[np.bool_]
    point_part: npt.NDArray[np.float64]
    point_sensor: npt.NDArray[np.float64]
    reason: npt.NDArray[np.uint8]
    sigma_px: npt.NDArray[np.float64]
    peak_e: npt.NDArray[np.float64]

    REASONS = ("visible", "off_part", "laser_shadow", "camera_occluded", "outside_image")


class DeviceError(RuntimeError):
    """A device failed (dropped frame, stalled stage, limit hit)."""


@runtime_checkable
class Stage(Protocol):
    """A linear stage carrying the part along the scan direction."""

    @property
    def position_mm(self) -> float: ...
    @property
    def limits_mm(self) -> tuple[float, float]: ...
    @property
    def max_speed_mm_s(self) -> float: ...
    def move_to(self, position_mm: float) -> float:
        """Move (blocking) and return the position reached, mm."""
        ...


@runtime_checkable
class Camera(Protocol):
    """An area camera with a settable exposure time."""

    @property
    def resolution(self) -> tuple[int, int]:
        """(rows, cols)."""
        ...
    @property
    def exposure_limits_ms(self) -> tuple[float, float]: ...
    @property
    def frame_rate_hz(self) -> float: ...


@runtime_checkable
class Rig(Protocol):
    """The whole line structured light sensor with its stage, as the scan loop uses it."""

    @property
    def calibration(self) -> Calibration: ...
    @property
    def camera(self) -> Camera: ...
    @property
    def stage(self) -> Stage: ...

    def capture(self, exposure_ms: float, stage_mm: float | None = None) -> Frame:
        """Take one frame at an exposure, optionally moving the stage first."""
        ...
