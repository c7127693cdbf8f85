from __future__ import annotations

import csv
import io
import json
from typing import Any

from fastapi.testclient import TestClient
from plyfile import PlyData
from tests.api.conftest import LONG, start, wait_for, wait_status


def test_finished_scan_files_parse(client: TestClient, finished_scan: dict[str, Any]) -> None:
    sid = finished_scan["id"]
    r = client.get(f"/api/scans/{sid}/files/cloud.ply")
    assert r.status_code == 200
    assert r.headers["content-type"] == "application/octet-stream"
    assert f'filename="{sid[:8]}-cloud.ply"' in r.headers["content-disposition"]
    cloud = PlyData.read(io.BytesIO(r.content))
    assert cloud["vertex"].count == finished_scan["metrics"]["points"] == finished_scan["points"]

    mesh = PlyData.read(io.BytesIO(client.get(f"/api/scans/{sid}/files/mesh.ply").content))
    assert mesh["face"].count == finished_scan["metrics"]["mesh_faces"] > 0

    r = client.get(f"/api/scans/{sid}/files/report.json")
    assert r.headers["content-type"] == "application/json"
    report = r.json()
    assert report["metrics"]["points"] == finished_scan["points"]
    assert report["status"] == "finished"

    r = client.get(f"/api/scans/{sid}/files/frames.csv")
    assert r.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert len(rows) == finished_scan["frames"]
    assert sum(int(row["points"]) for row in rows) == finished_scan["points"]


def test_running_scan_serves_partial_files(client: TestClient) -> None:
    scan = start(client, LONG)
    sid = scan["id"]
    wait_for(lambda: "cloud.ply" in client.get(f"/api/scans/{sid}").json()["files"], 60,
             "a partial cloud.ply")
    assert client.get(f"/api/scans/{sid}/files/report.json").status_code == 404
    r = client.get(f"/api/scans/{sid}/files/cloud.ply")
    assert r.status_code == 200
    partial = PlyData.read(io.BytesIO(r.content))
    assert partial["vertex"].count > 0
    r = client.get(f"/api/scans/{sid}/files/frames.csv")
    assert r.status_code == 200
    assert r.text.endswith("\n")
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert rows and [int(x["index"]) for x in rows] == list(range(len(rows)))
    # A frame's row is on disk before the frame is announced: the live count catches up.
    still = wait_for(lambda: (s := client.get(f"/api/scans/{sid}").json())["frames"]
                     >= len(rows) and s, 10, "the live frame count")
    assert still["status"] == "running"
    client.post(f"/api/scans/{sid}/abort")
    done = wait_status(client, sid)
    assert done["status"] == "aborted"
    report = json.loads(client.get(f"/api/scans/{sid}/files/report.json").content)
    assert report["status"] == "aborted"
    cloud = PlyData.read(io.BytesIO(client.get(f"/api/scans/{sid}/files/cloud.ply").content))
    assert cloud["vertex"].count == done["points"] >= partial["vertex"].count


def test_missing_file_of_a_queued_scan_is_404(client: TestClient) -> None:
    blocker = start(client, LONG)
    queued = start(client, LONG)
    r = client.get(f"/api/scans/{queued['id']}/files/cloud.ply")
    assert r.status_code == 404
    assert r.json() == {"detail": f"scan {queued['id']} has no file 'cloud.ply' (yet)"}
    client.post(f"/api/scans/{queued['id']}/abort")
    client.post(f"/api/scans/{blocker['id']}/abort")
    wait_status(client, blocker["id"])
