"""POST /api/scans/{id}/reprocess: a run that kept its frames replayed as a new run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from fastapi.testclient import TestClient
from tests.api.conftest import SHORT, start, wait_status

from stripescan.geometry.ply import read_ply_points


def test_reprocess_queues_a_new_run_naming_its_source(client: TestClient,
                                                      data_dir: Path) -> None:
    source = wait_status(client, start(client, {**SHORT, "keep_frames": True})["id"])
    assert source["status"] == "finished" and source["config"]["keep_frames"] is True
    r = client.post(f"/api/scans/{source['id']}/reprocess", json={"centres": "steger"})
    assert r.status_code == 202, r.text
    new = r.json()
    assert new["id"] != source["id"]
    assert new["config"]["reprocess"]["source_id"] == source["id"]
    assert new["config"]["centres"] == "steger" and new["config"]["asw_method"] == "bpnn"
    assert new["config"]["keep_frames"] is False
    assert new["label"] == f"reprocess {source['id'][:8]} · bpnn · steger"
    done = wait_status(client, new["id"])
    assert done["status"] == "finished", done
    assert done["frames"] == source["frames"]
    rep = done["metrics"]["reprocess"]
    assert rep["settings"] == {"asw_method": "bpnn", "centres": "steger"}
    assert rep["differences"]["points_source"] == source["points"]
    assert 0 < rep["differences"]["mean_abs_dz_mm"] < 0.05
    listed = [s["id"] for s in client.get("/api/scans").json()["data"]]
    assert listed[:2] == [new["id"], source["id"]]
    # same settings through the API: the cloud again, point for point
    same = client.post(f"/api/scans/{source['id']}/reprocess", json={}).json()
    assert wait_status(client, same["id"])["status"] == "finished"
    a, _ = read_ply_points(data_dir / "runs" / source["id"] / "cloud.ply")
    b, _ = read_ply_points(data_dir / "runs" / same["id"] / "cloud.ply")
    assert np.array_equal(a, b)


def test_reprocess_is_refused_without_kept_frames(client: TestClient,
                                                  finished_scan: dict[str, object]) -> None:
    sid = finished_scan["id"]
    r = client.post(f"/api/scans/{sid}/reprocess", json={"asw_method": "gf"})
    assert r.status_code == 409
    assert r.json() == {"detail": f"scan {sid} kept no frames: only scans started with "
                                  "keep_frames can be reprocessed"}
    r = client.post(f"/api/scans/{sid}/reprocess", json={"asw_method": "nope"})
    assert r.status_code == 422
    r = client.post(f"/api/scans/{sid}/reprocess", json={"extra": 1})
    assert r.status_code == 422
    assert client.post(f"/api/scans/{'0' * 32}/reprocess", json={}).status_code == 404
