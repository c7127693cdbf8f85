"""``POST /api/setpoint``: the favourite stripe width of the sensor, measured on a part."""

from __future__ import annotations

from fastapi.testclient import TestClient

from stripescan.parts import load_part
from stripescan.scan.setpoint import find_paper_set_point, find_set_point
from stripescan.sim import SimulatedRig


def test_the_default_set_point_is_the_papers_criterion(client: TestClient) -> None:
    """Without a method: the median GF width of the brightest unsaturated profiles
    (paper sec. 6.2), as :func:`find_paper_set_point` measures it on the same rig."""
    r = client.post("/api/setpoint", json={"part": "pink_concave", "stages_mm": [35.0]})
    assert r.status_code == 200, r.text
    body = r.json()
    study = find_paper_set_point(SimulatedRig(load_part("pink_concave"), seed=0), [35.0])
    assert body["method"] == "paper" and body["frames"] == 2 and body["rows"] == []
    assert body["favourite_px"] == study.favourite_px
    assert tuple(body["band_px"]) == study.band_px
    assert body["peak_threshold_dn"] == study.peak_threshold_dn
    assert [row["exposure_ms"] for row in body["sweep"]] == [r.exposure_ms for r in study.sweep]
    assert [row["brightest"] for row in body["sweep"]] == [r.brightest for r in study.sweep]
    lo, hi = body["band_px"]
    r = client.post("/api/scans", json={"part": "pink_concave", "start_mm": 30.0, "stop_mm": 31.0,
                                        "target_px": body["favourite_px"], "band_px": [lo, hi]})
    assert r.status_code == 202, r.text


def test_set_point_is_what_the_sweep_measures(client: TestClient) -> None:
    r = client.post("/api/setpoint", json={"part": "pink_concave", "stages_mm": [35.0],
                                           "frames": 2, "method": "smoothness"})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["method"] == "smoothness" and body["sweep"] == []
    study = find_set_point(SimulatedRig(load_part("pink_concave"), seed=0), [35.0], frames=2)
    assert body["favourite_px"] == study.favourite_px
    assert tuple(body["band_px"]) == study.band_px
    assert body["stages_mm"] == [35.0] and body["frames"] == 2
    assert [row["target_px"] for row in body["rows"]] == [row.target_px for row in study.rows]
    # the answer is a valid scan request: the band and set point pass ScanCreate's rules
    lo, hi = body["band_px"]
    r = client.post("/api/scans", json={"part": "pink_concave", "start_mm": 30.0, "stop_mm": 31.0,
                                        "target_px": body["favourite_px"], "band_px": [lo, hi]})
    assert r.status_code == 202, r.text


def test_set_point_refuses_bad_input(client: TestClient) -> None:
    r = client.post("/api/setpoint", json={"part": "nope"})
    assert r.status_code == 404 and r.json()["detail"].startswith("unknown part 'nope'")
    r = client.post("/api/setpoint", json={"part": "pink_concave", "stages_mm": [10.0, 500.0]})
    assert r.status_code == 422
    assert r.json()["detail"] == "stages_mm.1: 500 mm is not on the part (pink_concave: 0..70 mm)"
    r = client.post("/api/setpoint", json={"part": "pink_concave", "frames": 1})
    assert r.status_code == 422 and "frames" in r.json()["detail"]
    r = client.post("/api/setpoint", json={"part": "pink_concave", "stages_mm": []})
    assert r.status_code == 422 and "stages_mm" in r.json()["detail"]
    r = client.post("/api/setpoint", json={"part": "pink_concave", "method": "fastest"})
    assert r.status_code == 422 and r.json()["detail"].startswith("method: ")


def test_one_set_point_sweep_at_a_time(client: TestClient) -> None:
    """A second request while a sweep runs is told to come back (503), not queued
    behind it in the server's threads."""
    manager = client.app.state.manager  # type: ignore[attr-defined]
    assert manager._sweeping.acquire(blocking=False)  # a sweep in progress
    try:
        r = client.post("/api/setpoint", json={"part": "pink_concave"})
        assert r.status_code == 503
        assert r.json()["detail"].startswith("a set-point measurement is running")
    finally:
        manager._sweeping.release()
    r = client.post("/api/setpoint", json={"part": "pink_concave", "stages_mm": [35.0],
                                           "frames": 2, "method": "smoothness"})
    assert r.status_code == 200
