"""Reading stripe image files: formats, channels, orientation, background, bad input."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from stripescan.imageio import ImageReadError, read_stripe_image


def _stripe(rows: int = 60, cols: int = 80) -> np.ndarray:
    r = np.arange(rows)[:, None]
    return np.round(np.clip(3 + 200 * np.exp(-0.5 * ((r - 30.3) / 2.0) ** 2) + 0 * np.arange(cols), 0, 255))


def _encode(image: np.ndarray, ext: str) -> bytes:
    ok, buf = cv2.imencode(ext, image)
    assert ok
    return buf.tobytes()


@pytest.mark.parametrize("ext", [".png", ".bmp", ".tif"])
def test_lossless_gray_formats_round_trip(ext: str) -> None:
    gray = _stripe().astype(np.uint8)
    np.testing.assert_array_equal(read_stripe_image(_encode(gray, ext)), gray)


def test_jpeg_is_read_close_to_the_original() -> None:
    gray = _stripe().astype(np.uint8)
    out = read_stripe_image(_encode(gray, ".jpg"))
    assert out.dtype == np.uint8 and out.shape == gray.shape
    assert np.abs(out.astype(int) - gray).max() < 12


def test_16_bit_is_scaled_to_8_bit() -> None:
    g16 = (_stripe() * 257).astype(np.uint16)
    out = read_stripe_image(_encode(g16, ".png"))
    np.testing.assert_array_equal(out, _stripe().astype(np.uint8))
    out_tif = read_stripe_image(_encode(g16, ".tif"))
    np.testing.assert_array_equal(out_tif, out)


def test_color_takes_the_laser_channel() -> None:
    red = _stripe().astype(np.uint8)
    bgr = np.stack([np.full_like(red, 7), np.full_like(red, 9), red], axis=2)
    data = _encode(bgr, ".png")
    np.testing.assert_array_equal(read_stripe_image(data), red)
    np.testing.assert_array_equal(read_stripe_image(data, channel="green"), 9)
    np.testing.assert_array_equal(read_stripe_image(data, channel="blue"), 7)
    gray = read_stripe_image(data, channel="gray")
    assert gray.shape == red.shape and gray.max() < red.max()
    bgra = np.concatenate([bgr, np.full_like(red, 255)[:, :, None]], axis=2)
    np.testing.assert_array_equal(read_stripe_image(_encode(bgra, ".png")), red)


def test_vertical_transposes_and_background_subtracts(tmp_path: Path) -> None:
    img = _stripe().astype(np.uint8)
    bg = np.full_like(img, 40)
    shot = np.clip(img.astype(int) + 40, 0, 255).astype(np.uint8)
    (tmp_path / "shot.png").write_bytes(_encode(shot.T.copy(), ".png"))
    (tmp_path / "bg.png").write_bytes(_encode(bg.T.copy(), ".png"))
    out = read_stripe_image(tmp_path / "shot.png", vertical=True, background=tmp_path / "bg.png")
    np.testing.assert_array_equal(out, np.clip(shot.astype(int) - 40, 0, 255))
    small = np.zeros((5, 5), np.uint8)
    with pytest.raises(ImageReadError, match=r"background is 5 x 5 px but the image is 80 x 60"):
        read_stripe_image(tmp_path / "shot.png", background=_encode(small, ".png"))


def _png_header(rows: int, cols: int) -> bytes:
    ihdr = struct.pack(">IIBBBBB", cols, rows, 8, 0, 0, 0, 0)
    chunk = b"IHDR" + ihdr
    return (b"\x89PNG\r\n\x1a\n" + struct.pack(">I", len(ihdr)) + chunk
            + struct.pack(">I", zlib.crc32(chunk)))


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"", "empty file"),
        (b"hello, this is text\n", "not an image"),
        (_encode(_stripe().astype(np.uint8), ".png")[:60], "corrupt or truncated PNG file"),
        (b"\xff\xd8\xff\xe0" + b"\x00" * 40, "corrupt or truncated JPEG file"),
        (_png_header(100_000, 100_000), "larger than the 64 Mpx"),
    ],
)
def test_bad_input_says_what_is_wrong(data: bytes, message: str) -> None:
    with pytest.raises(ImageReadError, match=message):
        read_stripe_image(data)


def test_missing_file_and_directory(tmp_path: Path) -> None:
    with pytest.raises(ImageReadError, match="no such file"):
        read_stripe_image(tmp_path / "nope.png")
    with pytest.raises(ImageReadError, match="is a directory"):
        read_stripe_image(tmp_path)
    with pytest.raises(ImageReadError, match="unknown channel"):
        read_stripe_image(b"x", channel="infrared")  # type: ignore[arg-type]
