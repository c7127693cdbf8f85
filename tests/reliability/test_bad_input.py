"""Bad input the tests in tests/api do not already send: uploads of absurd sizes or
broken framing, a malformed part manifest, ids that are not ids in the compare query.
Each gets one 4xx naming what is wrong; nothing reaches a 500 or the file system."""

from __future__ import annotations

import shutil
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from tests.api.conftest import make_settings

from stripescan.api import create_app
from stripescan.parts import SAMPLE_PARTS_DIR, manifest


def _png_header(rows: int, cols: int) -> bytes:
    ihdr = struct.pack(">IIBBBBB", cols, rows, 8, 0, 0, 0, 0)
    chunk = b"IHDR" + ihdr
    return (b"\x89PNG\r\n\x1a\n" + struct.pack(">I", len(ihdr)) + chunk
            + struct.pack(">I", zlib.crc32(chunk)))


def _bmp_header(rows: int, cols: int) -> bytes:
    return b"BM" + bytes(16) + struct.pack("<ii", cols, rows) + bytes(28)


def _jpeg_header(rows: int, cols: int) -> bytes:
    sof = b"\xff\xc0" + struct.pack(">HBHHB", 11, 8, rows, cols, 1) + b"\x01\x11\x00"
    return b"\xff\xd8" + sof + bytes(16)


def _tiff_header(rows: int, cols: int) -> bytes:
    tags = [(256, 4, cols), (257, 4, rows), (258, 3, 8), (259, 3, 1), (262, 3, 1),
            (273, 4, 140), (277, 3, 1), (278, 4, rows), (279, 4, rows * cols % 2**32)]
    ifd = struct.pack("<H", len(tags)) + b"".join(
        struct.pack("<HHII", t, 4, 1, v) if kind == 4 else struct.pack("<HHIHH", t, 3, 1, v, 0)
        for t, kind, v in tags) + bytes(4)
    return b"II*\x00" + struct.pack("<I", 8) + ifd + bytes(64)


LARGE = "px is larger than the 64 Mpx (and 20000 px a side) accepted"


@pytest.mark.parametrize(
    ("data", "detail"),
    [
        (_png_header(100_000, 100_000), f"file: image of 100000 x 100000 {LARGE}"),
        (_png_header(30_000, 10), f"file: image of 30000 x 10 {LARGE}"),
        (_bmp_header(-90_000, 90_000), f"file: image of 90000 x 90000 {LARGE}"),
        (_jpeg_header(65_000, 65_000), f"file: image of 65000 x 65000 {LARGE}"),
        (_tiff_header(30_000, 30_000), f"file: image of 30000 x 30000 {LARGE}"),
        (_png_header(0, 0), "file: image has no pixels (0 x 0)"),
        (b"\x89PNG\r\n\x1a\n" + bytes(200), "file: corrupt or truncated PNG file"),
        (b"", "file: empty file"),
    ],
    ids=["png-10Gpx", "png-30000-rows", "bmp-8Gpx", "jpeg-4Gpx", "tiff-900Mpx", "png-0x0",
         "png-no-chunks", "empty"],
)
def test_absurd_or_broken_images_are_422(client: TestClient, data: bytes, detail: str) -> None:
    r = client.post("/api/asw", files={"file": ("s.png", data, "image/png")})
    assert r.status_code == 422, r.text
    assert r.json()["detail"].startswith(detail), r.json()


@pytest.mark.parametrize(
    ("content_type", "body"),
    [
        ("multipart/form-data; boundary=x", b"--y\r\nnot the boundary\r\n--y--\r\n"),
        ("multipart/form-data", b"--x\r\n\r\n"),  # no boundary at all
        ("multipart/form-data; boundary=x",
         b'--x\r\nContent-Disposition: form-data; name="file"; filename="a.png"\r\n\r\nab'),
        ("application/json", b'{"file": "iVBORw0KGgo="}'),
        ("application/octet-stream", b"\x89PNG\r\n\x1a\n"),
    ],
    ids=["wrong-boundary", "no-boundary", "unterminated", "json", "raw-bytes"],
)
def test_uploads_with_broken_framing_are_4xx(client: TestClient, content_type: str,
                                             body: bytes) -> None:
    r = client.post("/api/asw", content=body, headers={"content-type": content_type})
    assert 400 <= r.status_code < 500, (r.status_code, r.text)
    assert isinstance(r.json()["detail"], str)


@pytest.mark.parametrize("ids", ["../../etc/passwd", "0" * 32 + ",..%2F", "a" * 396, "'; --"])
def test_compare_ids_that_are_not_ids_are_404(client: TestClient, ids: str) -> None:
    r = client.get("/api/compare", params={"ids": ids})
    assert r.status_code in (404, 422), r.text


@pytest.fixture
def broken_parts(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A parts folder with a good plate and one whose manifest gives size_mm as text."""
    parts = tmp_path / "parts"
    parts.mkdir()
    shutil.copy(SAMPLE_PARTS_DIR / "plate_matt_ceramic.toml", parts)
    good = (parts / "plate_matt_ceramic.toml").read_text()
    broken = good.replace('name = "plate_matt_ceramic"', 'name = "broken_plate"')
    (parts / "broken_plate.toml").write_text(
        broken.replace("size_mm = [100.0, 70.0]", 'size_mm = "big"'))
    # The workstation is given the folder (Settings.parts_dir); the default is patched
    # too, for code that looks parts up without a folder.
    monkeypatch.setattr(manifest, "SAMPLE_PARTS_DIR", parts)
    return parts


def test_a_malformed_part_manifest_is_one_message_naming_the_field(
    broken_parts: Path, tmp_path: Path
) -> None:
    settings = make_settings(tmp_path / "data", parts_dir=broken_parts)
    with TestClient(create_app(settings)) as client:
        r = client.post("/api/scans", json={"part": "broken_plate"})
        assert r.status_code == 422
        detail = r.json()["detail"]
        assert detail.startswith("part: broken_plate.toml: "), detail
        assert "size_mm: " in detail and "\n" not in detail
        assert client.get("/api/scans").json()["count"] == 0
        r = client.post("/api/compare", json={"part": "broken_plate"})
        assert (r.status_code, r.json()["detail"]) == (422, detail)
        assert [p["name"] for p in client.get("/api/parts").json()["data"]] == [
            "plate_matt_ceramic"]  # the broken one is left out, not a 500
        r = client.get("/api/parts/broken_plate")
        assert r.status_code == 404
        assert r.json()["detail"] == f"part 'broken_plate' cannot be loaded: {detail[6:]}"


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(make_settings(tmp_path / "data"))) as c:
        yield c
