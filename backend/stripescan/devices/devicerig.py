"""A rig made of separate devices: a frame source, a stage, a calibration file.

:class:`DeviceRig` implements the :class:`stripescan.devices.protocols.Rig` protocol
over any camera with a settable exposure (:class:`FrameSource`: the V4L2 camera,
or :class:`SimulatorCamera`, the physical simulator rendering at the position a
real stage confirmed) and any :class:`stripescan.devices.protocols.Stage`.
"""

from __future__ import annotations

import math
import time
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from stripescan.devices.protocols import (
    AbortableStage,
    Camera,
    Closeable,
    DeviceError,
    Frame,
    RigLifecycle,
    Stage,
)
from stripescan.geometry.calibration import Calibration


@runtime_checkable
class FrameSource(Camera, Protocol):
    """A camera that takes frames on request at a set exposure."""

    def set_exposure_ms(self, exposure_ms: float) -> float:
        """Set the exposure; the exposure the device reads back, ms."""
        ...

    def flush(self) -> None:
        """Drop frames queued before now (they were exposed while the stage moved)."""
        ...

    def read(self) -> npt.NDArray[np.uint8]:
        """The next frame at the set exposure, (rows, cols) uint8."""
        ...


class Laser(Protocol):
    """A laser that can be switched (a relay, a GPIO pin, GRBL's M3/M5)."""

    def set_on(self, on: bool) -> None: ...


class DeviceRig(RigLifecycle):
    """A camera, a stage and a calibration as the scan loop's Rig.

    Args:
        camera: the frame source; its resolution must match the calibration's.
        stage: the linear stage.
        calibration: the sensor's calibration (a ``calibration.json``).
        laser: switched on before the first frame and off on :meth:`close`;
            None: a laser that is always on.
        kind: the rig kind that made it (:meth:`describe`).

    Raises:
        DeviceError: the camera's resolution is not the calibration's.
    """

    def __init__(self, camera: FrameSource, stage: Stage, calibration: Calibration,
                 laser: Laser | None = None, *, kind: str = "device") -> None:
        size = (calibration.height, calibration.width)
        if tuple(camera.resolution) != size:
            raise DeviceError(f"camera: frames of {camera.resolution[0]} x {camera.resolution[1]} "
                              f"px, the calibration is for {size[0]} x {size[1]} px (rows x cols)")
        self.camera = camera
        self.stage = stage
        self.calibration = calibration
        self.laser = laser
        self.kind = kind
        self._laser_on = False
        self._index = 0
        self._at_mm: float | None = None  # where the last move left the stage

    def capture(self, exposure_ms: float, stage_mm: float | None = None) -> Frame:
        """Move the stage (blocking, confirmed), set the exposure, take one frame.

        The exposure is clamped to the camera's limits; the frame records the
        exposure the camera read back and the stage position it confirmed.

        Raises:
            DeviceError: from the stage or the camera; a frame of the wrong size.
        """
        if not math.isfinite(exposure_ms):
            raise ValueError(f"exposure_ms must be finite, got {exposure_ms}")
        lo, hi = self.camera.exposure_limits_ms
        exposure_ms = float(min(max(exposure_ms, lo), hi))
        # a frame taken again at the same position (a retake) does not move the stage
        moving = stage_mm is not None and (self._at_mm is None
                                           or abs(stage_mm - self._at_mm) > 1e-9)
        if moving and stage_mm is not None:
            if self.stage.move_to(stage_mm) > 0:
                self.camera.flush()
            self._at_mm = stage_mm
        used_ms = self.camera.set_exposure_ms(exposure_ms)
        if self.laser is not None and not self._laser_on:
            self.laser.set_on(True)
            self._laser_on = True
        image = self.camera.read()
        now_s = time.monotonic()
        if image.shape != (self.calibration.height, self.calibration.width):
            raise DeviceError(f"camera: a frame of {image.shape}, the calibration is for "
                              f"{(self.calibration.height, self.calibration.width)}")
        image.setflags(write=False)
        self._index += 1
        return Frame(image=image, exposure_ms=used_ms, stage_mm=self.stage.position_mm,
                     timestamp_s=now_s, index=self._index)

    def abort(self) -> None:
        """Stop the stage's move in progress (GRBL: jog-cancel), from any thread."""
        if isinstance(self.stage, AbortableStage):
            self.stage.abort()

    def close(self) -> None:
        """Laser off, then close the camera and the stage (those that can be closed)."""
        if self.laser is not None and self._laser_on:
            self.laser.set_on(False)
            self._laser_on = False
        for device in (self.camera, self.stage):
            if isinstance(device, Closeable):
                device.close()
