"""The parts' pictures (issue 15, point 9): each part's own height field and material,
hill-shaded; six flat plates were six identical teal squares."""

from __future__ import annotations

import itertools

import cv2
import numpy as np
from fastapi.testclient import TestClient

from stripescan.parts import load_part

PLATES = ["plate_aluminum", "plate_black_plastic", "plate_brown_resin", "plate_matt_ceramic",
          "plate_pink_resin", "plate_stainless"]


def _image(client: TestClient, name: str) -> np.ndarray:
    r = client.get(f"/api/parts/{name}/thumbnail.png")
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    image = cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None
    return image.astype(np.float64)


def test_the_six_plates_look_different(client: TestClient) -> None:
    images = {name: _image(client, name) for name in PLATES}
    for a, b in itertools.combinations(PLATES, 2):
        assert images[a].shape == images[b].shape
        # mean absolute difference per channel, 0..255: clearly apart, not noise
        assert np.abs(images[a] - images[b]).mean() > 8.0, (a, b)
    # the looks follow the materials' albedo: ceramic (0.80) lighter than black plastic
    assert images["plate_matt_ceramic"].mean() > 4 * images["plate_black_plastic"].mean()


def test_a_curved_part_is_lit_from_the_upper_left(client: TestClient) -> None:
    image = _image(client, "sphere").mean(axis=2)
    part = load_part("sphere")
    rows, cols = image.shape
    sx, sy = part.size_mm
    # the sphere's centre in pixels, found from its height field (the picture's grid)
    x = np.linspace(-sx / 2, sx / 2, cols)
    y = np.linspace(0.0, sy, rows)
    z = part.height(x[None, :], y[:, None])
    r0, c0 = np.unravel_index(np.nanargmax(z), z.shape)
    d = 12  # px from the top of the sphere, on its flank
    lit, away = image[r0 - d, c0 - d], image[r0 + d, c0 + d]
    assert lit > away + 40, (lit, away)


def test_an_unknown_part_has_no_thumbnail(client: TestClient) -> None:
    r = client.get("/api/parts/no_such_part/thumbnail.png")
    assert r.status_code == 404
