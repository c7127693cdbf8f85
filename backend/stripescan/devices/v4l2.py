"""A camera on OpenCV's ``VideoCapture`` with the V4L2 backend (Linux webcams, USB3 cameras).

Exposure is manual: ``CAP_PROP_AUTO_EXPOSURE`` raw value 1 is V4L2's manual mode,
and ``CAP_PROP_EXPOSURE`` is ``exposure_time_absolute`` in 100 us units. A camera
shows a new exposure only some frames after it is set (about 2, plus the frames
already queued), so after a change the driver discards a stated number of
frames before it returns one; after a stage move it discards the queued ones
(exposed while the stage moved).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

import cv2
import numpy as np
import numpy.typing as npt

from stripescan.devices.protocols import DeviceError

LaserChannel = Literal["red", "green", "gray"]
LASER_CHANNELS: tuple[LaserChannel, ...] = ("red", "green", "gray")
V4L2_MANUAL_EXPOSURE = 1
"""``CAP_PROP_AUTO_EXPOSURE`` raw value of manual exposure on V4L2 (3: aperture priority)."""
EXPOSURE_UNIT_MS = 0.1
"""V4L2 ``exposure_time_absolute`` counts 100 us."""
BUFFER_FRAMES = 1
"""Frames the driver asks the device to queue (``CAP_PROP_BUFFERSIZE``)."""
SETTLE_FRAMES = 2
"""Frames a camera takes to show a new exposure, besides the queued ones."""


class V4l2Camera:
    """A V4L2 camera with manual exposure, giving (rows, cols) uint8 gray frames.

    Args:
        device: ``/dev/video0`` or its index 0.
        discard_frames: frames dropped after an exposure change (default
            ``SETTLE_FRAMES + BUFFER_FRAMES`` = 3).
        laser_channel: the colour channel a colour camera's frame is reduced to
            (``red`` for a red laser, ``green``, or ``gray`` for the luminance).
        exposure_limits_ms: the exposures the scan may ask for, ms.
        exposure_rtol: read-back exposure may differ from the set one by this
            fraction (at least one 100 us unit) before it counts as refused.
        resolution: (rows, cols) asked of the device, or None for its default.
        open_capture: ``cv2.VideoCapture`` (injectable: tests pass a fake).

    Raises:
        DeviceError: no such device, or it refuses manual exposure.
    """

    def __init__(self, device: int | str = 0, *, discard_frames: int | None = None,
                 laser_channel: LaserChannel = "red",
                 exposure_limits_ms: tuple[float, float] = (0.1, 50.0),
                 exposure_rtol: float = 0.05, resolution: tuple[int, int] | None = None,
                 open_capture: Callable[..., Any] = cv2.VideoCapture) -> None:
        if laser_channel not in LASER_CHANNELS:
            raise ValueError(f"laser_channel must be one of {', '.join(LASER_CHANNELS)}, "
                             f"got {laser_channel!r}")
        self.device = device
        self.discard_frames = SETTLE_FRAMES + BUFFER_FRAMES if discard_frames is None \
            else int(discard_frames)
        if self.discard_frames < 0:
            raise ValueError(f"discard_frames must be >= 0, got {discard_frames}")
        self.laser_channel = laser_channel
        self.exposure_rtol = exposure_rtol
        self._limits = exposure_limits_ms
        self._cap = open_capture(device, cv2.CAP_V4L2)
        if not self._cap.isOpened():
            raise DeviceError(f"camera: no video device {device} (missing, busy, or no "
                              "permission: is the user in the 'video' group?)")
        self._cap.set(cv2.CAP_PROP_BUFFERSIZE, BUFFER_FRAMES)
        if resolution is not None:
            self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, resolution[0])
            self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, resolution[1])
        if not self._cap.set(cv2.CAP_PROP_AUTO_EXPOSURE, V4L2_MANUAL_EXPOSURE):
            self._cap.release()
            raise DeviceError(f"camera {device}: refuses manual exposure (CAP_PROP_AUTO_EXPOSURE)")
        self._resolution = (int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT)),
                            int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH)))
        fps = float(self._cap.get(cv2.CAP_PROP_FPS))
        self._fps = fps if fps > 0 else 30.0
        self._units: int | None = None
        self._exposure_ms = float("nan")
        self._pending = 0

    # -- the Camera protocol ----------------------------------------------------------
    @property
    def resolution(self) -> tuple[int, int]:
        """(rows, cols)."""
        return self._resolution

    @property
    def exposure_limits_ms(self) -> tuple[float, float]:
        return self._limits

    @property
    def frame_rate_hz(self) -> float:
        return self._fps

    # -- frames -------------------------------------------------------------------------
    def set_exposure_ms(self, exposure_ms: float) -> float:
        """Set the exposure (whole 100 us units); the exposure read back, ms.

        Unchanged units are not sent again (and discard nothing).

        Raises:
            DeviceError: the device refuses the value or reads back another one.
        """
        units = max(1, round(exposure_ms / EXPOSURE_UNIT_MS))
        if units == self._units:
            return self._exposure_ms
        ok = bool(self._cap.set(cv2.CAP_PROP_EXPOSURE, units))
        read = float(self._cap.get(cv2.CAP_PROP_EXPOSURE))
        if not ok or abs(read - units) > max(1.0, self.exposure_rtol * units):
            self._units = None
            raise DeviceError(f"camera {self.device}: refuses an exposure of "
                              f"{units * EXPOSURE_UNIT_MS:.1f} ms (set {'ok' if ok else 'failed'}, "
                              f"reads back {read * EXPOSURE_UNIT_MS:.1f} ms)")
        self._units = units
        self._exposure_ms = read * EXPOSURE_UNIT_MS
        self._pending = max(self._pending, self.discard_frames)
        return self._exposure_ms

    def flush(self) -> None:
        """Drop the queued frames before the next :meth:`read` (e.g. after a stage move)."""
        self._pending = max(self._pending, BUFFER_FRAMES)

    def read(self) -> npt.NDArray[np.uint8]:
        """The next frame after the discards owed, (rows, cols) uint8.

        Raises:
            DeviceError: a read fails or gives an empty frame.
        """
        for _ in range(self._pending):
            if not self._cap.grab():
                raise DeviceError(f"camera {self.device}: grabbing a frame failed")
        self._pending = 0
        ok, image = self._cap.read()
        if not ok or image is None or image.size == 0:
            raise DeviceError(f"camera {self.device}: reading a frame failed (unplugged?)")
        return to_gray(np.asarray(image), self.laser_channel)

    def close(self) -> None:
        self._cap.release()


def to_gray(image: npt.NDArray[Any], channel: LaserChannel) -> npt.NDArray[np.uint8]:
    """A camera frame as (rows, cols) uint8: a BGR frame's laser channel, 16-bit scaled down.

    Args:
        image: (rows, cols) or (rows, cols, 3) BGR (OpenCV's order), uint8 or uint16.
        channel: ``red``, ``green`` or ``gray`` (the luminance).
    """
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    elif image.dtype != np.uint8:
        raise DeviceError(f"camera: frames of {image.dtype} are not supported (uint8, uint16)")
    if image.ndim == 2:
        return image
    if image.ndim != 3 or image.shape[2] != 3:
        raise DeviceError(f"camera: a frame of shape {image.shape} is neither gray nor BGR")
    if channel == "gray":
        return np.asarray(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), dtype=np.uint8)
    return np.ascontiguousarray(image[:, :, 2 if channel == "red" else 1])
