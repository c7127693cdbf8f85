"""What an image file is and how large it decodes, from its first bytes, before decoding.

Only PNG, BMP, JPEG and TIFF are accepted, and only when their header gives the size:
a file is handed to a decoder only after :func:`decoded_size` has read, from the same
bytes the decoder will read, how many pixels it holds. Other formats OpenCV could
decode (GIF, JPEG 2000, WebP, HDR, ...) are refused by their signature: their decoders
allocate what the header claims, and a 35-byte GIF can claim 400 Mpx.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

ACCEPTED: tuple[str, ...] = ("PNG", "BMP", "JPEG", "TIFF")
MAX_PIXELS = 64_000_000
"""Largest image accepted (rows x cols); a 1280 x 960 frame has 1.2 M."""
MAX_SIDE_PX = 20_000
MAX_DECODED_BYTES = 8 * MAX_PIXELS
"""Largest decoded image accepted, bytes: a 16-bit BGRA image of MAX_PIXELS (512 MB)."""

_ACCEPTED_SIGNATURES: tuple[tuple[bytes, str], ...] = (
    (b"\x89PNG\r\n\x1a\n", "PNG"),
    (b"BM", "BMP"),
    (b"\xff\xd8\xff", "JPEG"),
    (b"II*\x00", "TIFF"),
    (b"MM\x00*", "TIFF"),
)
_REFUSED_SIGNATURES: tuple[tuple[bytes, str], ...] = (
    (b"GIF87a", "GIF"),
    (b"GIF89a", "GIF"),
    (b"\x00\x00\x00\x0cjP  \r\n\x87\n", "JPEG 2000"),
    (b"\xff\x4f\xff\x51", "JPEG 2000"),
    (b"#?RADIANCE", "Radiance HDR"),
    (b"#?RGBE", "Radiance HDR"),
    (b"v/1\x01", "OpenEXR"),
    (b"\x59\xa6\x6a\x95", "Sun raster"),
    (b"II+\x00", "BigTIFF"),
    (b"MM\x00+", "BigTIFF"),
    (b"\xff\x0a", "JPEG XL"),
)


class HeaderError(ValueError):
    """The file is not an accepted image, or its header does not give its size."""


@dataclass(frozen=True)
class DecodedSize:
    """How large an image decodes.

    Attributes:
        kind: "PNG", "BMP", "JPEG" or "TIFF".
        rows, cols: its size, px.
        bytes_per_px: the most bytes a pixel of it takes decoded (all its channels).
    """

    kind: str
    rows: int
    cols: int
    bytes_per_px: int


def refused_kind(data: bytes) -> str | None:
    """The name of a known image format that is not accepted, or None."""
    for signature, name in _REFUSED_SIGNATURES:
        if data.startswith(signature):
            return name
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return "WebP"
    if data[4:12] in (b"ftypavif", b"ftypavis"):
        return "AVIF"
    if len(data) > 2 and data[:1] == b"P" and data[1:2] in b"1234567Ff" and data[2] in b" \t\r\n":
        return "PNM" if data[1:2] in b"1234567" else "PFM"
    return None


def accepted_kind(data: bytes) -> str | None:
    """"PNG", "BMP", "JPEG" or "TIFF" by the file's signature; None for anything else."""
    for signature, name in _ACCEPTED_SIGNATURES:
        if data.startswith(signature):
            return name
    return None


def decoded_size(data: bytes) -> DecodedSize:
    """The size of an accepted image, from its header.

    Raises:
        HeaderError: not PNG, BMP, JPEG or TIFF, or the header does not give the size.
    """
    kind = accepted_kind(data)
    if kind is None:
        raise HeaderError(f"not one of the accepted formats ({', '.join(ACCEPTED)})")
    read = {"PNG": _png, "BMP": _bmp, "JPEG": _jpeg, "TIFF": _tiff}[kind]
    try:
        size = read(data)
    except (struct.error, IndexError):
        size = None
    if size is None:
        raise HeaderError(f"corrupt or truncated {kind} file (its header gives no size)")
    rows, cols, bytes_per_px = size
    return DecodedSize(kind, rows, cols, bytes_per_px)


def _png(data: bytes) -> tuple[int, int, int] | None:
    if data[12:16] != b"IHDR":  # libpng requires IHDR first
        return None
    cols, rows, depth, color = struct.unpack(">IIBB", data[16:26])
    channels = {0: 1, 2: 3, 3: 4, 4: 4, 6: 4}.get(color, 4)  # palette, gray+alpha: BGRA
    return rows, cols, channels * (2 if depth == 16 else 1)


def _bmp(data: bytes) -> tuple[int, int, int] | None:
    (header,) = struct.unpack("<I", data[14:18])
    if header == 12:  # BITMAPCOREHEADER: 16-bit sizes
        cols, rows = struct.unpack("<HH", data[18:22])
    else:
        cols, rows = struct.unpack("<ii", data[18:26])
    return abs(rows), cols, 4


def _jpeg(data: bytes) -> tuple[int, int, int] | None:
    """The first frame header (SOFn), found the way libjpeg finds it: bytes before a
    marker are skipped, fill bytes (0xFF) too, 0xFF00 is no marker."""
    i, n = 2, len(data)
    while i < n:
        while i < n and data[i] != 0xFF:
            i += 1
        while i < n and data[i] == 0xFF:
            i += 1
        if i >= n:
            return None
        marker = data[i]
        i += 1
        if marker == 0x00 or marker == 0x01 or 0xD0 <= marker <= 0xD7:
            continue
        if marker in (0xD8, 0xD9, 0xDA):  # a second SOI, or EOI or SOS before any frame
            return None
        (length,) = struct.unpack(">H", data[i : i + 2])
        if length < 2:
            return None
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            precision, rows, cols, components = struct.unpack(">BHHB", data[i + 2 : i + 8])
            if rows == 0:  # the height comes later (DNL): libjpeg cannot size it either
                return None
            return rows, cols, max(components, 1) * (2 if precision > 8 else 1)
        i += length
    return None


def _tiff(data: bytes) -> tuple[int, int, int] | None:
    """Width and length of the first image (IFD), which is the one OpenCV decodes."""
    order = "<" if data[:2] == b"II" else ">"
    (ifd,) = struct.unpack(order + "I", data[4:8])
    (count,) = struct.unpack(order + "H", data[ifd : ifd + 2])
    tags: dict[int, int] = {}
    for entry in range(ifd + 2, ifd + 2 + 12 * count, 12):
        tag, kind, values = struct.unpack(order + "HHI", data[entry : entry + 8])
        if kind not in (3, 4) or not values:  # SHORT, LONG
            continue
        width = 2 if kind == 3 else 4
        at = entry + 8
        if values * width > 4:  # the values lie elsewhere: take the first
            (at,) = struct.unpack(order + "I", data[entry + 8 : entry + 12])
        tags[tag] = struct.unpack(order + ("H" if kind == 3 else "I"), data[at : at + width])[0]
    if 256 not in tags or 257 not in tags:
        return None
    samples, bits = tags.get(277, 1), tags.get(258, 1)
    return tags[257], tags[256], max(samples, 4) * max(1, -(-bits // 8))
