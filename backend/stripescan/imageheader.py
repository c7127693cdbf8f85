"""What an image file is and how large it decodes, from its first bytes, before decoding.

Only PNG, BMP, JPEG and TIFF are accepted, and only when their header gives the size:
a file is handed to a decoder only after :func:`check_image` has read, from the same
bytes the decoder will read, how many pixels it holds, and for a TIFF how large each of
its tiles or strips is (the decoder allocates one whole, whatever the image's size).
The kind is judged from the bytes, never from a file name. Other formats OpenCV could
decode (GIF, JPEG 2000, WebP, HDR, ...) are refused by their signature: their decoders
allocate what the header claims, and a 35-byte GIF can claim 400 Mpx.

:func:`check_npy` does the same for a ``.npy`` array: its header is read (shape, dtype)
and checked against the same limits, and against the bytes that follow, before any
array is allocated.
"""

from __future__ import annotations

import io
import math
import struct
from dataclasses import dataclass

import numpy as np
from numpy.lib import format as npy_format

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
        block: (rows, cols) of the largest piece the decoder allocates at once beside
            the image (a TIFF's tile or strip), or None.
        tiled: the block is a tile (else a strip).
    """

    kind: str
    rows: int
    cols: int
    bytes_per_px: int
    block: tuple[int, int] | None = None
    tiled: bool = False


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
    kind = accepted_kind(data) or ("GIF" if refused_kind(data) == "GIF" else None)
    if kind is None:
        raise HeaderError(f"not one of the accepted formats ({', '.join(ACCEPTED)})")
    read = {"PNG": _png, "BMP": _bmp, "JPEG": _jpeg, "TIFF": _tiff, "GIF": _gif}[kind]
    try:
        size = read(data)
    except (struct.error, IndexError):
        size = None
    if size is None:
        raise HeaderError(f"corrupt or truncated {kind} file (its header gives no size)")
    return size


def _accepted_text(accept: tuple[str, ...]) -> str:
    return ", ".join(accept[:-1]) + " or " + accept[-1] if len(accept) > 1 else accept[0]


def check_image(data: bytes, *, accept: tuple[str, ...] = ACCEPTED) -> DecodedSize:
    """The one check before any decoder sees an uploaded image: its kind from its bytes
    (one of ``accept``), and its size, its tiles' or strips' size and its decoded bytes
    within :data:`MAX_PIXELS`, :data:`MAX_SIDE_PX` and :data:`MAX_DECODED_BYTES`.

    Raises:
        HeaderError: the one-line reason (another format, no signature, no size in the
            header, or too large).
    """
    kind = accepted_kind(data) or refused_kind(data)
    if kind is None:
        raise HeaderError(f"not an image (no {_accepted_text(ACCEPTED)} signature)"
                          if accept == ACCEPTED else
                          f"not a {_accepted_text(accept)} image (no signature of one)")
    if kind not in accept:
        raise HeaderError(f"{kind} images are not accepted: send {_accepted_text(accept)}")
    size = decoded_size(data)
    _check_side(size.rows, size.cols)
    if size.block is not None:
        rows, cols = size.block
        if rows <= 0 or cols <= 0 or rows > MAX_SIDE_PX or cols > MAX_SIDE_PX or (
                rows * cols > MAX_PIXELS):
            what = "tiles" if size.tiled else "strips"
            raise HeaderError(
                f"image of {size.rows} x {size.cols} px in {what} of {rows} x {cols} px: "
                f"a {what[:-1]} is larger than the {MAX_PIXELS // 1_000_000} Mpx (and "
                f"{MAX_SIDE_PX} px a side) accepted")
    pixels = max(size.rows * size.cols, math.prod(size.block or (0, 0)))
    if pixels * size.bytes_per_px > MAX_DECODED_BYTES:
        raise HeaderError(
            f"image of {size.rows} x {size.cols} px with up to {size.bytes_per_px} bytes a "
            f"pixel decodes to more than the {MAX_DECODED_BYTES // 1_000_000} MB accepted")
    return size


def _check_side(rows: int, cols: int) -> None:
    if rows <= 0 or cols <= 0:
        raise HeaderError(f"image has no pixels ({rows} x {cols})")
    if rows > MAX_SIDE_PX or cols > MAX_SIDE_PX or rows * cols > MAX_PIXELS:
        raise HeaderError(
            f"image of {rows} x {cols} px is larger than the {MAX_PIXELS // 1_000_000} Mpx "
            f"(and {MAX_SIDE_PX} px a side) accepted")


MAX_NPY_HEADER_BYTES = 10_000
"""Largest ``.npy`` header read (numpy's own default limit)."""


def check_npy(data: bytes, *, kinds: str = "fiu") -> tuple[tuple[int, ...], np.dtype[np.generic]]:
    """The shape and dtype of a ``.npy`` file from its header, before any allocation: a
    version 1.0 or 2.0 header, a dtype of ``kinds`` (no objects), at most
    :data:`MAX_PIXELS` elements and :data:`MAX_DECODED_BYTES` bytes, all of them in the
    file.

    Raises:
        HeaderError: the one-line reason.
    """
    f = io.BytesIO(data)
    try:
        version = npy_format.read_magic(f)
        read = {(1, 0): npy_format.read_array_header_1_0,
                (2, 0): npy_format.read_array_header_2_0}.get(version)
        if read is None:
            raise ValueError(f"version {version[0]}.{version[1]} is not read (1.0 or 2.0)")
        shape, _, dtype = read(f, max_header_size=MAX_NPY_HEADER_BYTES)
    except (ValueError, EOFError, SyntaxError, TypeError) as exc:
        raise HeaderError(f"not a readable .npy array ({str(exc).splitlines()[0]})") from None
    if dtype.hasobject or dtype.kind not in kinds:
        raise HeaderError(f"not a readable .npy array (it holds {dtype}: numbers expected)")
    count = math.prod(int(n) for n in shape)
    if count > MAX_PIXELS:
        raise HeaderError(f"the .npy array of shape {tuple(shape)} has {count} elements: at "
                          f"most {MAX_PIXELS} accepted")
    need = count * dtype.itemsize
    if need > MAX_DECODED_BYTES:
        raise HeaderError(f"the .npy array of shape {tuple(shape)} is {need} bytes: at most "
                          f"{MAX_DECODED_BYTES} accepted")
    held = len(data) - f.tell()
    if held < need:
        raise HeaderError(f"the .npy array is truncated: its header claims {need} bytes of "
                          f"data, the file holds {held}")
    return tuple(shape), dtype


def _png(data: bytes) -> DecodedSize | None:
    if data[12:16] != b"IHDR":  # libpng requires IHDR first
        return None
    cols, rows, depth, color = struct.unpack(">IIBB", data[16:26])
    channels = {0: 1, 2: 3, 3: 4, 4: 4, 6: 4}.get(color, 4)  # palette, gray+alpha: BGRA
    return DecodedSize("PNG", rows, cols, channels * (2 if depth == 16 else 1))


def _bmp(data: bytes) -> DecodedSize | None:
    (header,) = struct.unpack("<I", data[14:18])
    if header == 12:  # BITMAPCOREHEADER: 16-bit sizes
        cols, rows = struct.unpack("<HH", data[18:22])
    else:
        cols, rows = struct.unpack("<ii", data[18:26])
    return DecodedSize("BMP", abs(rows), cols, 4)


def _gif(data: bytes) -> DecodedSize | None:
    """The logical screen and every image descriptor: the largest extent of any."""
    cols, rows, packed = struct.unpack("<HHB", data[6:11])
    i = 13 + (3 << ((packed & 7) + 1) if packed & 0x80 else 0)
    while i < len(data):
        block = data[i]
        if block == 0x3B:  # trailer
            break
        if block == 0x2C:  # image descriptor: left, top, width, height, packed
            left, top, w, h, flags = struct.unpack("<HHHHB", data[i + 1 : i + 10])
            rows, cols = max(rows, top + h), max(cols, left + w)
            i += 10 + (3 << ((flags & 7) + 1) if flags & 0x80 else 0) + 1  # LZW code size
        elif block == 0x21:  # extension: label, then sub-blocks
            i += 2
        else:
            return None
        while i < len(data) and data[i]:  # sub-blocks until the empty one
            i += data[i] + 1
        i += 1
    return DecodedSize("GIF", rows, cols, 4)


def _jpeg(data: bytes) -> DecodedSize | None:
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
            return DecodedSize("JPEG", rows, cols,
                               max(components, 1) * (2 if precision > 8 else 1))
        i += length
    return None


def _tiff(data: bytes) -> DecodedSize | None:
    """Width and length of the first image (IFD), which is the one OpenCV decodes, and
    its tile (TileWidth, TileLength) or strip (RowsPerStrip x width): libtiff and OpenCV
    allocate a whole one, so a 64 x 64 image can claim a 16384 x 16368 tile."""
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
        if values * width > 4:  # the values lie elsewhere
            (at,) = struct.unpack(order + "I", data[entry + 8 : entry + 12])
        # BitsPerSample has one value a sample: the largest counts; others the first.
        n = min(values, 16) if tag == 258 else 1
        code = order + ("H" if kind == 3 else "I") * n
        tags[tag] = max(struct.unpack(code, data[at : at + width * n]))
    if 256 not in tags or 257 not in tags:
        return None
    rows, cols = tags[257], tags[256]
    samples, bits = tags.get(277, 1), tags.get(258, 1)
    bytes_per_px = max(samples, 4) * max(1, -(-bits // 8))
    tiled = 322 in tags or 323 in tags
    if tiled:
        block = (tags.get(323, 0), tags.get(322, 0))
    else:  # strips: RowsPerStrip defaults to (and is often written as 2^32 - 1) all rows
        block = (min(tags.get(278, rows), rows), cols)
    return DecodedSize("TIFF", rows, cols, bytes_per_px, block, tiled)
