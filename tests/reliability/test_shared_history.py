"""Acceptance 1 of issue 27: two ``stripescan serve`` processes with their own data
folders on one real PostgreSQL database. A scan finished on the first shows in the
second's history within 5 s with its metrics; the second's download of its cloud.ply
names the first station; the second cannot delete it (409 with the reason)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import IO, Any

import httpx
from tests.api.conftest import SHORT, wait_for
from tests.reliability.conftest import ServerProcess, wait_ended


def test_two_stations_share_one_history(pg_url: str, tmp_path: Path,
                                        server_log: IO[bytes]) -> None:
    line = ServerProcess(tmp_path / "line-1", server_log, STRIPESCAN_DATABASE_URL=pg_url,
                         STRIPESCAN_STATION="line-1")
    desk = ServerProcess(tmp_path / "desk", server_log, STRIPESCAN_DATABASE_URL=pg_url,
                         STRIPESCAN_STATION="desk")
    try:
        line.start()
        desk.start()
        with httpx.Client(base_url=line.base_url, timeout=10) as a, \
                httpx.Client(base_url=desk.base_url, timeout=10) as b:
            sid = a.post("/api/scans", json=SHORT).json()["id"]
            done = wait_ended(a, sid)
            finished = time.monotonic()
            assert done["status"] == "finished" and done["station"] == "line-1"

            def listed() -> Any:
                rows = b.get("/api/scans").json()["data"]
                return next((r for r in rows if r["id"] == sid and r["metrics"]), None)

            seen = wait_for(listed, 5.0, "the first station's scan in the second's history")
            lag_s = time.monotonic() - finished
            assert seen["metrics"] == done["metrics"] and seen["metrics"]["R_eff"] > 0
            assert (seen["status"], seen["station"], seen["frames"]) == (
                "finished", "line-1", done["frames"])
            assert seen["files"] == [] and "cloud.ply" in done["files"]

            r = b.get(f"/api/scans/{sid}/files/cloud.ply")
            assert r.status_code == 404
            assert r.json()["detail"] == (
                f"scan {sid} was made on station 'line-1': its cloud.ply is kept there, not "
                "on this station ('desk'); download it from that station")
            assert a.get(f"/api/scans/{sid}/files/cloud.ply").status_code == 200

            r = b.delete(f"/api/scans/{sid}")
            assert r.status_code == 409
            assert r.json()["detail"].startswith(
                f"scan {sid} belongs to station 'line-1': only that station changes or "
                "deletes it")
            assert b.get(f"/api/scans/{sid}").json()["status"] == "finished"
            assert b.get("/api/health").json()["scan_running"] is False
            r = b.post(f"/api/scans/{sid}/abort")
            assert r.status_code == 409 and "belongs to station 'line-1'" in r.json()["detail"]
            r = b.delete(f"/api/scans/{sid}/files")
            assert r.status_code == 409 and "belongs to station 'line-1'" in r.json()["detail"]
            assert [r["id"] for r in b.get("/api/scans?station=line-1").json()["data"]] == [sid]
            assert b.get("/api/scans?station=desk").json() == {"data": [], "count": 0}
            assert a.delete(f"/api/scans/{sid}").status_code == 204
            assert b.get(f"/api/scans/{sid}").status_code == 404
    finally:
        line.kill()
        desk.kill()
    print(f"shared history: the desk saw the line's finished scan {lag_s:.3f} s after it ended")


def test_two_stations_finishing_at_once_twenty_times_lose_no_row(
        pg_url: str, tmp_path: Path, server_log: IO[bytes]) -> None:
    """Acceptance 4, end to end: both stations start a scan at the same moment, 20 times;
    every run ends finished, in the history with its metrics and its own frames."""
    stations = {name: ServerProcess(tmp_path / name, server_log, STRIPESCAN_DATABASE_URL=pg_url,
                                    STRIPESCAN_STATION=name) for name in ("line-1", "line-2")}
    made: dict[str, list[str]] = {name: [] for name in stations}
    try:
        for server in stations.values():
            server.start()
        clients = {name: httpx.Client(base_url=s.base_url, timeout=30)
                   for name, s in stations.items()}
        with clients["line-1"], clients["line-2"]:
            for _ in range(20):
                for name, http in clients.items():
                    made[name].append(http.post("/api/scans", json=SHORT).json()["id"])
                for name, http in clients.items():
                    assert wait_ended(http, made[name][-1])["status"] == "finished"
            for reader in clients.values():
                rows = reader.get("/api/scans?limit=500").json()
                assert rows["count"] == 40
                for row in rows["data"]:
                    assert row["status"] == "finished" and row["metrics"]["R_eff"] > 0, row
                    assert row["id"] in made[row["station"]]
                    csv = tmp_path / row["station"] / "runs" / row["id"] / "frames.csv"
                    assert row["frames"] == len(csv.read_text().splitlines()) - 1 > 0
    finally:
        for server in stations.values():
            server.kill()


def test_a_shared_file_system_serves_the_other_stations_files(
        pg_url: str, tmp_path: Path, server_log: IO[bytes]) -> None:
    """With every data folder under one shared root (``<root>/<station>``), the desk serves
    the line's cloud.ply as the line does; it still cannot delete the run."""
    root = tmp_path / "lab"
    line = ServerProcess(root / "line-1", server_log, STRIPESCAN_DATABASE_URL=pg_url,
                         STRIPESCAN_STATION="line-1")
    desk = ServerProcess(root / "desk", server_log, STRIPESCAN_DATABASE_URL=pg_url,
                         STRIPESCAN_STATION="desk", STRIPESCAN_SHARED_DATA_ROOT=str(root))
    try:
        line.start()
        desk.start()
        with httpx.Client(base_url=line.base_url, timeout=10) as a, \
                httpx.Client(base_url=desk.base_url, timeout=10) as b:
            sid = a.post("/api/scans", json=SHORT).json()["id"]
            done = wait_ended(a, sid)
            seen = b.get(f"/api/scans/{sid}").json()
            assert seen["files"] == done["files"] and "cloud.ply" in seen["files"]
            there = b.get(f"/api/scans/{sid}/files/cloud.ply")
            assert there.status_code == 200
            assert there.content == a.get(f"/api/scans/{sid}/files/cloud.ply").content
            assert there.content == (root / "line-1" / "runs" / sid / "cloud.ply").read_bytes()
            assert b.delete(f"/api/scans/{sid}").status_code == 409
    finally:
        line.kill()
        desk.kill()
