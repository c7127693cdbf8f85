"""Reading stripe image files for the CLI and the web API.

A thin layer over OpenCV's decoder: PNG, BMP, JPEG and TIFF, 8- or 16-bit,
gray or color, each handed to the decoder only once its header
(:mod:`stripescan.imageheader`) has shown it within the size accepted; other formats
are refused by their signature. The result is always an (H, W) uint8 gray image with the
stripe running across the columns, which is what :mod:`stripescan.stripe`
expects.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
import numpy.typing as npt

from stripescan.imageheader import (
    ACCEPTED,
    MAX_DECODED_BYTES,
    MAX_PIXELS,
    MAX_SIDE_PX,
    DecodedSize,
    HeaderError,
    check_image,
)

Channel = Literal["red", "green", "blue", "gray"]
CHANNELS: tuple[Channel, ...] = ("red", "green", "blue", "gray")

__all__ = [
    "CHANNELS", "MAX_DECODED_BYTES", "MAX_PIXELS", "MAX_SIDE_PX", "Channel", "ImageReadError",
    "image_shape", "read_stripe_image",
]
NOT_AN_IMAGE = f"not an image (no {', '.join(ACCEPTED[:-1])} or {ACCEPTED[-1]} signature)"

_BGR_INDEX = {"blue": 0, "green": 1, "red": 2}


class ImageReadError(ValueError):
    """A stripe image file could not be used; the message says why, in one line."""


Source = str | Path | bytes | bytearray | memoryview


def read_stripe_image(
    source: Source,
    *,
    channel: Channel = "red",
    vertical: bool = False,
    background: Source | npt.NDArray[np.uint8] | None = None,
) -> npt.NDArray[np.uint8]:
    """Decode a stripe image into an (H, W) uint8 gray image.

    Args:
        source: a file path, or the file's bytes.
        channel: for color images, the laser's channel ("red", "green", "blue"),
            or "gray" for the luminance. Gray images ignore it.
        vertical: the stripe runs down the rows; transpose so it runs across the columns.
        background: a laser-off frame (path, bytes, or an already read image in
            the same orientation as the result) subtracted from the image,
            negative values clipped to 0.

    Returns:
        (H, W) uint8 gray, 16-bit input scaled to 0..255 (x 255 / 65535).

    Raises:
        ImageReadError: the file is missing, empty, not an image, corrupt, of an
            absurd size or unsupported pixel type, or its background does not match.
    """
    if channel not in CHANNELS:
        raise ImageReadError(f"unknown channel {channel!r}; expected one of {', '.join(CHANNELS)}")
    data = _read_bytes(source)
    gray = _to_gray(_decode(data), channel)
    if vertical:
        gray = np.ascontiguousarray(gray.T)
    if background is None:
        return gray
    if isinstance(background, np.ndarray):
        bg = background
    else:
        try:
            bg = read_stripe_image(background, channel=channel, vertical=vertical)
        except ImageReadError as exc:
            raise ImageReadError(f"background: {exc}") from None
    if bg.shape != gray.shape:
        raise ImageReadError(
            f"background is {bg.shape[0]} x {bg.shape[1]} px but the image is "
            f"{gray.shape[0]} x {gray.shape[1]} px"
        )
    diff = gray.astype(np.int16) - bg.astype(np.int16)
    return np.clip(diff, 0, 255).astype(np.uint8)


def image_shape(source: Source) -> tuple[int, int]:
    """(rows, cols) of an image from its header alone (the checks of
    :func:`read_stripe_image` before decoding; nothing is decoded).

    Raises:
        ImageReadError: as :func:`read_stripe_image` would before decoding.
    """
    size = _size(_read_bytes(source))
    return size.rows, size.cols


def _read_bytes(source: Source) -> bytes:
    if isinstance(source, bytes | bytearray | memoryview):
        data = bytes(source)
    else:
        path = Path(source)
        if not path.exists():
            raise ImageReadError("no such file")
        if path.is_dir():
            raise ImageReadError("is a directory, not an image file")
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise ImageReadError(f"cannot read: {exc.strerror or exc}") from None
    if not data:
        raise ImageReadError("empty file")
    return data


def _decode(data: bytes) -> npt.NDArray[Any]:
    size = _size(data)
    buf = np.frombuffer(data, dtype=np.uint8)
    try:
        image = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    except cv2.error:
        image = None
    if image is None or image.size == 0:
        raise ImageReadError(f"corrupt or truncated {size.kind} file")
    _check_size(image.shape[0], image.shape[1])
    return np.asarray(image)


def _size(data: bytes) -> DecodedSize:
    """The image's size from its header, refusing what must not reach a decoder."""
    try:
        return check_image(data)
    except HeaderError as exc:
        raise ImageReadError(str(exc)) from None


def _check_size(rows: int, cols: int) -> None:
    if rows <= 0 or cols <= 0:
        raise ImageReadError(f"image has no pixels ({rows} x {cols})")
    if rows > MAX_SIDE_PX or cols > MAX_SIDE_PX or rows * cols > MAX_PIXELS:
        raise ImageReadError(
            f"image of {rows} x {cols} px is larger than the {MAX_PIXELS // 1_000_000} Mpx "
            f"(and {MAX_SIDE_PX} px a side) accepted")


def _to_gray(image: npt.NDArray[Any], channel: Channel) -> npt.NDArray[np.uint8]:
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 3:
        if image.shape[2] not in (3, 4):
            raise ImageReadError(f"unsupported image with {image.shape[2]} channels")
        bgr = image[:, :, :3]
        if channel == "gray":
            plane = _scale(bgr)
            image = cv2.cvtColor(plane, cv2.COLOR_BGR2GRAY)
        else:
            image = bgr[:, :, _BGR_INDEX[channel]]
    elif image.ndim != 2:
        raise ImageReadError(f"unsupported image of shape {image.shape}")
    return np.ascontiguousarray(_scale(image))


def _scale(image: npt.NDArray[Any]) -> npt.NDArray[np.uint8]:
    """8-bit as is; 16-bit x 255 / 65535; float 0..1 x 255 (above 1: already 0..255)."""
    if image.dtype == np.uint8:
        return image.astype(np.uint8, copy=False)
    if image.dtype == np.uint16:
        return ((image.astype(np.uint32) * 255 + 32767) // 65535).astype(np.uint8)
    if image.dtype in (np.float32, np.float64):
        finite = np.nan_to_num(image.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        top = float(finite.max()) if finite.size else 0.0
        scale = 255.0 if top <= 1.0 else 1.0
        return np.clip(np.round(finite * scale), 0, 255).astype(np.uint8)
    raise ImageReadError(f"unsupported pixel type {image.dtype}")
