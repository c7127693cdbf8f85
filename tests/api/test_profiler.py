"""The profiler tools over the API: the live profile of the preview messages, a
column's cross-section and a run's height map, each against an independent source
(the run's cloud.ply, its kept PNG frames, the part's analytic surface)."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient
from plyfile import PlyData
from tests.api.conftest import LONG, SHORT, start, wait_status
from tests.api.test_ws import read_all

from stripescan.stripe import column_background, gaussian_fit


def _cloud(client: TestClient, scan_id: str) -> PlyData:
    r = client.get(f"/api/scans/{scan_id}/files/cloud.ply")
    assert r.status_code == 200
    return PlyData.read(io.BytesIO(r.content))


def _watch(client: TestClient, body: dict[str, Any]) -> tuple[dict[str, Any], list[Any]]:
    """Every websocket message of a run, subscribed before it starts (a blocker holds
    the rig until the socket is open)."""
    blocker = start(client, LONG)
    wait_status(client, blocker["id"], {"running"})
    scan = start(client, body)
    with client.websocket_connect(f"/ws/scans/{scan['id']}") as ws:
        assert ws.receive_json()["type"] == "state"
        client.post(f"/api/scans/{blocker['id']}/abort")
        messages = read_all(ws)
    return wait_status(client, scan["id"]), messages


def test_the_live_profile_is_the_frames_points_of_the_cloud_in_mm(client: TestClient) -> None:
    # Adaptive from a far too short exposure: the first frames are out of the band.
    scan, messages = _watch(client, {**SHORT, "exposure_ms": 0.05, "stop_mm": 16.0})
    assert scan["status"] == "finished"
    cloud = _cloud(client, scan["id"])
    assert cloud.comments[0] == "units mm"
    v = cloud["vertex"]
    xyz = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
    frame_of = np.asarray(v["frame"])
    records = {r["index"]: r for r in client.get(f"/api/scans/{scan['id']}/trace").json()["frames"]}
    profiles = [json.loads(m)["profile"] for m in messages
                if isinstance(m, str) and json.loads(m)["type"] == "preview"]
    assert profiles and all(p is not None for p in profiles)
    seen_valid = False
    for p in profiles:
        n = len(p["x_mm"])
        assert len(p["z_mm"]) == len(p["valid"]) == len(p["columns"]) == n <= 320
        assert p["image_columns"] == 1280
        mine = xyz[frame_of == p["index"]]
        # Points in the cloud where the frame's centres were used: in the band, or the
        # last take of a profile kept out of it (``valid`` says the band only).
        if records[p["index"]]["used"]:
            assert n and all(p["valid"])
            seen_valid = True
            # every profile point is one of the frame's cloud points (x, z to 0.1 um
            # rounding plus float32), spread over the whole line
            d = (np.abs(mine[None, :, 0] - np.array(p["x_mm"])[:, None])
                 + np.abs(mine[None, :, 2] - np.array(p["z_mm"])[:, None]))
            assert d.min(axis=1).max() < 2e-4
            assert p["y_mm"] == pytest.approx(float(mine[:, 1].mean()), abs=1e-3)
            assert min(p["x_mm"]) - mine[:, 0].min() < 0.5
            assert mine[:, 0].max() - max(p["x_mm"]) < 0.5
            assert n == min(320, len(mine))
        else:  # a retaken frame, no cloud points: what the centres would give, all invalid
            assert mine.shape[0] == 0 and not any(p["valid"])
    assert seen_valid


def _index(run_dir: Path) -> list[dict[str, str]]:
    with (run_dir / "frames" / "index.csv").open() as f:
        return list(csv.DictReader(f))


def test_the_cross_section_is_the_columns_gray_of_the_latest_frame(
    client: TestClient, data_dir: Path,
) -> None:
    scan = wait_status(client, start(client, {**SHORT, "keep_frames": True})["id"])
    assert scan["status"] == "finished"
    run_dir = data_dir / "runs" / scan["id"]
    last = _index(run_dir)[-1]
    image = cv2.imread(str(run_dir / "frames" / last["file"]), cv2.IMREAD_UNCHANGED)
    r = client.get(f"/api/scans/{scan['id']}/cross-section", params={"column": 640})
    assert r.status_code == 200, r.text
    cs = r.json()
    assert cs["source"] == "last" and cs["index"] == int(last["index"])
    assert (cs["rows"], cs["columns"]) == image.shape
    assert cs["intensities"] == image[:, 640].tolist()
    assert cs["saturation_dn"] == 255
    assert cs["saturated_rows"] == int(np.count_nonzero(image[:, 640] == 255))
    assert cs["frame_asw_px"] == pytest.approx(float(last["asw_px"]))
    fit = cs["fit"]
    assert fit is not None
    peak = int(np.argmax(image[:, 640]))
    assert abs(fit["centre_row"] - peak) < 2 and fit["window_rows"][0] <= peak <= fit["window_rows"][1]
    # consistency with stripe.gaussfit on the same 31 rows
    lo, hi = fit["window_rows"]
    gf = gaussian_fit(image[lo:hi + 1, 640][None, :],
                      background=column_background(image, np.array([640])))
    assert fit["gf_width_px"] == pytest.approx(float(gf.width_px[0]), rel=1e-6)
    assert 0 < fit["bpnn_width_px"] < 31

    bad = client.get(f"/api/scans/{scan['id']}/cross-section", params={"column": 1280})
    assert bad.status_code == 422
    assert bad.json()["detail"] == "column: must lie in the image: 0..1279, got 1280"
    assert client.get(f"/api/scans/{'0' * 32}/cross-section?column=1").status_code == 404

    # Another run ends: the first one's frame now comes from its kept PNGs.
    other = wait_status(client, start(client, SHORT)["id"])
    again = client.get(f"/api/scans/{scan['id']}/cross-section", params={"column": 640}).json()
    assert again["source"] == "recorded" and again["intensities"] == cs["intensities"]
    assert again["fit"] == cs["fit"]
    assert client.get(f"/api/scans/{other['id']}/cross-section?column=3").json()["source"] == "last"
    third = wait_status(client, start(client, SHORT)["id"])
    gone = client.get(f"/api/scans/{other['id']}/cross-section", params={"column": 3})
    assert gone.status_code == 409 and "kept no raw frames" in gone.json()["detail"]
    assert third["status"] == "finished"


def test_a_queued_run_has_no_cross_section_and_a_running_one_has(client: TestClient) -> None:
    running = start(client, LONG)
    wait_status(client, running["id"], {"running"})
    queued = start(client, SHORT)
    r = client.get(f"/api/scans/{queued['id']}/cross-section", params={"column": 5})
    assert r.status_code == 409 and r.json()["detail"] == f"scan {queued['id']} is queued: it has no frame yet"

    def live() -> dict[str, Any] | None:
        got = client.get(f"/api/scans/{running['id']}/cross-section", params={"column": 640})
        return got.json() if got.status_code == 200 else None

    from tests.api.conftest import wait_for
    cs = wait_for(live, 30, "a live cross-section")
    assert cs["source"] == "live" and len(cs["intensities"]) == cs["rows"] == 960
    client.post(f"/api/scans/{running['id']}/abort")
    client.post(f"/api/scans/{queued['id']}/abort")
    wait_status(client, running["id"])


def _sphere(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """sample_parts/sphere.toml: a 30 mm sphere centred at (0, 35, -12) on a 3 mm plate."""
    r2 = 30.0**2 - x**2 - (y - 35.0) ** 2
    cap = -12.0 + np.sqrt(np.clip(r2, 0.0, None))
    return np.where(r2 > 0, np.maximum(cap, 3.0), 3.0)


def test_the_height_map_of_a_sphere_run_is_the_spheres_surface(client: TestClient) -> None:
    scan = wait_status(client, start(client, {"part": "sphere", "start_mm": 28.0,
                                              "stop_mm": 42.0, "step_mm": 0.5})["id"])
    assert scan["status"] == "finished"
    r = client.get(f"/api/scans/{scan['id']}/heightmap")
    assert r.status_code == 200, r.text
    hm = r.json()
    assert hm["cell_mm"] == pytest.approx(0.5) and hm["truth"] is True
    z = np.array([[np.nan if v is None else v for v in row] for row in hm["z_mm"]])
    assert z.shape == (hm["ny"], hm["nx"])
    xc = hm["x0_mm"] + (np.arange(hm["nx"]) + 0.5) * hm["cell_mm"]
    yc = hm["y0_mm"] + (np.arange(hm["ny"]) + 0.5) * hm["cell_mm"]
    truth = _sphere(xc[None, :], yc[:, None])
    on = np.isfinite(z)
    assert on.mean() > 0.5
    rmse = float(np.sqrt(np.mean((z[on] - truth[on]) ** 2)))
    assert rmse < 0.1, rmse
    nominal = np.array([[np.nan if v is None else v for v in row] for row in hm["nominal_z_mm"]])
    np.testing.assert_allclose(nominal[on], truth[on], atol=1e-3)
    # the deviation's RMS is the run's vertical truth RMSE (scan/metrics.py), another path
    assert hm["deviation_rmse_mm"] == pytest.approx(scan["metrics"]["truth_vertical_rmse_mm"],
                                                    rel=1e-3)
    assert hm["points"] == scan["points"]
    coarse = client.get(f"/api/scans/{scan['id']}/heightmap", params={"cell_mm": 2}).json()
    assert coarse["cell_mm"] == 2 and coarse["nx"] < hm["nx"]
    assert client.get(f"/api/scans/{scan['id']}/heightmap?cell_mm=0").status_code == 422
