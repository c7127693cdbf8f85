from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient
from tests.api.conftest import make_settings

from stripescan.api import create_app

ROWS, COLS = 240, 320
SIGMA_PX = 1.6


def stripe_png(*, vertical: bool = False, color: bool = False) -> bytes:
    """A synthetic Gaussian stripe across the columns, centre row 100 + col / 20."""
    r = np.arange(ROWS, dtype=np.float64)[:, None]
    c = np.arange(COLS, dtype=np.float64)[None, :]
    center = 100.0 + c / 20.0
    image = np.clip(5 + 220 * np.exp(-0.5 * ((r - center) / SIGMA_PX) ** 2), 0, 255)
    gray = image.astype(np.uint8)
    if vertical:
        gray = np.ascontiguousarray(gray.T)
    if color:
        gray = np.dstack([np.zeros_like(gray), np.zeros_like(gray), gray])  # BGR: red stripe
    ok, buf = cv2.imencode(".png", gray)
    assert ok
    return buf.tobytes()


def post(client: TestClient, data: bytes, name: str = "s.png", **params: object):  # type: ignore[no-untyped-def]
    return client.post("/api/asw", files={"file": (name, data, "image/png")}, params=params)


@pytest.mark.parametrize("method", ["bpnn", "gf"])
def test_asw_of_a_synthetic_stripe(client: TestClient, method: str) -> None:
    r = post(client, stripe_png(), method=method)
    assert r.status_code == 200, r.text
    body = r.json()
    assert (body["height"], body["width"]) == (ROWS, COLS)
    assert body["method"] == method and body["interval"] == 1
    assert body["effective_columns"] == len(body["widths_px"]) == len(body["columns"]) > 250
    assert body["asw_px"] == pytest.approx(np.mean(body["widths_px"]), abs=1e-3)
    assert 6 * SIGMA_PX * 0.7 < body["asw_px"] < 6 * SIGMA_PX * 1.3
    cols = np.array(body["centers"]["columns"])
    rows = np.array(body["centers"]["rows"])
    assert cols.size > 250
    assert np.abs(rows - (100.0 + cols / 20.0)).max() < 0.2
    assert body["reason"] is None


def test_asw_options_vertical_color_and_interval(client: TestClient) -> None:
    plain = post(client, stripe_png()).json()
    vertical = post(client, stripe_png(vertical=True), vertical="true").json()
    assert vertical["asw_px"] == pytest.approx(plain["asw_px"], abs=1e-6)
    red = post(client, stripe_png(color=True), channel="red").json()
    assert red["asw_px"] == pytest.approx(plain["asw_px"], abs=1e-6)
    green = post(client, stripe_png(color=True), channel="green").json()
    assert green["asw_px"] is None and green["reason"].startswith("no effective column")
    sparse = post(client, stripe_png(), interval=10).json()
    assert sparse["interval"] == 10
    assert all(c % 10 == 0 for c in sparse["columns"])
    assert post(client, stripe_png(), interval=0).status_code == 422
    assert post(client, stripe_png(), method="magic").status_code == 422
    assert post(client, stripe_png(), channel="uv").status_code == 422


def test_not_an_image_is_422(client: TestClient) -> None:
    r = post(client, b"this is not a picture", name="x.txt")
    assert r.status_code == 422
    assert r.json() == {"detail": "file: not an image (no PNG, BMP, JPEG or TIFF signature)"}


def test_truncated_png_is_422(client: TestClient) -> None:
    data = stripe_png()
    r = post(client, data[: len(data) // 2])
    assert r.status_code == 422
    assert r.json() == {"detail": "file: corrupt or truncated PNG file"}


def test_missing_file_field_is_422(client: TestClient) -> None:
    r = client.post("/api/asw", data={"other": "1"})
    assert r.status_code == 422
    assert r.json()["detail"] == "file: Field required"


def test_too_large_is_413(tmp_path: Path) -> None:
    settings = make_settings(tmp_path / "data", max_upload_bytes=64 * 1024)
    with TestClient(create_app(settings)) as client:
        r = post(client, b"\x89PNG\r\n\x1a\n" + bytes(100 * 1024))
        assert r.status_code == 413
        assert r.json() == {"detail": "request body larger than the 65536 bytes accepted"}
        assert post(client, stripe_png()).status_code == 200


def test_streamed_body_over_the_limit_is_413(tmp_path: Path) -> None:
    settings = make_settings(tmp_path / "data", max_upload_bytes=64 * 1024)

    def chunks():  # type: ignore[no-untyped-def]
        yield b'--x\r\nContent-Disposition: form-data; name="file"; filename="a.png"\r\n\r\n'
        for _ in range(20):
            yield bytes(8 * 1024)

    with TestClient(create_app(settings)) as client:
        r = client.post("/api/asw", content=chunks(),
                        headers={"content-type": "multipart/form-data; boundary=x"})
        assert "content-length" not in r.request.headers
        assert r.status_code == 413
        assert r.json() == {"detail": "request body larger than the 65536 bytes accepted"}
