"""Image bombs: small files that claim huge images are refused from their header, before
any decoder runs, in every format; formats without a size check are refused by their
signature; one image is analysed at a time.

Each bomb is decoded (or refused) in a child process of its own, which reports the time
of the call and its own peak RSS, so a decoder that allocates the claimed image shows.
The bombs are made here: a GIF's logical screen, a JPEG 2000 whose ``ihdr`` box and SIZ
marker are patched, a JPEG with a stray byte before its SOF (which the decoder skips),
a TIFF whose width and length tags are patched.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import httpx
import numpy as np
import pytest
from tests.api.conftest import make_settings
from tests.reliability.conftest import REPO, serving

from stripescan.api import create_app
from stripescan.cli import main
from stripescan.service import analysis

REFUSE_S = 0.1
"""A refusal from the header takes well under this much CPU time (a decode of the bombs
takes seconds)."""
API_REFUSE_S = 0.5
"""The same through HTTP and multipart parsing, on a shared 2-core machine."""
PEAK_RSS_MB = 300
"""The child's peak RSS (Python, numpy and OpenCV take about 60 MB); the bombs reach GB."""
ACCEPTED = "send PNG, BMP, JPEG or TIFF"
LARGE = "px is larger than the 64 Mpx (and 20000 px a side) accepted"


def gif(rows: int, cols: int) -> bytes:
    """A GIF whose screen and only image are rows x cols, with one pixel of LZW data."""
    screen = b"GIF89a" + struct.pack("<HHBBB", cols, rows, 0x80, 0, 0) + b"\0\0\0\xff\xff\xff"
    image = b"," + struct.pack("<HHHHB", 0, 0, cols, rows, 0)
    return screen + image + b"\x02\x02\x44\x01\x00;"  # codes clear, 0, end; trailer


def jpeg2000(rows: int, cols: int) -> bytes:
    """A 64 x 64 JPEG 2000 from OpenCV whose header and one tile claim rows x cols."""
    data = bytearray(_encode(".jp2", np.zeros((64, 64), np.uint8)))
    ihdr = data.find(b"ihdr")
    data[ihdr + 4 : ihdr + 12] = struct.pack(">II", rows, cols)
    siz = data.find(b"\xff\x51")  # marker, Lsiz, Rsiz, Xsiz, Ysiz, XOsiz, YOsiz, XTsiz, YTsiz
    data[siz + 6 : siz + 14] = struct.pack(">II", cols, rows)
    data[siz + 22 : siz + 30] = struct.pack(">II", cols, rows)
    return bytes(data)


def webp(rows: int, cols: int) -> bytes:
    bits = (cols - 1) | ((rows - 1) << 14)
    vp8l = b"\x2f" + struct.pack("<I", bits) + bytes(16)
    chunk = b"VP8L" + struct.pack("<I", len(vp8l)) + vp8l
    return b"RIFF" + struct.pack("<I", 4 + len(chunk)) + b"WEBP" + chunk


def hdr(rows: int, cols: int) -> bytes:
    return b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n" + f"-Y {rows} +X {cols}\n".encode() + bytes(64)


def jpeg_stray_byte(rows: int, cols: int) -> bytes:
    """A 16 x 16 JPEG whose SOF claims rows x cols, a stray 0x00 before the SOF marker
    (libjpeg skips it with a warning)."""
    data = _encode(".jpg", np.zeros((16, 16), np.uint8))
    sof = data.find(b"\xff\xc0")
    patched = data[: sof + 5] + struct.pack(">HH", rows, cols) + data[sof + 9 :]
    return patched[:sof] + b"\x00" + patched[sof:]


def tiff(rows: int, cols: int) -> bytes:
    """A 64 x 64 TIFF from OpenCV whose width, length and rows per strip are patched."""
    data = bytearray(_encode(".tif", np.zeros((64, 64), np.uint8)))
    (ifd,) = struct.unpack("<I", data[4:8])
    (count,) = struct.unpack("<H", data[ifd : ifd + 2])
    for entry in range(ifd + 2, ifd + 2 + 12 * count, 12):
        tag, kind = struct.unpack("<HH", data[entry : entry + 4])
        value = {256: cols, 257: rows, 278: rows}.get(tag)
        if value is not None:
            data[entry + 8 : entry + 12] = struct.pack("<HH" if kind == 3 else "<I", value,
                                                        *([0] if kind == 3 else []))
    return bytes(data)


def _encode(ext: str, image: np.ndarray[Any, Any]) -> bytes:
    ok, buf = cv2.imencode(ext, image)
    assert ok
    return buf.tobytes()


BOMBS: dict[str, tuple[Callable[[int, int], bytes], int, int, str]] = {
    "gif-20000x20000": (gif, 20_000, 20_000, f"GIF images are not accepted: {ACCEPTED}"),
    "jpeg2000-12000x12000": (jpeg2000, 12_000, 12_000,
                             f"JPEG 2000 images are not accepted: {ACCEPTED}"),
    "webp-16000x16000": (webp, 16_000, 16_000, f"WebP images are not accepted: {ACCEPTED}"),
    "hdr-9000x9000": (hdr, 9_000, 9_000, f"Radiance HDR images are not accepted: {ACCEPTED}"),
    "jpeg-stray-byte-20000x20000": (jpeg_stray_byte, 20_000, 20_000,
                                    f"image of 20000 x 20000 {LARGE}"),
    "tiff-20000x20000": (tiff, 20_000, 20_000, f"image of 20000 x 20000 {LARGE}"),
}

_CHILD = """
import json, sys, time
from pathlib import Path
from stripescan.imageio import ImageReadError, read_stripe_image
data = Path(sys.argv[1]).read_bytes()
start, cpu_start = time.perf_counter(), time.process_time()
try:
    shape, error = list(read_stripe_image(data).shape), None
except ImageReadError as exc:
    shape, error = None, str(exc)
elapsed_s, cpu_s = time.perf_counter() - start, time.process_time() - cpu_start
status = Path("/proc/self/status").read_text()
peak_mb = int(status.split("VmHWM:")[1].split()[0]) / 1024
print(json.dumps({"error": error, "shape": shape, "elapsed_s": elapsed_s, "cpu_s": cpu_s,
                  "peak_mb": peak_mb}))
"""


def read_in_child(path: Path) -> dict[str, Any]:
    """read_stripe_image(path) in a fresh interpreter: its error, wall and CPU time, and
    peak RSS. The peak is the child's VmHWM: its ``ru_maxrss`` would start from this
    (large) test process's, which Linux carries over the fork and exec, and
    RUSAGE_CHILDREN is the largest of every child the session started."""
    # Not OpenCV's limits that importing stripescan set in this process: the child sets
    # its own, as `stripescan serve` does (and code without them shows without them).
    env = {k: v for k, v in os.environ.items() if not k.startswith("OPENCV_IO_")}
    env["PYTHONPATH"] = str(REPO / "backend")
    done = subprocess.run([sys.executable, "-c", _CHILD, str(path)], env=env, cwd=REPO,
                          capture_output=True, text=True, timeout=300, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


@pytest.mark.parametrize("name", list(BOMBS))
def test_a_bomb_is_refused_from_its_header_at_once_and_without_memory(
    name: str, tmp_path: Path
) -> None:
    make, rows, cols, message = BOMBS[name]
    path = tmp_path / name
    path.write_bytes(make(rows, cols))
    assert path.stat().st_size < 2_000
    got = read_in_child(path)
    assert (got["error"], got["shape"]) == (message, None), got
    assert got["cpu_s"] < REFUSE_S, got  # CPU: on a loaded machine wall time includes waits
    assert got["peak_mb"] < PEAK_RSS_MB, got


def test_just_over_the_limit_is_refused_and_within_it_decoded(tmp_path: Path) -> None:
    path = tmp_path / "big.jpg"
    path.write_bytes(jpeg_stray_byte(8_001, 8_000))
    assert read_in_child(path)["error"] == f"image of 8001 x 8000 {LARGE}"
    path.write_bytes(jpeg_stray_byte(30, 40))
    got = read_in_child(path)
    assert (got["error"], got["shape"]) == (None, [30, 40])


def test_opencv_refuses_more_than_the_limit_itself() -> None:
    """The second wall: OpenCV's own pixel limit, set when stripescan is imported (before
    cv2 is, which reads it once)."""
    code = """
import os
import stripescan
import cv2, numpy as np
print(os.environ["OPENCV_IO_MAX_IMAGE_PIXELS"])
ok, buf = cv2.imencode(".png", np.zeros((8001, 8000), np.uint8))
try:
    print(cv2.imdecode(buf, cv2.IMREAD_UNCHANGED).shape)
except cv2.error as exc:
    print("refused" if "CV_IO_MAX_IMAGE_PIXELS" in str(exc) else exc)
"""
    env = {k: v for k, v in os.environ.items() if k != "OPENCV_IO_MAX_IMAGE_PIXELS"}
    env["PYTHONPATH"] = str(REPO / "backend")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=120)
    assert done.stdout.split() == ["64000000", "refused"], (done.stdout, done.stderr)


@pytest.mark.parametrize("name", ["gif-20000x20000", "jpeg2000-12000x12000"])
def test_the_api_refuses_a_bomb_at_once(name: str, tmp_path: Path) -> None:
    make, rows, cols, message = BOMBS[name]
    settings = make_settings(tmp_path / "data")
    with serving(create_app(settings)) as url, httpx.Client(base_url=url, timeout=60) as http:
        assert http.post("/api/asw", files={"file": ("a.txt", b"warm up")}).status_code == 422
        start = time.perf_counter()
        r = http.post("/api/asw", files={"file": ("s.png", make(rows, cols), "image/png")})
        elapsed_s = time.perf_counter() - start
    assert r.status_code == 422, r.text
    assert r.json() == {"detail": f"file: {message}"}
    assert elapsed_s < API_REFUSE_S


def test_one_image_is_analysed_at_a_time(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """While one upload is measured, another is 503 with Retry-After; then it goes."""
    measuring, release = threading.Event(), threading.Event()
    measure_asw = analysis.measure_asw

    def slow(*args: Any, **kwargs: Any) -> Any:
        measuring.set()
        assert release.wait(30)
        return measure_asw(*args, **kwargs)

    monkeypatch.setattr(analysis, "measure_asw", slow)
    image = {"file": ("s.png", _encode(".png", np.zeros((40, 60), np.uint8)), "image/png")}
    settings = make_settings(tmp_path / "data")
    with serving(create_app(settings)) as url, httpx.Client(base_url=url, timeout=60) as http:
        first: list[httpx.Response] = []
        worker = threading.Thread(target=lambda: first.append(http.post("/api/asw", files=image)))
        worker.start()
        assert measuring.wait(30)
        busy = http.post("/api/asw", files=image, timeout=10)
        release.set()
        worker.join(30)
        after = http.post("/api/asw", files=image)
    assert busy.status_code == 503, busy.text
    assert busy.json() == {"detail": "an image is being measured: try again in a moment"}
    assert busy.headers["retry-after"] == "1"
    assert first[0].status_code == 200 and after.status_code == 200


def test_the_cli_refuses_a_bomb_with_one_line(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bomb.gif"
    path.write_bytes(gif(20_000, 20_000))
    start = time.perf_counter()
    assert main(["asw", "--method", "gf", str(path)]) == 2
    assert time.perf_counter() - start < 1.0
    assert capsys.readouterr().err == (
        f"stripescan asw: error: {path}: GIF images are not accepted: {ACCEPTED}\n")
