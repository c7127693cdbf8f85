"""Device interfaces and the records they produce.

A real sensor replaces the simulator by implementing these Protocols; nothing
above ``devices`` knows which one it talks to.

A :class:`Rig` has a lifecycle: the rig factory opens it (its devices are connected
when it is made), whoever opened it closes it (:meth:`Rig.close`, or a ``with``
block: :class:`RigLifecycle` gives every rig kind ``__enter__``/``__exit__``), and
:meth:`Rig.abort` stops a stage move in progress from another thread. What only
some rigs have is a typed capability checked with ``isinstance``: ground truth
(:class:`TruthSource`, the simulator), never ``getattr``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Protocol, Self, runtime_checkable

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


@dataclass(frozen=True)
class Faults:
    """Fault injection knobs of the simulated devices (all off by default): what a scan
    request may ask of the rig factory (``RigFactory(part, seed, faults)``), so it is
    declared with the protocols every layer sees; only the simulated rig honours it,
    every real kind refuses anything but the default.

    Attributes:
        drop_frame_every: every n-th capture raises DeviceError (0: never).
        corrupt_frame_every: every n-th capture returns a frame of random noise.
        stage_stall_at_mm: the stage refuses to move past this position (DeviceError).
    """

    drop_frame_every: int = 0
    corrupt_frame_every: int = 0
    stage_stall_at_mm: float | None = None


@dataclass(frozen=True)
class RigDescription:
    """What a rig is (:meth:`Rig.describe`).

    Attributes:
        kind: the rig kind that made it (``simulated``, ``grbl_simulated``, ...).
        sensor_px: the camera's frames, (width, height) px.
        exposure_limits_ms: the camera's (shortest, longest) exposure, ms.
        frame_rate_hz: the camera's frame rate, Hz.
        calibration: what the rig triangulates with.
    """

    kind: str
    sensor_px: tuple[int, int]
    exposure_limits_ms: tuple[float, float]
    frame_rate_hz: float
    calibration: Calibration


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
class PacedStage(Protocol):
    """A stage that scans at a speed of its own below its maximum (the simulated one)."""

    @property
    def speed_mm_s(self) -> float: ...


def scan_speed_mm_s(stage: Stage) -> float:
    """The speed a stage scans at, mm/s: its own (:class:`PacedStage`), else its maximum."""
    if isinstance(stage, PacedStage) and stage.speed_mm_s:
        return float(stage.speed_mm_s)
    return float(stage.max_speed_mm_s)


def stream_report_of(rig: Any) -> dict[str, Any] | None:
    """The buffer counts of a rig whose camera streams (a GenICam rig's ``stream_report``:
    delivered, broken by reason, skipped, discarded; report.json's ``camera_stream``),
    also through a rig wrapped with another calibration (its ``rig``); else None."""
    report = getattr(getattr(rig, "rig", rig), "stream_report", None)
    return dict(report) if isinstance(report, dict) else None


@runtime_checkable
class AbortableStage(Protocol):
    """A stage whose move in progress can be stopped from another thread (GRBL's
    jog-cancel); its ``move_to`` then raises DeviceError."""

    def abort(self) -> None: ...


@runtime_checkable
class Closeable(Protocol):
    """A device that holds something to release (a serial port, a camera)."""

    def close(self) -> None: ...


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

    @property
    def calibration_used(self) -> Any:
        """How the run's report names the calibration (None: the rig's own, "rig")."""
        ...
    @property
    def replay_log(self) -> Mapping[str, Any] | None:
        """How near a recorded rig's frames answered the requests (None: a live rig)."""
        ...

    def capture(self, exposure_ms: float, stage_mm: float | None = None) -> Frame:
        """Take one frame at an exposure, optionally moving the stage first."""
        ...

    def describe(self) -> RigDescription:
        """Its kind, sensor size, exposure limits, frame rate and calibration."""
        ...

    def abort(self) -> None:
        """Stop a stage move in progress (safe from any thread; a no-op when nothing
        moves); the capture it belongs to raises DeviceError."""
        ...

    def close(self) -> None:
        """Release the devices (laser off, ports closed); called once, always."""
        ...

    def __enter__(self) -> Rig: ...

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None: ...


@runtime_checkable
class TruthSource(Protocol):
    """A rig that knows the truth of its frames (the simulator): an optional
    capability, checked with ``isinstance(rig, TruthSource)``."""

    def truth(self, frame: Frame) -> FrameTruth:
        """Ground truth of one of its recent frames (KeyError: not kept)."""
        ...


class RigLifecycle:
    """What every rig kind shares: a context manager that closes it, a description
    from its camera and calibration, and nothing to abort or release by default.

    A subclass sets ``kind`` and has ``camera`` and ``calibration`` (the Rig protocol).
    """

    kind: str = "rig"
    calibration_used: Any = None

    @property
    def replay_log(self) -> Mapping[str, Any] | None:
        """A live rig plays no recording: None."""
        return None

    def describe(self) -> RigDescription:
        rig: Any = self
        height, width = rig.camera.resolution
        lo, hi = rig.camera.exposure_limits_ms
        return RigDescription(kind=self.kind, sensor_px=(int(width), int(height)),
                              exposure_limits_ms=(float(lo), float(hi)),
                              frame_rate_hz=float(rig.camera.frame_rate_hz),
                              calibration=rig.calibration)

    def abort(self) -> None:
        """Nothing moves for long: no-op."""

    def close(self) -> None:
        """Nothing to release: no-op."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
