"""Disk use per run and in all, retention, and "delete files, keep metrics" (issue 15).

Disk use is checked against GNU du (``du -s -B1``: the blocks the filesystem reports
allocated), an independent count of the same folders.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

from fastapi.testclient import TestClient
from tests.api.conftest import LONG, SHORT, make_settings, start, wait_for, wait_status

from stripescan.api import create_app


def du(path: Path) -> int:
    out = subprocess.run(["du", "-s", "-B1", str(path)], capture_output=True, text=True,
                         check=True)
    return int(out.stdout.split()[0])


def finished(client: TestClient, **extra: Any) -> dict[str, Any]:
    scan = start(client, {**SHORT, **extra})
    done = wait_status(client, scan["id"])
    assert done["status"] == "finished", done
    return done


def listed(client: TestClient) -> list[str]:
    return [s["id"] for s in client.get("/api/scans").json()["data"]]


def test_disk_use_per_run_and_in_all_is_what_du_reports(client: TestClient,
                                                        data_dir: Path) -> None:
    a = finished(client, keep_frames=True)
    b = finished(client)
    scans = {s["id"]: s for s in client.get("/api/scans").json()["data"]}
    for run in (a, b):
        assert scans[run["id"]]["disk_bytes"] == du(data_dir / "runs" / run["id"])
    # The kept frames weigh: the run that kept them takes more.
    assert scans[a["id"]]["disk_bytes"] > scans[b["id"]]["disk_bytes"] + 9 * 4096
    usage = client.get("/api/storage").json()
    run_dirs = [data_dir / "runs" / r for r in (a["id"], b["id"])]
    assert usage["runs"] == 2
    assert usage["runs_bytes"] == sum(du(p) for p in run_dirs)
    assert usage["data_bytes"] == du(data_dir)
    assert 0 < usage["free_bytes"] <= usage["filesystem_bytes"]
    assert usage["retention"] == {"keep_runs": None, "keep_gb": None}


def test_delete_files_keeps_the_row_and_its_metrics(client: TestClient, data_dir: Path) -> None:
    run = finished(client, keep_frames=True)
    folder = data_dir / "runs" / run["id"]
    assert (folder / "frames").is_dir() and (folder / "mesh.ply").is_file()
    r = client.delete(f"/api/scans/{run['id']}/files")
    assert r.status_code == 200, r.text
    after = r.json()
    assert after["metrics"] == run["metrics"] and after["metrics"]["R_eff"] is not None
    assert after["frames"] == run["frames"] and after["points"] == run["points"]
    assert after["files_deleted_at"] is not None
    assert after["files"] == ["report.json", "frames.csv"]
    assert not (folder / "frames").exists() and not (folder / "cloud.ply").exists()
    assert after["disk_bytes"] == du(folder) < run["disk_bytes"]
    for path in ("files/cloud.ply", "files/mesh.ply", "export/mesh.stl", "export/cloud.csv"):
        gone = client.get(f"/api/scans/{run['id']}/{path}")
        assert gone.status_code == 410, (path, gone.text)
        assert "was deleted on" in gone.json()["detail"]
        assert "its metrics are kept" in gone.json()["detail"]
    assert client.get(f"/api/scans/{run['id']}/files/report.json").status_code == 200
    assert client.get(f"/api/scans/{run['id']}").json()["metrics"] == run["metrics"]
    # It stays listed; deleting again is harmless.
    assert run["id"] in listed(client)
    assert client.delete(f"/api/scans/{run['id']}/files").status_code == 200


def test_the_note_of_deleted_files_has_the_bytes_they_held(client: TestClient,
                                                            data_dir: Path) -> None:
    """files_deleted.json's bytes_freed is du's count of the clouds, meshes and frames
    before the deletion (measured on them in the trash, after the locks); deleting
    again adds nothing and keeps the first time."""
    run = finished(client, keep_frames=True)
    folder = data_dir / "runs" / run["id"]
    heavy = sum(du(folder / name) for name in ("cloud.ply", "mesh.ply", "frames"))
    assert heavy > 9 * 4096
    assert client.delete(f"/api/scans/{run['id']}/files").status_code == 200
    note = json.loads((folder / "files_deleted.json").read_text())
    assert note["bytes_freed"] == heavy
    assert note["removed"] == ["cloud.ply", "mesh.ply", "frames/"]
    assert list((data_dir / ".trash").iterdir()) == []
    assert client.delete(f"/api/scans/{run['id']}/files").status_code == 200
    assert json.loads((folder / "files_deleted.json").read_text()) == note


def test_delete_files_refuses_an_active_or_unknown_run(client: TestClient) -> None:
    running = start(client, LONG)
    wait_status(client, running["id"], {"running"})
    r = client.delete(f"/api/scans/{running['id']}/files")
    assert r.status_code == 409
    assert r.json()["detail"] == (f"scan {running['id']} is running: its files can be deleted "
                                  "once it has ended")
    missing = "0" * 32
    r = client.delete(f"/api/scans/{missing}/files")
    assert r.status_code == 404 and r.json()["detail"] == f"scan {missing!r} not found"
    client.post(f"/api/scans/{running['id']}/abort")
    wait_status(client, running["id"])


def test_retention_keeps_the_newest_and_never_an_active_run(client: TestClient) -> None:
    old = [finished(client)["id"] for _ in range(3)]
    running = start(client, LONG)
    wait_status(client, running["id"], {"running"})
    queued = start(client, SHORT)
    r = client.put("/api/storage/retention", json={"keep_runs": 1, "keep_gb": None})
    assert r.status_code == 200, r.text
    assert sorted(r.json()["deleted"]) == sorted(old[:2])
    assert r.json()["retention"] == {"keep_runs": 1, "keep_gb": None}
    assert listed(client) == [queued["id"], running["id"], old[2]]
    # After each run ends: the aborted run is the newest ended, then the queued one is.
    client.post(f"/api/scans/{running['id']}/abort")
    wait_status(client, queued["id"])
    wait_for(lambda: listed(client) == [queued["id"]], 30, "only the newest run kept")


def test_retention_by_size_keeps_the_newest_ended_run(client: TestClient) -> None:
    ids = [finished(client)["id"] for _ in range(3)]
    one_run = client.get(f"/api/scans/{ids[0]}").json()["disk_bytes"]
    # Room for about two runs: the oldest goes.
    r = client.put("/api/storage/retention", json={"keep_gb": 2.5 * one_run / 1e9})
    assert r.status_code == 200, r.text
    assert r.json()["deleted"] == [ids[0]]
    # Room for none: all but the newest ended run go.
    r = client.put("/api/storage/retention", json={"keep_gb": 1e-9})
    assert r.json()["deleted"] == [ids[1]]
    assert listed(client) == [ids[2]]


def test_retention_from_the_settings_applies_after_each_run_and_survives_restart(
        data_dir: Path) -> None:
    with TestClient(create_app(make_settings(data_dir, keep_runs=2))) as client:
        ids = [finished(client)["id"] for _ in range(3)]
        wait_for(lambda: listed(client) == ids[:0:-1], 30, "the newest two runs kept")
        assert client.get("/api/storage").json()["retention"]["keep_runs"] == 2
        assert client.put("/api/storage/retention", json={"keep_runs": 5}).status_code == 200
        bad = client.put("/api/storage/retention", json={"keep_runs": 0})
        assert bad.status_code == 422 and "keep_runs" in bad.json()["detail"]
    # What the API set wins over the settings after a restart.
    with TestClient(create_app(make_settings(data_dir, keep_runs=2))) as client:
        assert client.get("/api/storage").json()["retention"] == {"keep_runs": 5, "keep_gb": None}
