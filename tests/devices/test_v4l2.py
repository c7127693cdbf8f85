"""The V4L2 camera driver against a fake ``VideoCapture`` that lags exposure changes."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
import pytest

from stripescan.devices import Camera, DeviceError
from stripescan.devices.v4l2 import V4l2Camera, to_gray


class FakeCapture:
    """A V4L2 device: each frame's pixels hold the exposure (100 us units) it was taken
    with; a new exposure shows only ``lag`` frames after it is set.

    Args:
        lag: frames still taken at the old exposure after a change.
        colour: BGR frames (blue 10, green 20, red the exposure) instead of gray.
        refuse_above: set() of larger exposures returns False and reads back the old one.
        clamp_to: the device silently clamps exposures to this (the read-back shows it).
        fail_read_after: read() fails after this many frames.
    """

    def __init__(self, lag: int = 3, *, colour: bool = False, opened: bool = True,
                 refuse_above: int | None = None, clamp_to: int | None = None,
                 fail_read_after: int | None = None) -> None:
        self.lag, self.colour, self.opened = lag, colour, opened
        self.refuse_above, self.clamp_to = refuse_above, clamp_to
        self.fail_read_after = fail_read_after
        self.props: dict[int, float] = {cv2.CAP_PROP_FRAME_HEIGHT: 4,
                                        cv2.CAP_PROP_FRAME_WIDTH: 6, cv2.CAP_PROP_FPS: 25.0,
                                        cv2.CAP_PROP_EXPOSURE: 50.0}
        self.pipeline: list[float] = []  # exposures of the frames still to come (lagging)
        self.frames = 0
        self.released = False
        self.opened_with: tuple[Any, ...] = ()

    def __call__(self, *args: Any) -> FakeCapture:
        self.opened_with = args
        return self

    def isOpened(self) -> bool:  # noqa: N802 - OpenCV's name
        return self.opened

    def set(self, prop: int, value: float) -> bool:
        if prop == cv2.CAP_PROP_EXPOSURE:
            if self.refuse_above is not None and value > self.refuse_above:
                return False
            value = min(value, self.clamp_to) if self.clamp_to is not None else value
            old = self.props[prop]
            self.pipeline = [old] * self.lag
        self.props[prop] = value
        return True

    def get(self, prop: int) -> float:
        return self.props.get(prop, 0.0)

    def _next(self) -> float:
        self.frames += 1
        return self.pipeline.pop(0) if self.pipeline else self.props[cv2.CAP_PROP_EXPOSURE]

    def grab(self) -> bool:
        self._next()
        return True

    def read(self) -> tuple[bool, np.ndarray | None]:
        if self.fail_read_after is not None and self.frames >= self.fail_read_after:
            return False, None
        exposure = self._next()
        shape = (int(self.props[cv2.CAP_PROP_FRAME_HEIGHT]),
                 int(self.props[cv2.CAP_PROP_FRAME_WIDTH]))
        gray = np.full(shape, exposure, dtype=np.uint8)
        if not self.colour:
            return True, gray
        return True, np.dstack([np.full_like(gray, 10), np.full_like(gray, 20), gray])

    def release(self) -> None:
        self.released = True


def test_opens_v4l2_manual_with_a_one_frame_buffer() -> None:
    fake = FakeCapture()
    cam = V4l2Camera("/dev/video3", open_capture=fake)
    assert isinstance(cam, Camera)
    assert fake.opened_with == ("/dev/video3", cv2.CAP_V4L2)
    assert fake.props[cv2.CAP_PROP_AUTO_EXPOSURE] == 1
    assert fake.props[cv2.CAP_PROP_BUFFERSIZE] == 1
    assert cam.resolution == (4, 6) and cam.frame_rate_hz == 25.0
    cam.close()
    assert fake.released


@pytest.mark.parametrize("lag", [0, 1, 3, 5])
def test_frames_after_an_exposure_change_show_the_new_exposure(lag: int) -> None:
    fake = FakeCapture(lag=lag)
    cam = V4l2Camera(0, discard_frames=lag, open_capture=fake)
    assert cam.set_exposure_ms(1.2) == pytest.approx(1.2)  # 12 units of 100 us
    image = cam.read()
    assert image.shape == (4, 6) and image.dtype == np.uint8
    assert np.all(image == 12)
    assert fake.frames == lag + 1  # exactly the lagging frames were dropped
    # The same exposure again: nothing is sent, nothing discarded.
    assert cam.set_exposure_ms(1.2) == pytest.approx(1.2)
    before = fake.frames
    assert np.all(cam.read() == 12) and fake.frames == before + 1


def test_too_few_discards_return_a_frame_of_the_old_exposure() -> None:
    fake = FakeCapture(lag=3)
    cam = V4l2Camera(0, discard_frames=2, open_capture=fake)
    cam.set_exposure_ms(2.0)
    assert np.all(cam.read() == 50)  # still the 5 ms of before: the count matters


def test_the_default_discard_is_two_plus_the_buffer() -> None:
    fake = FakeCapture(lag=3)
    cam = V4l2Camera(0, open_capture=fake)
    assert cam.discard_frames == 3
    cam.set_exposure_ms(0.7)
    assert np.all(cam.read() == 7) and fake.frames == 4


def test_a_flush_drops_the_queued_frame() -> None:
    fake = FakeCapture(lag=0)
    cam = V4l2Camera(0, open_capture=fake)
    cam.set_exposure_ms(1.0)
    cam.read()
    before = fake.frames
    cam.flush()
    cam.read()
    assert fake.frames == before + 2


def test_a_refused_exposure() -> None:
    cam = V4l2Camera(0, open_capture=FakeCapture(refuse_above=100))
    with pytest.raises(DeviceError, match=r"refuses an exposure of 20.0 ms \(set failed, "
                                          r"reads back 5.0 ms\)"):
        cam.set_exposure_ms(20.0)
    clamped = V4l2Camera(0, open_capture=FakeCapture(clamp_to=80))
    assert clamped.set_exposure_ms(8.0) == pytest.approx(8.0)
    with pytest.raises(DeviceError, match=r"refuses an exposure of 30.0 ms \(set ok, "
                                          r"reads back 8.0 ms\)"):
        clamped.set_exposure_ms(30.0)


def test_a_read_back_within_tolerance_is_what_the_frame_reports() -> None:
    fake = FakeCapture(clamp_to=198)  # 19.8 ms for 20 ms asked: within 5 %
    cam = V4l2Camera(0, open_capture=fake)
    assert cam.set_exposure_ms(20.0) == pytest.approx(19.8)


def test_a_missing_device_and_a_failed_read() -> None:
    with pytest.raises(DeviceError, match="camera: no video device /dev/video9 "):
        V4l2Camera("/dev/video9", open_capture=FakeCapture(opened=False))
    cam = V4l2Camera(0, discard_frames=0, open_capture=FakeCapture(fail_read_after=1))
    cam.read()
    with pytest.raises(DeviceError, match="camera 0: reading a frame failed"):
        cam.read()


def test_a_missing_device_through_real_opencv() -> None:
    with pytest.raises(DeviceError, match="no video device /dev/video-stripescan-none"):
        V4l2Camera("/dev/video-stripescan-none")


@pytest.mark.parametrize(("channel", "value"), [("red", 30), ("green", 20)])
def test_a_colour_camera_gives_its_laser_channel(channel: str, value: int) -> None:
    cam = V4l2Camera(0, discard_frames=3, laser_channel=channel,  # type: ignore[arg-type]
                     open_capture=FakeCapture(colour=True))
    cam.set_exposure_ms(3.0)
    image = cam.read()
    assert image.shape == (4, 6) and image.dtype == np.uint8 and np.all(image == value)


def test_gray_is_opencvs_luminance_and_16_bit_is_scaled() -> None:
    bgr = np.dstack([np.full((2, 2), b, np.uint8) for b in (200, 100, 50)])
    expected = round(0.114 * 200 + 0.587 * 100 + 0.299 * 50)  # ITU-R BT.601
    assert np.all(np.abs(to_gray(bgr, "gray").astype(int) - expected) <= 1)
    assert np.all(to_gray(np.full((2, 2), 0xAB12, np.uint16), "gray") == 0xAB)
    with pytest.raises(ValueError, match="laser_channel must be one of red, green, gray"):
        V4l2Camera(0, laser_channel="blue", open_capture=FakeCapture())  # type: ignore[arg-type]
