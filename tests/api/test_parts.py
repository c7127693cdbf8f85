from __future__ import annotations

import cv2
import numpy as np
from fastapi.testclient import TestClient

from stripescan.parts import list_parts, load_part


def test_parts_lists_every_sample_part(client: TestClient) -> None:
    body = client.get("/api/parts").json()
    names = [p["name"] for p in body["data"]]
    assert names == list_parts()
    assert body["count"] == len(names)
    first = body["data"][0]
    assert set(first) == {
        "name", "description", "kind", "size_mm", "height_mm", "material", "scan_range_mm",
        "step_mm", "thumbnail_url", "user", "mesh", "turntable",
    }


def test_one_part_matches_its_manifest(client: TestClient) -> None:
    r = client.get("/api/parts/plate_matt_ceramic")
    assert r.status_code == 200
    part = load_part("plate_matt_ceramic")
    body = r.json()
    assert body["name"] == "plate_matt_ceramic"
    assert body["size_mm"] == list(part.size_mm)
    assert body["scan_range_mm"] == list(part.scan_range_mm)
    assert body["step_mm"] == part.step_mm
    assert body["material"] == part.material.name
    assert body["thumbnail_url"] == "/api/parts/plate_matt_ceramic/thumbnail.png"


def test_thumbnail_is_a_png_of_the_footprint(client: TestClient) -> None:
    r = client.get("/api/parts/sphere/thumbnail.png")
    assert r.status_code == 200
    assert r.headers["content-type"] == "image/png"
    image = cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None
    sx, sy = load_part("sphere").size_mm
    assert max(image.shape[:2]) == 192
    assert abs(image.shape[1] / image.shape[0] - sx / sy) < 0.05
    assert client.get("/api/parts/sphere/thumbnail.png").content == r.content  # cached, stable


def test_unknown_part_is_404(client: TestClient) -> None:
    for path in ("/api/parts/nope", "/api/parts/nope/thumbnail.png", "/api/parts/..%2Fetc",
                 "/api/parts/Plate"):
        r = client.get(path)
        assert r.status_code == 404, path
    assert client.get("/api/parts/nope").json() == {"detail": "unknown part 'nope'"}
