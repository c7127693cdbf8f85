"""Upload bombs on every upload path (issue 21, findings 3 and 4): a tiled TIFF whose
tile is 16384 x 16368 px, a GIF named ``h.png``, PNGs and a GIF of absurd size, a ``.npy``
whose header claims (200000, 200000), each refused from its header before any decode,
on the stripe-image path (``/api/asw``, the CLI), the calibration upload, the own-part
height map, a recording's frames (the replay rig, reprocess) and an imported
FabScanPi turn's frames (the import CLI, ``POST /api/imports``), in under 0.1 s of CPU and 300 MB peak in a child process; never a 500.

The files are made here byte by byte (struct, zlib), not by the code under test.
"""

from __future__ import annotations

import io
import json
import os
import struct
import subprocess
import sys
import time
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from tests.api.conftest import make_settings
from tests.api.importzips import FRAMES, turntable_zip
from tests.reliability.conftest import REPO, serving
from tests.reliability.test_image_bombs import gif

from stripescan.api import create_app
from stripescan.cli import main

REFUSE_S = 0.1
PEAK_RSS_MB = 300
API_REFUSE_S = 10.0
"""A guard against a hang only: through HTTP on a loaded 2-core machine a refusal took
up to 0.6 s of wall time (load 10). The speed of the check is held in CPU time, in a
child process, on every path (test_a_bomb_is_refused_on_every_path_at_once_and_without_memory)."""


def png(rows: int, cols: int) -> bytes:
    """A gray 8-bit PNG whose IHDR claims rows x cols, with one short IDAT."""
    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(
            ">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", cols, rows, 8, 0, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr)
            + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b""))


def tiled_tiff(rows: int = 64, cols: int = 64, tile: tuple[int, int] = (16384, 16368)) -> bytes:
    """A little-endian gray 8-bit TIFF of rows x cols px in one uncompressed tile of
    ``tile`` (width, length) px, holding a few bytes of data."""
    entries = [(256, 3, cols), (257, 3, rows), (258, 3, 8), (259, 3, 1), (262, 3, 1),
               (277, 3, 1), (322, 4, tile[0]), (323, 4, tile[1])]
    n = len(entries) + 2
    data_at = 8 + 2 + 12 * n + 4
    entries += [(324, 4, data_at), (325, 4, 16)]
    ifd = struct.pack("<H", n)
    for tag, kind, value in entries:
        packed = struct.pack("<HH", value, 0) if kind == 3 else struct.pack("<I", value)
        ifd += struct.pack("<HHI", tag, kind, 1) + packed
    return b"II*\x00" + struct.pack("<I", 8) + ifd + struct.pack("<I", 0) + bytes(16)


def jpeg(rows: int, cols: int) -> bytes:
    """A baseline JPEG whose SOF0 claims rows x cols px, one gray component, no scan."""
    sof = struct.pack(">BHHB", 8, rows, cols, 1) + bytes([1, 0x11, 0])
    return b"\xff\xd8\xff\xc0" + struct.pack(">H", len(sof) + 2) + sof + b"\xff\xd9"


def npy_header(shape: tuple[int, ...], descr: str = "<f8") -> bytes:
    """A version 1.0 ``.npy`` header claiming ``shape`` followed by 64 bytes of data."""
    header = repr({"descr": descr, "fortran_order": False, "shape": shape}).encode()
    header += b" " * (-(10 + len(header) + 1) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header + bytes(64)


BOMBS: dict[str, tuple[Callable[[], bytes], str]] = {
    "png-100000x100000": (lambda: png(100_000, 100_000), "h.png"),
    "png-20001x100": (lambda: png(20_001, 100), "h.png"),
    "gif-20000x20000": (lambda: gif(20_000, 20_000), "h.gif"),
    "gif-named-png": (lambda: gif(20_000, 20_000), "h.png"),
    "tiled-tiff": (tiled_tiff, "h.tif"),
    "jpeg-65500x65500": (lambda: jpeg(65_500, 65_500), "h.jpg"),
    "npy-200000x200000": (lambda: npy_header((200_000, 200_000)), "h.npy"),
}

_CHILD = """
import json, sys, time
from pathlib import Path
path, name, where = Path(sys.argv[1]), sys.argv[2], sys.argv[3]
data = path.read_bytes()
if where == "stripe":
    from stripescan.imageio import ImageReadError as Refused, read_stripe_image
    call = lambda: read_stripe_image(data)
elif where == "calibration":
    from stripescan.calibrate import CalibrationError as Refused, run_calibration
    call = lambda: run_calibration(path.parent / "manifest.json")
elif where == "import":
    from stripescan.recording.imports.fabscan import ImportFormatError as Refused, read_frame
    call = lambda: read_frame(path)
elif where == "replay":
    import stripescan.devices  # recording.replay imported first is a circular import
    from stripescan.recording.replay import ReplayError as Refused, read_frame_image
    call = lambda: read_frame_image(path)
else:
    from stripescan.parts.upload import UploadError as Refused, heightmap_heights
    call = lambda: heightmap_heights(data, file_name=name, height_mm=5.0)
start, cpu_start = time.perf_counter(), time.process_time()
try:
    call()
    error = None
except Refused as exc:
    error = str(exc)
elapsed_s, cpu_s = time.perf_counter() - start, time.process_time() - cpu_start
status = Path("/proc/self/status").read_text()
peak_mb = int(status.split("VmHWM:")[1].split()[0]) / 1024
print(json.dumps({"error": error, "elapsed_s": elapsed_s, "cpu_s": cpu_s, "peak_mb": peak_mb}))
"""


def refuse_in_child(path: Path, name: str, where: str) -> dict[str, Any]:
    """The path's entry point on the file in a fresh interpreter (OpenCV without the
    package's limits set in this process): its error, CPU time and peak RSS (the child's
    own VmHWM: its ru_maxrss would start from this large process's, carried over the
    fork and exec)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("OPENCV_IO_")}
    env["PYTHONPATH"] = str(REPO / "backend")
    done = subprocess.run([sys.executable, "-c", _CHILD, str(path), name, where], env=env,
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def manifest_naming(folder: Path, board: str) -> Path:
    path = folder / "manifest.json"
    path.write_text(json.dumps({"pattern": {"columns": 7, "rows": 5, "square_mm": 10.0},
                                "views": [{"board": board}]}))
    return path


@pytest.mark.parametrize("where", ["stripe", "calibration", "heightmap", "replay", "import"])
@pytest.mark.parametrize("bomb", list(BOMBS))
def test_a_bomb_is_refused_on_every_path_at_once_and_without_memory(
        bomb: str, where: str, tmp_path: Path) -> None:
    make, name = BOMBS[bomb]
    path = tmp_path / name
    path.write_bytes(make())
    assert path.stat().st_size < 400
    manifest_naming(tmp_path, name)
    got = refuse_in_child(path, name, where)
    assert got["error"], got  # refused, with a message
    assert got["cpu_s"] < REFUSE_S, got
    assert got["peak_mb"] < PEAK_RSS_MB, got


def test_the_messages_say_what_is_wrong() -> None:
    from stripescan.imageio import ImageReadError, read_stripe_image
    from stripescan.parts.upload import UploadError, heightmap_heights

    def stripe(data: bytes) -> str:
        with pytest.raises(ImageReadError) as info:
            read_stripe_image(data)
        return str(info.value)

    def height(data: bytes, name: str) -> str:
        with pytest.raises(UploadError) as info:
            heightmap_heights(data, file_name=name, height_mm=5.0)
        return str(info.value)

    assert stripe(tiled_tiff()) == (
        "image of 64 x 64 px in tiles of 16368 x 16384 px: a tile is larger than the "
        "64 Mpx (and 20000 px a side) accepted")
    assert stripe(png(20_001, 100)).startswith("image of 20001 x 100 px is larger than")
    assert height(gif(20, 20), "h.png") == "GIF images are not accepted: send PNG"
    assert height(tiled_tiff(), "h.png") == "TIFF images are not accepted: send PNG"
    assert height(png(100_000, 100_000), "h.png").startswith(
        "image of 100000 x 100000 px is larger than")
    assert height(npy_header((200_000, 200_000)), "h.npy") == (
        "the .npy array of shape (200000, 200000) has 40000000000 elements: at most "
        "64000000 accepted")
    assert height(npy_header((4, 4), "|O"), "h.npy").startswith("not a readable .npy array")
    assert height(npy_header((40, 40)), "h.npy") == (
        "the .npy array is truncated: its header claims 12800 bytes of data, the file holds 64")


def _asw(http: httpx.Client, name: str, data: bytes) -> httpx.Response:
    return http.post("/api/asw", files={"file": (name, data, "application/octet-stream")})


def _calibration(http: httpx.Client, name: str, data: bytes) -> httpx.Response:
    manifest = json.dumps({"pattern": {"columns": 7, "rows": 5, "square_mm": 10.0},
                           "views": [{"board": name}]})
    return http.post("/api/calibrations", files=[
        ("manifest", ("manifest.json", manifest.encode(), "application/json")),
        ("images", (name, data, "application/octet-stream"))])


def _part(http: httpx.Client, name: str, data: bytes) -> httpx.Response:
    if not name.endswith(".npy"):
        name = name.rsplit(".", 1)[0] + ".png"  # the height-map path, whatever the bytes
    return http.post("/api/parts", files={"file": (name, data, "application/octet-stream")},
                     data={"name": "bomb", "material": "matt_ceramic", "pitch_mm": "0.5",
                           "height_mm": "5"})


def _import(http: httpx.Client, name: str, data: bytes) -> httpx.Response:
    """A real FabScanPi turn zipped (tests/api/importzips.py) with its second frame's
    bytes replaced by the bomb: the frame keeps its ``.jpg`` name, as a renamed file would."""
    second = sorted(FRAMES.iterdir())[1].name
    archive = turntable_zip(frames=4, edit=lambda member, old: data
                            if member.endswith(second) else old)
    return http.post("/api/imports", files={"file": ("turn.zip", archive, "application/zip")})


ROUTES = {"asw": _asw, "calibration": _calibration, "part": _part, "import": _import}


@pytest.mark.parametrize("route", list(ROUTES))
def test_every_upload_route_refuses_every_bomb_with_a_4xx(route: str, tmp_path: Path) -> None:
    settings = make_settings(tmp_path / "data")
    with serving(create_app(settings)) as url, httpx.Client(base_url=url, timeout=60) as http:
        assert _asw(http, "a.txt", b"warm up").status_code == 422
        for bomb, (make, name) in BOMBS.items():
            start = time.perf_counter()
            r = ROUTES[route](http, name, make())
            elapsed_s = time.perf_counter() - start
            assert r.status_code in (413, 422), (bomb, r.status_code, r.text)
            assert r.json()["detail"], (bomb, r.text)
            assert elapsed_s < API_REFUSE_S, (bomb, elapsed_s)
        assert http.get("/api/parts").status_code == 200
        assert http.get("/api/scans").json()["count"] == 0  # no import left a run behind
    assert not (tmp_path / "data" / "parts").exists() or not list(
        (tmp_path / "data" / "parts").iterdir())


@pytest.mark.parametrize("bomb", ["gif-named-png", "tiled-tiff", "npy-200000x200000"])
def test_parts_add_refuses_a_bomb_with_one_line(bomb: str, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    make, name = BOMBS[bomb]
    path = tmp_path / (name if name.endswith(".npy") else "h.png")
    path.write_bytes(make())
    code = main(["parts", "add", str(path), "--name", "bomb", "--material", "matt_ceramic",
                 "--pitch-mm", "0.5", "--height-mm", "5", "--data-dir", str(tmp_path / "d")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1, err


def test_a_small_png_and_npy_height_map_still_load() -> None:
    from stripescan.parts.upload import heightmap_heights

    buf = io.BytesIO()
    np.save(buf, np.full((3, 4), 2.5))
    np.testing.assert_array_equal(heightmap_heights(buf.getvalue(), file_name="h.npy",
                                                    height_mm=None), np.full((3, 4), 2.5))
    import cv2

    ok, enc = cv2.imencode(".png", np.full((5, 6), 255, np.uint8))
    assert ok
    np.testing.assert_allclose(heightmap_heights(enc.tobytes(), file_name="h.png",
                                                 height_mm=4.0), np.full((5, 6), 4.0))


def test_a_gif_is_as_large_as_its_largest_frame() -> None:
    """A GIF's size is the largest of its screen and every image descriptor: a 10 x 10
    screen with a second frame of 40 x 30000 at (5, 7) is 47 x 30005."""
    from stripescan.imageheader import decoded_size

    frame = b"," + struct.pack("<HHHHB", 5, 7, 30_000, 40, 0) + b"\x02\x02\x44\x01\x00"
    data = gif(10, 10)[:-1] + frame + b";"
    size = decoded_size(data)
    assert (size.kind, size.rows, size.cols) == ("GIF", 47, 30_005)


def test_a_tiff_in_strips_is_judged_by_its_strip() -> None:
    """RowsPerStrip x width is what the decoder allocates: a strip cannot exceed the
    image, and a tiled TIFF's tile may (a 256 x 256 tile on a 64 x 64 image is fine)."""
    from stripescan.imageheader import check_image

    assert check_image(tiled_tiff(64, 64, (256, 256))).block == (256, 256)
    import cv2

    ok, enc = cv2.imencode(".tif", np.zeros((30, 40), np.uint8))
    assert ok
    size = check_image(enc.tobytes())
    assert (size.rows, size.cols, size.tiled) == (30, 40, False)
    assert size.block is not None and size.block[1] == 40 and size.block[0] <= 30
