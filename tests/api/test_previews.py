"""The picture of a run's last frame (issue 15): kept in the run's folder when the run
ends, served as GET /api/scans/{id}/preview.png with its meta at .../preview."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient
from tests.api.conftest import LONG, SHORT, start, wait_for, wait_status

from stripescan.settings import Settings


def test_a_finished_run_keeps_its_last_frame(client: TestClient, settings: Settings) -> None:
    scan = start(client, {**SHORT, "keep_frames": True})
    done = wait_status(client, scan["id"])
    assert done["status"] == "finished"
    last = client.get(f"/api/scans/{scan['id']}/trace").json()["frames"][-1]["index"]
    meta = client.get(f"/api/scans/{scan['id']}/preview")
    assert meta.status_code == 200, meta.text
    m = meta.json()
    r = client.get(f"/api/scans/{scan['id']}/preview.png")
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    image = cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_UNCHANGED)
    # The raw frame the run kept, shrunk by two by pixel areas: the same picture.
    raw = cv2.imread(str(settings.data_dir / "runs" / scan["id"] / "frames" / f"{last:06d}.png"),
                     cv2.IMREAD_UNCHANGED)
    assert raw is not None and raw.ndim == 2
    h, w = raw.shape
    expected = raw.reshape(h // 2, 2, w // 2, 2).mean(axis=(1, 3))
    assert (m["index"], m["width"], m["height"]) == (last, w // 2, h // 2)
    assert image.shape == (h // 2, w // 2)
    assert np.abs(image.astype(float) - expected).max() <= 1.0
    assert len(r.content) < 200_000
    assert 0 < len(m["centers"]) <= 640


def test_no_picture_is_a_404_that_says_why(client: TestClient) -> None:
    assert client.get("/api/scans/0123456789abcdef0123456789abcdef/preview.png").json() == {
        "detail": "scan '0123456789abcdef0123456789abcdef' not found"}
    running = start(client, LONG)
    queued = start(client, SHORT)
    r = client.get(f"/api/scans/{queued['id']}/preview.png")
    assert r.status_code == 404
    assert r.json() == {"detail": f"scan {queued['id']} is queued: the picture of its last "
                                  "frame is kept when it ends"}
    assert client.post(f"/api/scans/{queued['id']}/abort").status_code == 202
    wait_status(client, queued["id"])
    r = client.get(f"/api/scans/{queued['id']}/preview")
    assert r.status_code == 404
    assert r.json()["detail"].startswith(f"scan {queued['id']} has no picture of its last frame")
    wait_for(lambda: client.get(f"/api/scans/{running['id']}").json()["frames"] >= 2,
             what="two frames")
    assert client.post(f"/api/scans/{running['id']}/abort").status_code == 202
    assert wait_status(client, running["id"])["status"] == "aborted"
    assert client.get(f"/api/scans/{running['id']}/preview.png").status_code == 200


def test_the_kept_meta_carries_the_last_frames_live_profile(client: TestClient) -> None:
    """Issue 24: the live profile after a reload. The kept profile is the last frame's
    points of cloud.ply (the same columns, x and z to the 0.1 um the message rounds to)."""
    import io

    from plyfile import PlyData

    scan = start(client, SHORT)
    assert wait_status(client, scan["id"])["status"] == "finished"
    frames = client.get(f"/api/scans/{scan['id']}/trace").json()["frames"]
    last = frames[-1]
    profile = client.get(f"/api/scans/{scan['id']}/preview").json()["profile"]
    assert profile is not None and profile["index"] == last["index"]
    v = PlyData.read(io.BytesIO(client.get(f"/api/scans/{scan['id']}/files/cloud.ply").content))["vertex"]
    mine = np.asarray(v["frame"]) == last["index"]
    assert last["used"] and mine.sum() > 0
    cloud = {int(c): (float(x), float(z))
             for c, x, z in zip(v["column"][mine], v["x"][mine], v["z"][mine], strict=True)}
    assert 0 < len(profile["columns"]) <= min(320, len(cloud))
    assert all(profile["valid"]) and profile["image_columns"] == 1280
    for c, x, z in zip(profile["columns"], profile["x_mm"], profile["z_mm"], strict=True):
        assert cloud[c] == pytest.approx((x, z), abs=6e-5)
