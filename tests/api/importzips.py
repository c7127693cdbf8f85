"""Zips of tests/data/real_turntable (every 5th frame of a real FabScanPi turn) for the
import tests, good and bad, written in memory."""

from __future__ import annotations

import io
import json
import stat
import struct
import zipfile
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

DATA = Path(__file__).resolve().parents[1] / "data" / "real_turntable"
FRAMES = DATA / "frames_every5"
CONFIG = DATA / "fabscan.config.json"
TOP = "real_turntable"

Edit = Callable[[str, bytes], bytes | None]
"""A change to a member: (name, bytes) -> new bytes, or None to leave it out."""


def turntable_zip(*, frames: int | None = None, edit: Edit | None = None,
                  extra: dict[str, bytes] | None = None) -> bytes:
    """The subset as a zip: ``real_turntable/frames_every5/*.jpg`` and
    ``real_turntable/fabscan.config.json`` (the first ``frames`` frames only, when given),
    each member passed through ``edit``, then ``extra`` members added."""
    members = [(f"{TOP}/frames_every5/{p.name}", p.read_bytes())
               for p in sorted(FRAMES.iterdir())[:frames]]
    members.append((f"{TOP}/fabscan.config.json", CONFIG.read_bytes()))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members:
            new = edit(name, data) if edit is not None else data
            if new is not None:
                zf.writestr(name, new)
        for name, data in (extra or {}).items():
            zf.writestr(name, data)
    return buf.getvalue()


def resized(name: str, data: bytes, size: tuple[int, int]) -> bytes:
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    ok, out = cv2.imencode(".jpg", cv2.resize(image, size))
    assert ok, name
    return bytes(out.tobytes())


def without_calibration(data: bytes) -> bytes:
    config = json.loads(data)
    del config["calibration"]
    return json.dumps(config).encode()


def symlink_zip() -> bytes:
    """The subset plus a member that is a symbolic link (Unix mode in its attributes)."""
    buf = io.BytesIO(turntable_zip(frames=3))
    with zipfile.ZipFile(buf, "a") as zf:
        info = zipfile.ZipInfo(f"{TOP}/frames_every5/link_999.jpg")
        info.create_system = 3
        info.external_attr = (stat.S_IFLNK | 0o777) << 16
        zf.writestr(info, "/etc/passwd")
    return buf.getvalue()


def declaring_bytes(total: int = 3 * 0xF000_0000) -> bytes:
    """A tiny zip whose central directory declares ``total`` bytes uncompressed (its
    members' sizes patched: each declares about 4 GB)."""
    buf = io.BytesIO()
    n = -(-total // 0xF000_0000)
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as zf:
        for i in range(n):
            zf.writestr(f"{TOP}/frames_every5/big_{i:03d}.jpg", b"\xff\xd8\xff" + b"\x00" * 7)
    data = bytearray(buf.getvalue())
    at = 0
    while (at := data.find(b"PK\x01\x02", at)) >= 0:  # each central directory header
        struct.pack_into("<I", data, at + 24, 0xF000_0000)  # uncompressed size
        at += 4
    return bytes(data)


def declaring_members(count: int = 1_000_000, directory: int | None = None) -> bytes:
    """Only the end records of a zip (zip64) that declares ``count`` members and a
    central directory of ``directory`` bytes (default 46 a member): no directory behind
    them."""
    size = 46 * count if directory is None else directory
    zip64_end = struct.pack("<4sQHHIIQQQQ", b"PK\x06\x06", 44, 45, 45, 0, 0, count, count,
                            size, 0)
    locator = struct.pack("<4sIQI", b"PK\x06\x07", 0, 0, 1)
    end = struct.pack("<4sHHHHIIH", b"PK\x05\x06", 0, 0, 0xFFFF, 0xFFFF, 0xFFFFFFFF,
                      0xFFFFFFFF, 0)
    return zip64_end + locator + end


def many_members(count: int) -> bytes:
    """A real zip of ``count`` empty members."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as zf:
        for i in range(count):
            zf.writestr(f"{TOP}/m{i}", b"")
    return buf.getvalue()


def bomb_zip() -> bytes:
    """The subset plus a 40 MB member of zeros, deflated about 1000:1."""
    return turntable_zip(frames=3, extra={f"{TOP}/notes.txt": b"\0" * 40_000_000})
