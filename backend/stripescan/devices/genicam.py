"""A GenICam camera (GigE Vision, USB3 Vision) through Aravis 0.8 and GObject introspection.

Aravis (``gir1.2-aravis-0.8``) is imported when a camera is opened, never at import
time: a workstation without PyGObject runs every other rig (:func:`load_aravis`
raises :class:`GenicamUnavailable`, one line saying what to install).

The camera runs in continuous acquisition into a bounded pool of buffers (``buffers``);
:meth:`GenicamCamera.read` pops the next complete buffer in order. Buffers that arrive
broken (missing packets, a wrong size, a timeout) are counted by status and never
returned, and gaps in the camera's frame ids (frames it sent that never arrived, or
found no free buffer, or came broken) are counted as skipped (:meth:`GenicamCamera.report`). After an
exposure change the frames already queued were exposed before it and are dropped
(``stale``), and the next ``discard_frames`` (default :data:`DISCARD_FRAMES`) too: the
one being exposed and the one being read out when the new value arrived.
"""

from __future__ import annotations

import importlib
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Literal

import cv2
import numpy as np
import numpy.typing as npt

from stripescan.devices.devicerig import DeviceRig
from stripescan.devices.protocols import DeviceError, Frame
from stripescan.devices.v4l2 import LASER_CHANNELS, LaserChannel

PixelFormat = Literal["Mono8", "BayerRG8", "BayerGR8", "BayerGB8", "BayerBG8"]
PIXEL_FORMATS: tuple[PixelFormat, ...] = ("Mono8", "BayerRG8", "BayerGR8", "BayerGB8", "BayerBG8")
DISCARD_FRAMES = 2
"""Frames dropped after an exposure change besides the queued ones: the frame being
exposed when the value arrived (overlapped exposure keeps the old one) and the next one,
which many sensors still start with the old value (the register takes effect at a
frame start)."""
BUFFERS = 8
"""Buffers in the stream's pool: the frames the camera may run ahead of the reader."""
TIMEOUT_S = 2.0
"""Longest wait for one buffer beyond an exposure and a frame period, s."""
MAX_BAD_BUFFERS = 20
"""Broken buffers in a row after which :meth:`GenicamCamera.read` gives up."""
ID_WRAP = 65535
"""GigE Vision 1.x block ids run 1..65535 and wrap to 1 (0 is not an id)."""
INSTALL_HINT = ("apt-get install gir1.2-aravis-0.8 aravis-tools libgirepository1.0-dev "
                "libcairo2-dev pkg-config; pip install 'stripescan[genicam]'")


class GenicamUnavailable(DeviceError):
    """PyGObject or Aravis 0.8 is not installed."""


def load_aravis() -> Any:
    """The ``Aravis`` 0.8 introspection module (:class:`GenicamUnavailable`: not installed)."""
    try:
        gi = importlib.import_module("gi")
        gi.require_version("Aravis", "0.8")
        return importlib.import_module("gi.repository.Aravis")
    except (ImportError, ValueError) as exc:
        raise GenicamUnavailable(f"GenICam cameras need PyGObject and Aravis 0.8, which are not "
                                 f"installed ({exc}): {INSTALL_HINT}") from None


def list_devices(aravis: Any) -> list[str]:
    """The device ids Aravis finds now (GigE Vision discovery, USB3 Vision; about 1 s)."""
    aravis.update_device_list()
    return [str(aravis.get_device_id(i)) for i in range(aravis.get_n_devices())]


@dataclass(frozen=True)
class GenicamFrame:
    """One complete buffer.

    Attributes:
        image: (rows, cols) uint8 gray image (a Bayer frame's laser channel).
        block_id: the camera's frame id (GigE Vision 1.x: 1..65535, wrapping).
        number: frames the camera sent since acquisition started (unwrapped ids, 1 first).
        timestamp_s: the camera's timestamp (its clock; the host's where it has none), s.
        exposure_ms: the exposure the camera read back when the frame was taken, ms.
    """

    image: npt.NDArray[np.uint8]
    block_id: int
    number: int
    timestamp_s: float
    exposure_ms: float


@dataclass
class StreamCounts:
    """What happened to the buffers so far (:meth:`GenicamCamera.report`).

    Attributes:
        delivered: complete frames returned by ``read``.
        broken: buffers dropped, by Aravis status (``missing_packets``, ``timeout``, ...).
        skipped: camera frame ids never seen in a complete buffer (broken, lost on the
            way, or sent while no buffer was free).
        stale: complete frames dropped because they were queued before an exposure
            change or a flush.
        discarded: complete frames dropped after an exposure change or a flush
            (``discard_frames`` each).
        out_of_order: buffers whose id went backwards (dropped).
        timeouts: waits for a buffer that ended with none.
        broken_pending: broken buffers since the last complete one: their ids show as
            ``skipped`` only once a complete buffer follows them.
    """

    delivered: int = 0
    broken: Counter[str] = field(default_factory=Counter)
    skipped: int = 0
    stale: int = 0
    discarded: int = 0
    out_of_order: int = 0
    timeouts: int = 0
    broken_pending: int = 0


def unwrap_id(previous: int | None, block_id: int) -> int:
    """Frames from ``previous`` to ``block_id`` (1: the next one; <= 0: backwards).

    A GigE Vision 1.x id wraps from 65535 to 1; a 64-bit id (GigE Vision 2) never does.
    """
    if previous is None:
        return 1
    step = block_id - previous
    if step <= 0 and previous > ID_WRAP - 1000 and block_id < 1000:
        step += ID_WRAP
    return step


def bayer_channel(raw: npt.NDArray[np.uint8], pattern: str,
                  channel: LaserChannel) -> npt.NDArray[np.uint8]:
    """The laser channel of a Bayer frame at full resolution (demosaiced).

    Args:
        raw: (rows, cols) uint8 mosaic.
        pattern: the GenICam order of the first two rows' first two pixels, ``RG``
            (row 0 R G, row 1 G B), ``GR``, ``GB`` or ``BG``.
        channel: ``red``, ``green`` or ``gray``.
    """
    # OpenCV names a pattern by the second row's second and third pixels: GenICam RG is
    # OpenCV's BG (cv2.COLOR_BayerBG2BGR), and so on.
    codes = {"RG": cv2.COLOR_BayerBG2BGR, "GR": cv2.COLOR_BayerGB2BGR,
             "GB": cv2.COLOR_BayerGR2BGR, "BG": cv2.COLOR_BayerRG2BGR}
    bgr = cv2.cvtColor(raw, codes[pattern])
    if channel == "gray":
        return np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY), dtype=np.uint8)
    return np.ascontiguousarray(bgr[:, :, 2 if channel == "red" else 1])


class GenicamCamera:
    """A GenICam camera in continuous acquisition, giving (rows, cols) uint8 frames.

    Args:
        device_id: the Aravis device id (``arv-tool-0.8``, ``Aravis-Fake-GV01``), an IP
            address, or None for the first camera found.
        resolution: (rows, cols) region asked of the camera (offset 0, 0), or None for
            the region it has.
        pixel_format: ``Mono8``, or a Bayer 8-bit format reduced to ``laser_channel``.
        laser_channel: the channel of a Bayer frame (``red``, ``green``, ``gray``).
        discard_frames: frames dropped after an exposure change besides the queued ones.
        buffers: the stream's pool of buffers.
        frame_rate_hz: frame rate asked of the camera; None: the one it has.
        exposure_limits_ms: the exposures the scan may ask for (within the camera's).
        gain: analogue gain asked of the camera (its ``Gain`` unit, often dB); None: kept.
        timeout_s: longest wait for one buffer beyond an exposure and a frame period, s.
        aravis: the Aravis module (None: :func:`load_aravis`).

    Raises:
        GenicamUnavailable: PyGObject or Aravis is not installed.
        DeviceError: no camera answers, or it refuses the settings.
    """

    def __init__(self, device_id: str | None = None, *, resolution: tuple[int, int] | None = None,
                 pixel_format: PixelFormat = "Mono8", laser_channel: LaserChannel = "red",
                 discard_frames: int | None = None, buffers: int = BUFFERS,
                 frame_rate_hz: float | None = None,
                 exposure_limits_ms: tuple[float, float] | None = None,
                 gain: float | None = None, timeout_s: float = TIMEOUT_S,
                 aravis: Any = None) -> None:
        if pixel_format not in PIXEL_FORMATS:
            raise ValueError(f"pixel_format must be one of {', '.join(PIXEL_FORMATS)}, "
                             f"got {pixel_format!r}")
        if laser_channel not in LASER_CHANNELS:
            raise ValueError(f"laser_channel must be one of {', '.join(LASER_CHANNELS)}, "
                             f"got {laser_channel!r}")
        self.discard_frames = DISCARD_FRAMES if discard_frames is None else int(discard_frames)
        if self.discard_frames < 0 or buffers < 2:
            raise ValueError(f"need discard_frames >= 0 and buffers >= 2, got "
                             f"{discard_frames} and {buffers}")
        self.pixel_format = pixel_format
        self.laser_channel = laser_channel
        self.timeout_s = float(timeout_s)
        self.counts = StreamCounts()
        self._ar = aravis if aravis is not None else load_aravis()
        self.device_id, self._cam = self._open(device_id)
        try:
            self._configure(resolution, frame_rate_hz, gain, exposure_limits_ms)
            self._stream = self._cam.create_stream(None, None)
            payload = int(self._cam.get_payload())
            for _ in range(int(buffers)):
                self._stream.push_buffer(self._ar.Buffer.new_allocate(payload))
            self._cam.start_acquisition()
        except Exception as exc:
            raise DeviceError(f"genicam {self.device_id}: {_message(exc)}") from None
        self.buffers = int(buffers)
        self._exposure_ms = float(self._cam.get_exposure_time()) / 1000.0
        self._last_id: int | None = None
        self._number = 0
        self._pending = 0
        self.last_frame: GenicamFrame | None = None
        """The frame :meth:`read_frame` returned last."""

    def _open(self, device_id: str | None) -> tuple[str, Any]:
        found = list_devices(self._ar)
        if not found:
            raise DeviceError("genicam: no camera answers (Aravis found none on the network "
                              "interfaces or USB: powered, cabled, on this subnet?)")
        wanted = device_id or found[0]
        try:
            return wanted, self._ar.Camera.new(wanted)
        except Exception as exc:
            raise DeviceError(f"genicam: camera {wanted} does not answer ({_message(exc)}; "
                              f"found: {', '.join(found)})") from None

    def _configure(self, resolution: tuple[int, int] | None, frame_rate_hz: float | None,
                   gain: float | None, limits_ms: tuple[float, float] | None) -> None:
        cam = self._cam
        cam.set_acquisition_mode(self._ar.AcquisitionMode.CONTINUOUS)
        cam.set_pixel_format_from_string(self.pixel_format)
        if resolution is not None:
            cam.set_region(0, 0, int(resolution[1]), int(resolution[0]))
        region = cam.get_region()
        self._resolution = (int(region.height), int(region.width))
        if resolution is not None and self._resolution != tuple(resolution):
            raise DeviceError(f"gives a region of {self._resolution[0]} x {self._resolution[1]} "
                              f"px, not the {resolution[0]} x {resolution[1]} asked (rows x cols)")
        if frame_rate_hz is not None:
            cam.set_frame_rate(float(frame_rate_hz))
        if gain is not None:
            self.set_gain(gain)
        bounds = cam.get_exposure_time_bounds()
        lo, hi = float(bounds.min) / 1000.0, float(bounds.max) / 1000.0
        if limits_ms is not None:
            lo, hi = max(lo, limits_ms[0]), min(hi, limits_ms[1])
        if not lo < hi:
            raise DeviceError(f"exposure limits {limits_ms} ms are outside the camera's "
                              f"{bounds.min / 1000.0}..{bounds.max / 1000.0} ms")
        self._limits = (lo, hi)
        sensor = cam.get_sensor_size()
        self.sensor_px = (int(sensor.width), int(sensor.height))
        self.model = f"{cam.get_vendor_name()} {cam.get_model_name()}"

    # -- the Camera protocol ----------------------------------------------------------
    @property
    def resolution(self) -> tuple[int, int]:
        """(rows, cols) of the frames (the camera's region)."""
        return self._resolution

    @property
    def exposure_limits_ms(self) -> tuple[float, float]:
        return self._limits

    @property
    def frame_rate_hz(self) -> float:
        return float(self._cam.get_frame_rate())

    # -- settings -----------------------------------------------------------------------
    @property
    def exposure_increment_ms(self) -> float:
        """The step of the camera's exposure, ms (1 us where it states none)."""
        for name in ("ExposureTime", "ExposureTimeAbs"):
            try:
                step = float(self._cam.get_float_increment(name))
            except Exception:  # noqa: S112 -- a camera has one of the two names
                continue
            return max(step, 1.0) / 1000.0
        return 0.001

    def set_exposure_ms(self, exposure_ms: float) -> float:
        """Set ``ExposureTime``; the exposure the camera reads back, ms.

        An unchanged value is not sent again (and discards nothing); a new one drops
        the queued frames and owes ``discard_frames`` more.

        Raises:
            DeviceError: the camera refuses it or reads back another value (more than
                its increment or 1 % away).
        """
        lo, hi = self._limits
        exposure_ms = float(min(max(exposure_ms, lo), hi))
        if abs(exposure_ms - self._exposure_ms) < 1e-9:
            return self._exposure_ms
        try:
            self._cam.set_exposure_time(exposure_ms * 1000.0)
            read_ms = float(self._cam.get_exposure_time()) / 1000.0
        except Exception as exc:
            raise DeviceError(f"genicam {self.device_id}: setting an exposure of "
                              f"{exposure_ms:.4g} ms failed ({_message(exc)})") from None
        tolerance = max(self.exposure_increment_ms, 0.01 * exposure_ms)
        if abs(read_ms - exposure_ms) > tolerance:
            raise DeviceError(f"genicam {self.device_id}: refuses an exposure of "
                              f"{exposure_ms:.4g} ms (reads back {read_ms:.4g} ms)")
        self._exposure_ms = read_ms
        self.flush()
        return read_ms

    def set_gain(self, gain: float) -> float:
        """Set the analogue gain (the camera's unit); the gain read back."""
        try:
            self._cam.set_gain(float(gain))
            read = float(self._cam.get_gain())
        except Exception as exc:
            raise DeviceError(f"genicam {self.device_id}: setting a gain of {gain} failed "
                              f"({_message(exc)})") from None
        self.flush()
        return read

    @property
    def gain(self) -> float | None:
        """The gain the camera reads back (None: it has no gain)."""
        try:
            return float(self._cam.get_gain())
        except Exception:
            return None

    # -- frames -------------------------------------------------------------------------
    def flush(self) -> None:
        """Drop the frames queued now (counted ``stale``) and owe ``discard_frames`` more:
        after an exposure change, or a stage move (they were exposed before or during it)."""
        while (buffer := self._stream.try_pop_buffer()) is not None:
            if buffer.get_status() == self._ar.BufferStatus.SUCCESS:
                self.counts.stale += 1
                self._track(buffer)
            else:
                self.counts.broken[_status(buffer)] += 1
            self._stream.push_buffer(buffer)
        self._pending = self.discard_frames

    def read(self) -> npt.NDArray[np.uint8]:
        """The next complete frame after the discards owed, (rows, cols) uint8."""
        return self.read_frame().image

    def read_frame(self) -> GenicamFrame:
        """The next complete frame in order, after the discards owed.

        Raises:
            DeviceError: no buffer within the timeout, or ``MAX_BAD_BUFFERS`` broken
                ones in a row.
        """
        bad = 0
        while True:
            frame = self._next()
            if frame is None:
                bad += 1
                if bad >= MAX_BAD_BUFFERS:
                    raise DeviceError(f"genicam {self.device_id}: {bad} broken buffers in a "
                                      f"row ({self._counts_text()})")
                continue
            bad = 0
            if self._pending > 0:
                self._pending -= 1
                self.counts.discarded += 1
                continue
            self.counts.delivered += 1
            self.last_frame = frame
            return frame

    def _next(self) -> GenicamFrame | None:
        """The next buffer as a frame, or None where it was broken (counted)."""
        wait_s = self.timeout_s + self._exposure_ms / 1000.0 + 1.0 / max(self.frame_rate_hz, 0.1)
        buffer = self._stream.timeout_pop_buffer(int(wait_s * 1e6))
        if buffer is None:
            self.counts.timeouts += 1
            raise DeviceError(f"genicam {self.device_id}: no frame within {wait_s:.1f} s "
                              f"({self._counts_text()})")
        try:
            if buffer.get_status() != self._ar.BufferStatus.SUCCESS:
                self.counts.broken_pending += 1
                self.counts.broken[_status(buffer)] += 1  # its id is unreliable (a lost
                return None  # leader leaves the buffer's previous one): not followed
            if not self._track(buffer):
                return None
            image = self._image(buffer)
            if image is None:
                self.counts.broken["size_mismatch"] += 1
                return None
            stamp_ns = int(buffer.get_timestamp()) or int(buffer.get_system_timestamp())
            return GenicamFrame(image=image, block_id=int(buffer.get_frame_id()),
                                number=self._number, timestamp_s=stamp_ns * 1e-9,
                                exposure_ms=self._exposure_ms)
        finally:
            self._stream.push_buffer(buffer)

    def _track(self, buffer: Any) -> bool:
        """Follow the camera's frame ids: count gaps; False where the id went backwards."""
        block_id = int(buffer.get_frame_id())
        step = unwrap_id(self._last_id, block_id)
        if step <= 0:
            self.counts.out_of_order += 1
            return False
        if self._last_id is not None:
            self.counts.skipped += step - 1
        else:  # broken buffers before the first complete one: frames never delivered
            self.counts.skipped += self.counts.broken_pending
        self.counts.broken_pending = 0
        self._last_id = block_id
        self._number += step
        return True

    def _image(self, buffer: Any) -> npt.NDArray[np.uint8] | None:
        rows, cols = self._resolution
        if (int(buffer.get_image_height()), int(buffer.get_image_width())) != (rows, cols):
            return None
        data = np.frombuffer(buffer.get_image_data(), dtype=np.uint8)
        if data.size != rows * cols:
            return None
        raw = data.reshape(rows, cols).copy()
        if self.pixel_format == "Mono8":
            return raw
        return bayer_channel(raw, self.pixel_format[5:7], self.laser_channel)

    def report(self) -> dict[str, Any]:
        """The counts so far (:class:`StreamCounts`) and Aravis's stream statistics."""
        c = self.counts
        stats: dict[str, int] = {}
        try:
            stats = {str(self._stream.get_info_name(i)): int(self._stream.get_info_uint64(i))
                     for i in range(self._stream.get_n_infos())}
        except Exception:  # an older Aravis: no per-stream infos
            stats = {}
        return {"device_id": self.device_id, "delivered": c.delivered,
                "broken": dict(c.broken), "broken_total": sum(c.broken.values()),
                "skipped": c.skipped, "stale": c.stale, "discarded": c.discarded,
                "discard_frames": self.discard_frames, "out_of_order": c.out_of_order,
                "timeouts": c.timeouts, "broken_pending": c.broken_pending,
                "buffers": self.buffers, "stream": stats}

    def _counts_text(self) -> str:
        c = self.counts
        return (f"{c.delivered} delivered, {sum(c.broken.values())} broken, {c.skipped} "
                f"skipped, {c.timeouts} timeouts")

    def close(self) -> None:
        """Stop the acquisition and release the camera (once)."""
        cam, self._cam = self._cam, None
        if cam is None:
            return
        try:
            cam.stop_acquisition()
        except Exception:  # noqa: S110 -- a camera unplugged mid-run cannot stop
            pass
        self._stream = None


class GenicamRig(DeviceRig):
    """A :class:`DeviceRig` over a :class:`GenicamCamera`: its frames carry the camera's
    timestamp and frame number, and :attr:`stream_report` its buffer counts."""

    camera: GenicamCamera

    def capture(self, exposure_ms: float, stage_mm: float | None = None) -> Frame:
        frame = super().capture(exposure_ms, stage_mm)
        last = self.camera.last_frame
        assert last is not None
        return Frame(image=frame.image, exposure_ms=frame.exposure_ms, stage_mm=frame.stage_mm,
                     timestamp_s=last.timestamp_s, index=last.number)

    @property
    def stream_report(self) -> dict[str, Any]:
        """The camera's buffer counts (:meth:`GenicamCamera.report`)."""
        return self.camera.report()


def _status(buffer: Any) -> str:
    return str(buffer.get_status().value_nick).replace("-", "_")


def _message(exc: BaseException) -> str:
    return str(getattr(exc, "message", None) or exc)
