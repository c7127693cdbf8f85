from __future__ import annotations

import re
from typing import Any

import pytest
from fastapi.testclient import TestClient
from tests.api.conftest import LONG, SHORT, start, wait_for, wait_status

from stripescan.settings import Settings

SCAN_FIELDS = {
    "id", "part", "mode", "controller", "exposure_ms", "label", "status", "progress", "frames",
    "points", "created_at", "started_at", "ended_at", "error", "metrics", "files",
    "comparison_id", "config", "disk_bytes", "files_deleted_at", "phase",
    "abort_requested_at", "surface_progress", "station",
}


def test_create_answers_202_with_the_run(client: TestClient) -> None:
    r = client.post("/api/scans", json={**SHORT, "mode": "fixed", "exposure_ms": 1.5,
                                        "label": "first"})
    assert r.status_code == 202
    scan = r.json()
    assert set(scan) == SCAN_FIELDS
    assert re.fullmatch(r"[0-9a-f]{32}", scan["id"])
    assert scan["status"] in ("queued", "running")
    assert (scan["part"], scan["mode"], scan["exposure_ms"], scan["label"]) == (
        "plate_matt_ceramic", "fixed", 1.5, "first")
    assert scan["controller"] == "linear"
    assert scan["error"] is None
    assert scan["config"]["start_mm"] == 10.0 and scan["config"]["band_px"] == [8.0, 12.0]
    done = wait_status(client, scan["id"])
    assert done["status"] == "finished"
    assert done["progress"] == 1.0
    assert done["frames"] == 9
    assert done["points"] == done["metrics"]["points"] > 0
    assert done["started_at"] is not None and done["ended_at"] is not None
    for key in ("R_eff", "R_in", "in_band_fraction", "truth_rmse_mm", "truth_p95_mm",
                "coverage", "holes", "avr_px", "rmse_px", "frames"):
        assert key in done["metrics"], key
    assert done["files"] == ["cloud.ply", "mesh.ply", "report.json", "frames.csv"]


def test_read_unknown_scan_is_404(client: TestClient) -> None:
    r = client.get(f"/api/scans/{'0' * 32}")
    assert r.status_code == 404
    assert r.json() == {"detail": f"scan '{'0' * 32}' not found"}


@pytest.mark.parametrize(
    "path",
    ["..%2F..%2Fetc%2Fpasswd", "..", "a" * 5000, "ZZZZ", "%00", "0" * 31 + "G",
     "0" * 32 + "%2F..", "'; DROP TABLE runs; --"],
)
def test_ids_that_are_not_ids_are_404(client: TestClient, path: str) -> None:
    for url in (f"/api/scans/{path}", f"/api/scans/{path}/trace",
                f"/api/scans/{path}/files/cloud.ply"):
        assert client.get(url).status_code == 404, url
    assert client.post(f"/api/scans/{path}/abort").status_code in (404, 405)
    assert client.delete(f"/api/scans/{path}").status_code in (404, 405)


def test_file_names_outside_the_list_are_404(
    client: TestClient, finished_scan: dict[str, Any]
) -> None:
    sid = finished_scan["id"]
    for name in ("..%2F..%2Fstripescan.db", "stripescan.db", "report.json.tmp", ".frames.csv.tmp",
                 "CLOUD.PLY"):
        assert client.get(f"/api/scans/{sid}/files/{name}").status_code == 404, name


def test_unknown_part_is_404_with_the_known_ones(client: TestClient) -> None:
    r = client.post("/api/scans", json={"part": "no_such_part"})
    assert r.status_code == 404
    detail = r.json()["detail"]
    assert detail.startswith("unknown part 'no_such_part' (known: ")
    assert "plate_matt_ceramic" in detail


@pytest.mark.parametrize(
    ("body", "field", "text"),
    [
        # the simulated camera's range and theta_w, held by the service (service/limits.py)
        ({"exposure_ms": 100.0}, "exposure_ms", "must lie in [0.05, 50] ms (the camera's, "
                                                "sensor profile, default), got 100"),
        ({"exposure_ms": 0.01}, "exposure_ms", "must lie in [0.05, 50] ms"),
        ({"band_px": [8, 25]}, "band_px", "must end below theta_w = 25 px (sensor profile, "
                                          "default), got [8, 25]"),
        # the request model's envelope
        ({"exposure_ms": 20_000.0}, "exposure_ms", "less than or equal to 10000"),
        ({"exposure_ms": 0.0001}, "exposure_ms", "greater than or equal to 0.001"),
        ({"band_px": [12, 8]}, "band_px", "must be ordered [lo, hi] with 3 < lo < hi < 200 px, "
                                          "got [12, 8]"),
        ({"band_px": [2, 6], "target_px": 4}, "band_px", "got [2, 6]"),
        ({"band_px": [8, 40]}, "band_px", "got [8, 40]"),
        # A band reaching theta_w or starting at 3 px or below, or a set point on the
        # band's edge, used to be accepted and then failed the run in the controller.
        ({"band_px": [8, 28]}, "band_px", "got [8, 28]"),
        # a set point alone: inside the sensor profile's band (the default's 8..12)
        ({"target_px": 20}, "target_px", "must lie strictly inside band_px [8, 12] (the "
         "sensor profile's band, default), got 20"),
        ({"target_px": 12}, "target_px", "must lie strictly inside band_px [8, 12] (the "
         "sensor profile's band, default), got 12"),
        # A band given alone must hold the default 10 px (a default is validated too).
        ({"band_px": [5.6, 8.4]}, "target_px",
         "must lie strictly inside band_px [5.6, 8.4], got 10"),
        ({"seed": True}, "seed", "must be an integer, not a boolean"),
        ({"label": "x" * 81}, "label", "at most 80 characters"),
        ({"mode": "auto"}, "mode", "'adaptive', 'fixed' or 'multi_exposure'"),
        ({"controller": "pid"}, "controller", "'linear', 'secant', 'intensity', 'clip_share' or 'well_exposed'"),
        ({"step_mm": 0.001}, "step_mm", "greater than or equal to 0.02"),
        ({"speed_mm_s": 1000}, "speed_mm_s", "less than or equal to 100"),
        ({"start_mm": 20, "stop_mm": 10}, "stop_mm", "must be greater than start_mm (20), got 10"),
        ({"stop_mm": 500}, "stop_mm", "must lie on the part (plate_matt_ceramic: stage mm 0..70), got 500"),
        ({"asw_method": "magic"}, "asw_method", "'bpnn' or 'gf'"),
        ({"part": "../etc/passwd"}, "part", "should match pattern"),
        ({"colour": "red"}, "colour", "Extra inputs are not permitted"),
    ],
)
def test_bad_parameters_are_422_naming_the_field(
    client: TestClient, body: dict[str, Any], field: str, text: str
) -> None:
    r = client.post("/api/scans", json={"part": "plate_matt_ceramic", **body})
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert detail.startswith(f"{field}: "), detail
    assert text in detail, detail
    assert client.get("/api/scans").json()["count"] == 0  # nothing was queued


def test_body_that_is_not_json_is_422(client: TestClient) -> None:
    r = client.post("/api/scans", content=b"{not json", headers={"content-type": "application/json"})
    assert r.status_code == 422


def test_second_start_is_queued_fifo_and_abort_of_queued_is_immediate(
    client: TestClient,
) -> None:
    blocker = start(client, LONG)
    wait_status(client, blocker["id"], {"running"})
    second = start(client, SHORT)
    third = start(client, SHORT)
    assert second["status"] == third["status"] == "queued"
    health = client.get("/api/health").json()
    assert health["scan_running"] and health["active_scan"] == blocker["id"]
    assert health["queued"] == 2

    r = client.post(f"/api/scans/{second['id']}/abort")
    assert r.status_code == 202
    assert r.json()["status"] == "aborted"

    r = client.post(f"/api/scans/{blocker['id']}/abort")
    assert r.status_code == 202
    assert r.json()["status"] == "running"  # it stops after its current frame
    aborted = wait_status(client, blocker["id"])
    assert aborted["status"] == "aborted"
    assert aborted["error"] is None
    assert aborted["progress"] < 1
    assert aborted["files"] == ["cloud.ply", "mesh.ply", "report.json", "frames.csv"]
    report = client.get(f"/api/scans/{blocker['id']}/files/report.json").json()
    assert (report["status"], report["error"]) == ("aborted", None)  # the operator's abort

    done = wait_status(client, third["id"])
    assert done["status"] == "finished"
    assert client.get(f"/api/scans/{second['id']}").json()["started_at"] is None


def test_abort_or_delete_refused_by_the_state_is_409(client: TestClient) -> None:
    blocker = start(client, LONG)
    wait_status(client, blocker["id"], {"running"})
    r = client.delete(f"/api/scans/{blocker['id']}")
    assert r.status_code == 409
    assert r.json() == {"detail": f"scan {blocker['id']} is running: abort it before deleting"}
    queued = start(client, SHORT)
    assert client.delete(f"/api/scans/{queued['id']}").status_code == 409
    client.post(f"/api/scans/{queued['id']}/abort")
    client.post(f"/api/scans/{blocker['id']}/abort")
    wait_status(client, blocker["id"])
    r = client.post(f"/api/scans/{blocker['id']}/abort")
    assert r.status_code == 409
    assert r.json() == {
        "detail": f"scan {blocker['id']} is aborted: only queued or running scans can be aborted"
    }


def test_delete_removes_the_run_and_its_files(
    client: TestClient, finished_scan: dict[str, Any], settings: Settings
) -> None:
    sid = finished_scan["id"]
    run_dir = settings.data_dir / "runs" / sid
    assert run_dir.is_dir()
    r = client.delete(f"/api/scans/{sid}")
    assert r.status_code == 204
    assert r.content == b""
    assert client.get(f"/api/scans/{sid}").status_code == 404
    assert not run_dir.exists()
    assert client.delete(f"/api/scans/{sid}").status_code == 404


def test_list_filters_and_pages(client: TestClient) -> None:
    a = start(client, {**SHORT, "mode": "fixed", "label": "a"})
    b = start(client, {**SHORT, "label": "b"})
    c = start(client, {**SHORT, "part": "plate_stainless", "label": "c"})
    for s in (a, b, c):
        wait_status(client, s["id"])
    everything = client.get("/api/scans").json()
    assert everything["count"] == 3
    assert [s["label"] for s in everything["data"]] == ["c", "b", "a"]  # newest first

    def labels(**query: Any) -> tuple[int, list[str]]:
        body = client.get("/api/scans", params=query).json()
        return body["count"], [s["label"] for s in body["data"]]

    assert labels(mode="fixed") == (1, ["a"])
    assert labels(mode="adaptive") == (2, ["c", "b"])
    assert labels(part="plate_stainless") == (1, ["c"])
    assert labels(status="finished", part="plate_matt_ceramic") == (2, ["b", "a"])
    assert labels(status="running") == (0, [])
    assert labels(limit=1) == (3, ["c"])
    assert labels(limit=2, offset=1) == (3, ["b", "a"])
    assert labels(part="nope") == (0, [])
    for bad, field in (({"limit": 0}, "limit"), ({"limit": 501}, "limit"),
                       ({"offset": -1}, "offset"), ({"status": "done"}, "status"),
                       ({"mode": "auto"}, "mode")):
        r = client.get("/api/scans", params=bad)
        assert r.status_code == 422
        assert r.json()["detail"].startswith(f"{field}: ")


def test_trace_has_every_frame(client: TestClient, finished_scan: dict[str, Any]) -> None:
    frames = client.get(f"/api/scans/{finished_scan['id']}/trace").json()["frames"]
    assert [f["index"] for f in frames] == list(range(finished_scan["frames"]))
    assert set(frames[0]) == {"index", "time_s", "stage_mm", "exposure_ms", "asw_px", "valid",
                              "effective_columns", "points", "next_exposure_ms", "in_band", "used",
                              "kept_out_of_band"}
    assert sum(f["points"] for f in frames) == finished_scan["points"]
    assert frames[0]["stage_mm"] == 10.0 and frames[-1]["stage_mm"] == 14.0


def test_running_scan_shows_live_progress(client: TestClient) -> None:
    blocker = start(client, LONG)
    running = wait_for(
        lambda: (s := client.get(f"/api/scans/{blocker['id']}").json())["frames"] >= 3 and s,
        60, "three frames",
    )
    assert running["status"] == "running"
    assert 0 < running["progress"] < 1
    trace = client.get(f"/api/scans/{blocker['id']}/trace").json()["frames"]
    assert len(trace) >= 3
    client.post(f"/api/scans/{blocker['id']}/abort")
    wait_status(client, blocker["id"])


def test_a_scan_with_its_own_set_point_and_band(client: TestClient) -> None:
    """The set point and band that `stripescan setpoint` recommends for this sensor
    (about 7 px, band 5.6-8.4) run end to end: the controller aims at them, and the
    run's in-band share is counted against that band."""
    r = client.post("/api/scans", json={**SHORT, "controller": "secant", "exposure_ms": 2.0,
                                        "target_px": 7.0, "band_px": [5.6, 8.4]})
    assert r.status_code == 202, r.text
    done = wait_status(client, r.json()["id"])
    assert done["status"] == "finished", done["error"]
    assert done["config"]["band_px"] == [5.6, 8.4] and done["config"]["target_px"] == 7.0
    frames = client.get(f"/api/scans/{done['id']}/files/frames.csv").text.splitlines()
    header = frames[0].split(",")
    rows = [dict(zip(header, line.split(","), strict=True)) for line in frames[1:]]
    widths = [float(row["asw_px"]) for row in rows[2:]]  # after the first corrections
    assert all(5.6 <= w <= 8.4 for w in widths), widths
    assert done["metrics"]["in_band_fraction"] >= 0.75
