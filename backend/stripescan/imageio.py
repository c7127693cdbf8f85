"""Reading stripe image files for the CLI and the web API.

A thin layer over OpenCV's decoder: PNG, BMP, JPEG and TIFF, 8- or 16-bit,
gray or color. The result is always an (H, W) uint8 gray image with the
stripe running across the columns, which is what :mod:`stripescan.stripe`
expects.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
import numpy.typing as npt

Channel = Literal["red", "green", "blue", "gray"]
CHANNELS: tuple[Channel, ...] = ("red", "green", "blue", "gray")

MAX_PIXELS = 64_000_000
"""Largest image accepted (rows x cols); a 1280 x 960 frame has 1.2 M."""
MAX_SIDE_PX = 20_000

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
    size = _header_size(data)
    if size is not None:
        _check_size(*size)
    buf = np.frombuffer(data, dtype=np.uint8)
    try:
        image = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    except cv2.error:
        image = None
    if image is None or image.size == 0:
        kind = _kind(data)
        if kind is None:
            raise ImageReadError("not an image (no PNG, BMP, JPEG or TIFF signature)")
        raise ImageReadError(f"corrupt or truncated {kind} file")
    _check_size(image.shape[0], image.shape[1])
    return np.asarray(image)


def _check_size(rows: int, cols: int) -> None:
    if rows <= 0 or cols <= 0:
        raise ImageReadError(f"image has no pixels ({rows} x {cols})")
    if rows > MAX_SIDE_PX or cols > MAX_SIDE_PX or rows * cols > MAX_PIXELS:
        raise ImageReadError(
            f"image of {rows} x {cols} px is larger than the {MAX_PIXELS // 1_000_000} Mpx "
            f"(and {MAX_SIDE_PX} px a side) accepted"
        )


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


def _kind(data: bytes) -> str | None:
    if data.startswith(b"\x89PNG\r\n\x1a\n"):
        return "PNG"
    if data.startswith(b"BM"):
        return "BMP"
    if data.startswith(b"\xff\xd8"):
        return "JPEG"
    if data[:4] in (b"II*\x00", b"MM\x00*"):
        return "TIFF"
    return None


def _header_size(data: bytes) -> tuple[int, int] | None:
    """(rows, cols) from a PNG, BMP or JPEG header, before decoding; None if unknown."""
    kind = _kind(data)
    try:
        if kind == "PNG" and data[12:16] == b"IHDR":
            cols, rows = struct.unpack(">II", data[16:24])
            return rows, cols
        if kind == "BMP":
            cols, rows = struct.unpack("<ii", data[18:26])
            return abs(rows), cols
        if kind == "JPEG":
            return _jpeg_size(data)
    except struct.error:
        return None
    return None


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    i = 2
    while i + 9 < len(data):
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            i += 2
            continue
        (length,) = struct.unpack(">H", data[i + 2 : i + 4])
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            rows, cols = struct.unpack(">HH", data[i + 5 : i + 9])
            return (rows, cols) if rows else None  # height 0: given later (DNL)
        i += 2 + length
    return None
