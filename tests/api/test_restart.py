"""Runs a stopped server left behind: interrupted on the next start, files kept."""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient
from plyfile import PlyData
from tests.api.conftest import LONG, SHORT, free_port, make_settings, start, wait_for, wait_status

from stripescan.api import create_app
from stripescan.recording.records import FrameRecord
from stripescan.store import RunState, Store, StoreInUse

REPO = Path(__file__).resolve().parents[2]


def test_runs_left_running_or_queued_are_interrupted_at_start(data_dir: Path) -> None:
    store = Store(data_dir)
    config = {"part": "plate_matt_ceramic"}
    running = store.create(part="plate_matt_ceramic", mode="adaptive", controller="linear",
                           exposure_ms=2.0, label=None, config=config)
    store.transition(running.id, RunState.RUNNING)
    queued = store.create(part="plate_matt_ceramic", mode="fixed", controller="linear",
                          exposure_ms=2.0, label=None, config=config)
    (store.run_dir(running.id) / "frames.csv").write_text(
        "index,time_s,stage_mm,exposure_ms,asw_px,valid,effective_columns,points,"
        "next_exposure_ms,in_band\n"
        "0,0.0,5.0,2.0,9.5,1,1000,1000,2.0,1\n"
        "1,0.02,5.2,2.0,,0,0,0,2.6,0\n"
        "2,0.04,5.4,2.6,9.8,1,10"  # cut mid-line by the crash
    )
    store.close()
    with TestClient(create_app(make_settings(data_dir))) as client:
        a = client.get(f"/api/scans/{running.id}").json()
        assert a["status"] == "interrupted"
        assert a["error"] == "the server stopped before the run ended"
        assert (a["frames"], a["points"]) == (2, 1000)
        assert a["files"] == ["frames.csv"]
        assert client.get(f"/api/scans/{running.id}/files/frames.csv").status_code == 200
        trace = client.get(f"/api/scans/{running.id}/trace").json()["frames"]
        assert [f["asw_px"] for f in trace] == [9.5, None]
        b = client.get(f"/api/scans/{queued.id}").json()
        assert b["status"] == "interrupted"
        assert client.get("/api/health").json()["queued"] == 0
        assert client.delete(f"/api/scans/{running.id}").status_code == 204


def test_shutdown_aborts_the_running_scan_and_drops_the_queue(data_dir: Path) -> None:
    with TestClient(create_app(make_settings(data_dir))) as client:
        running = start(client, LONG)
        wait_status(client, running["id"], {"running"})
        queued = start(client, SHORT)
    store = Store(data_dir)
    try:
        a = store.get(running["id"])
        b = store.get(queued["id"])
        assert a is not None and b is not None
        assert a.status is RunState.ABORTED
        assert a.error == "aborted: the server shut down during the run"
        assert a.ended_at is not None
        report = json.loads((store.run_dir(a.id) / "report.json").read_text())
        assert (report["status"], report["error"]) == ("aborted", a.error)
        assert b.status is RunState.INTERRUPTED
        assert b.error == "the server stopped before the run started"
    finally:
        store.close()


def test_one_server_per_data_directory(data_dir: Path) -> None:
    with TestClient(create_app(make_settings(data_dir))):
        with pytest.raises(StoreInUse, match="is in use by another stripescan server"):
            Store(data_dir)


def _serve(port: int, viser_port: int, data_dir: Path, log: Any) -> subprocess.Popen[bytes]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("STRIPESCAN_")}
    return subprocess.Popen(
        [sys.executable, "-m", "stripescan", "serve", "--port", str(port), "--viser-port",
         str(viser_port), "--data-dir", str(data_dir), "--fast", "--log-level", "warning"],
        cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT,
    )


def _wait_up(http: httpx.Client, proc: subprocess.Popen[bytes]) -> dict[str, Any]:
    def up() -> dict[str, Any] | None:
        assert proc.poll() is None, "the server exited"
        try:
            body: dict[str, Any] = http.get("/api/health").json()
            return body
        except httpx.TransportError:
            return None

    result: dict[str, Any] = wait_for(up, 60, "the server")
    return result


def _check_files_after_a_crash(run_dir: Path, recorded_frames: int) -> None:
    """Nothing a killed run recorded is lost or corrupt: every complete frames.csv row is
    well formed (only an unfinished last line may be cut), the database counted no frame
    the file lacks, cloud.ply parses and holds exactly the points of a prefix of the rows,
    report.json (if any) parses."""
    text = (run_dir / "frames.csv").read_text()
    lines = text.split("\n")
    complete = lines[:-1]  # the last piece is "" or a line cut by the kill
    rows = list(csv.reader(complete))
    assert tuple(rows[0]) == FrameRecord.CSV_FIELDS
    for i, row in enumerate(rows[1:]):
        assert len(row) == len(FrameRecord.CSV_FIELDS) and int(row[0]) == i, row
        assert float(row[2]) >= 0 and float(row[3]) > 0 and int(row[7]) >= 0
    assert recorded_frames <= len(rows) - 1
    cloud = PlyData.read(str(run_dir / "cloud.ply"))["vertex"]
    prefix = [0]
    for row in rows[1:]:
        prefix.append(prefix[-1] + int(row[7]))
    assert cloud.count in prefix
    if (run_dir / "report.json").exists():
        json.loads((run_dir / "report.json").read_text())


def _check_database(data_dir: Path) -> int:
    """The run database after a crash: WAL mode, intact; the running run's frame count."""
    db = sqlite3.connect(data_dir / "stripescan.db")
    try:
        assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert db.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
        (frames,) = db.execute("SELECT frames FROM runs WHERE status = 'running'").fetchone()
    finally:
        db.close()
    return int(frames)


def test_a_killed_server_leaves_an_interrupted_run_with_partial_files(tmp_path: Path) -> None:
    data_dir = tmp_path / "data"
    port, viser_port = free_port(), free_port()
    base = f"http://127.0.0.1:{port}"
    with open(tmp_path / "server.log", "wb") as log, httpx.Client(base_url=base,
                                                                   timeout=10) as http:
        proc = _serve(port, viser_port, data_dir, log)
        try:
            health = _wait_up(http, proc)
            assert health["viewer"] is True and health["viser_port"] == viser_port
            r = http.post("/api/scans", json=LONG)
            assert r.status_code == 202
            sid = r.json()["id"]
            wait_for(lambda: "cloud.ply" in http.get(f"/api/scans/{sid}").json()["files"], 60,
                     "a partial cloud.ply")
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(10)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(10)
        partial = PlyData.read(str(data_dir / "runs" / sid / "cloud.ply"))
        _check_files_after_a_crash(data_dir / "runs" / sid, _check_database(data_dir))
        assert partial["vertex"].count > 0

        proc = _serve(port, viser_port, data_dir, log)
        try:
            _wait_up(http, proc)
            scan = http.get(f"/api/scans/{sid}").json()
            assert scan["status"] == "interrupted"
            assert scan["error"] == "the server stopped before the run ended"
            assert "cloud.ply" in scan["files"] and "frames.csv" in scan["files"]
            assert scan["frames"] >= 1
            r = http.get(f"/api/scans/{sid}/files/cloud.ply")
            assert r.status_code == 200
            assert PlyData.read(io.BytesIO(r.content))["vertex"].count == partial["vertex"].count
            trace = http.get(f"/api/scans/{sid}/trace").json()["frames"]
            assert len(trace) == scan["frames"]
            proc.send_signal(signal.SIGINT)  # Ctrl-C: a clean stop, exit code 130
            assert proc.wait(30) == 130
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(10)
    log_text = (tmp_path / "server.log").read_text()
    assert "1 run(s) left by a previous server marked interrupted" in log_text
    assert log_text.rstrip().endswith("stripescan serve: interrupted")
    Store(data_dir).close()  # the clean stop released the data directory
