"""Inspection jobs through the API (issue 26): kept and listed, scanned through the scan
queue with the job's settings, measured when the run ends, results as JSON and CSV."""

from __future__ import annotations

import csv
import io
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from tests.api.conftest import wait_for, wait_status

from stripescan.api import create_app
from stripescan.settings import Settings

PLATE = {"x_mm": [-24.0, -16.0], "y_mm": [30.0, 34.0]}
JOB: dict[str, Any] = {
    "name": "inspection", "part": "inspection_block",
    "scan": {"mode": "fixed", "exposure_ms": 1.0, "start_mm": 30.0, "stop_mm": 34.0,
             "step_mm": 0.5},
    "tools": [
        {"name": "plate", "type": "height", "region": PLATE,
         "nominal": {"height_mm": 5.0}, "tolerance": {"height_mm": [-0.02, 0.02]}},
        {"name": "groove", "type": "groove", "section": {"y_mm": 32.0, "x_mm": [-40.0, -20.0]},
         "nominal": {"depth_mm": 2.0, "width_mm": 8.0},
         "tolerance": {"depth_mm": [-0.05, 0.05], "width_mm": [-0.1, 0.1]}},
        {"name": "gap", "type": "gap_flush", "section": {"y_mm": 32.0, "x_mm": [-16.0, -6.0]},
         "nominal": {"gap_mm": 2.5}, "tolerance": {"gap_mm": [-0.1, 0.1]}},
        {"name": "odd", "type": "laser_sword", "region": PLATE},
    ],
}


def measured(client: TestClient, job_id: str, n: int) -> list[dict[str, Any]]:
    def done() -> list[dict[str, Any]] | None:
        data = client.get(f"/api/jobs/{job_id}/results").json()["data"]
        return data if len(data) == n and all(r["measured_at"] for r in data) else None
    return wait_for(done, 60.0, "the job's runs measured")


def test_a_job_scans_and_measures(client: TestClient) -> None:
    r = client.post("/api/jobs", json=JOB)
    assert r.status_code == 201, r.text
    job = r.json()
    assert {k: job[k] for k in ("name", "part", "scan", "tools")} == JOB
    assert client.get("/api/jobs").json() == {"data": [job], "count": 1}
    assert client.get(f"/api/jobs/{job['id']}").json() == job
    runs = []
    for _ in range(2):
        r = client.post(f"/api/jobs/{job['id']}/runs")
        assert r.status_code == 202, r.text
        assert r.json()["job_id"] == job["id"]
        runs.append(r.json()["scan"])
    for scan in runs:
        assert scan["config"]["exposure_ms"] == 1.0 and scan["config"]["step_mm"] == 0.5
        assert wait_status(client, scan["id"])["status"] == "finished"
    results = measured(client, job["id"], 2)
    assert [r["run_id"] for r in results] == [s["id"] for s in runs]
    for res in results:
        tools = {t["name"]: t for t in res["tools"]}
        assert abs(tools["plate"]["values"]["height_mm"] - 5.0) <= 0.01
        assert tools["plate"]["ok"] is True and tools["groove"]["ok"] is True
        assert abs(tools["groove"]["values"]["depth_mm"] - 2.0) <= 0.02
        assert tools["gap"]["ok"] is False  # 2.0 mm against a nominal of 2.5 +- 0.1
        assert abs(tools["gap"]["values"]["gap_mm"] - 2.0) <= 0.05
        assert tools["odd"]["error"].startswith("unknown tool type 'laser_sword'")
        assert res["ok"] is False and res["status"] == "finished"
    verdicts = client.get("/api/jobs/verdicts").json()
    assert verdicts["count"] == 2
    assert {(v["run_id"], v["job"], v["ok"], v["measured"]) for v in verdicts["data"]} == \
        {(s["id"], "inspection", False, True) for s in runs}
    r = client.get(f"/api/jobs/{job['id']}/results.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert [row["run_id"] for row in rows] == [s["id"] for s in runs]
    header = list(rows[0])
    assert header[:4] == ["run_id", "status", "measured_at", "ok"]
    assert "groove.left_angle_deg" in header and "gap.flush_mm" in header
    for row, res in zip(rows, results, strict=True):
        tools = {t["name"]: t for t in res["tools"]}
        for name, tool in tools.items():
            for key, value in tool["values"].items():
                assert abs(float(row[f"{name}.{key}"]) - value) < 1e-6
        assert (row["ok"], row["plate.ok"], row["gap.ok"], row["odd.ok"]) == ("0", "1", "0", "")


def test_jobs_are_kept_across_a_restart(settings: Settings) -> None:
    with TestClient(create_app(settings)) as client:
        job = client.post("/api/jobs", json=JOB).json()
    with TestClient(create_app(settings)) as client:
        assert client.get(f"/api/jobs/{job['id']}").json() == job


def test_bad_jobs_are_refused(client: TestClient) -> None:
    cases = [
        ({**JOB, "scan": {"exposure_ms": -1.0}},
         "scan.exposure_ms: Input should be greater than or equal to"),
        ({**JOB, "tools": [{"type": "height"}]},
         "tools: tools[0]: must be an object with a non-empty string name"),
        ({**JOB, "part": "no_such_part"}, "unknown part 'no_such_part'"),
    ]
    for body, message in cases:
        r = client.post("/api/jobs", json=body)
        assert r.status_code in (404, 422), r.text
        assert message in r.json()["detail"], r.json()
    assert client.get("/api/jobs").json()["count"] == 0
    unknown = "0" * 32
    for method, path in (("get", f"/api/jobs/{unknown}"), ("post", f"/api/jobs/{unknown}/runs"),
                         ("get", f"/api/jobs/{unknown}/results"),
                         ("get", f"/api/jobs/{unknown}/results.csv")):
        r = getattr(client, method)(path)
        assert r.status_code == 404 and r.json()["detail"] == f"job {unknown!r} not found"


def test_a_job_measures_an_ended_run_at_once(client: TestClient) -> None:
    """POST /api/scans/{id}/measure: the page's drawn tools, measured and not stored."""
    r = client.post("/api/scans", json={"part": "inspection_block", **JOB["scan"]})
    scan = wait_status(client, r.json()["id"])
    assert scan["status"] == "finished"
    r = client.post(f"/api/scans/{scan['id']}/measure", json=JOB)
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["job"] == "inspection" and out["ok"] is False
    tools = {t["name"]: t for t in out["tools"]}
    assert abs(tools["plate"]["values"]["height_mm"] - 5.0) <= 0.01
    assert tools["odd"]["error"].startswith("unknown tool type")
    assert client.get("/api/jobs").json()["count"] == 0  # nothing stored
    unknown = "0" * 32
    r = client.post(f"/api/scans/{unknown}/measure", json=JOB)
    assert r.status_code == 404
    assert r.json()["detail"] == f"scan {unknown!r} not found, or it has no cloud.ply yet"
    r = client.post(f"/api/scans/{scan['id']}/measure", json={**JOB, "tools": [{}]})
    assert r.status_code == 422
    assert r.json()["detail"] == "tools: tools[0]: must be an object with a non-empty string name"


def test_the_height_map_as_tiff_and_csv(client: TestClient) -> None:
    import cv2
    import numpy as np

    r = client.post("/api/scans", json={"part": "inspection_block", **JOB["scan"]})
    scan_id = wait_status(client, r.json()["id"])["id"]
    m = client.get(f"/api/scans/{scan_id}/heightmap", params={"cell_mm": 0.5}).json()
    want = np.array([[np.nan if v is None else v for v in row] for row in m["z_mm"]])
    r = client.get(f"/api/scans/{scan_id}/heightmap.tiff", params={"cell_mm": 0.5})
    assert r.status_code == 200 and r.headers["content-type"] == "image/tiff"
    tiff = cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_UNCHANGED)
    assert tiff.dtype == np.float32 and tiff.shape == (m["ny"], m["nx"])
    np.testing.assert_allclose(tiff, want, rtol=1e-6, atol=1e-6)
    assert np.isnan(tiff).sum() == np.isnan(want).sum()
    r = client.get(f"/api/scans/{scan_id}/heightmap.csv", params={"cell_mm": 0.5})
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    lines = r.text.splitlines()
    assert lines[0].startswith("# stripescan height map") and lines[1].startswith("y_mm\\x_mm,")
    xs = [float(v) for v in lines[1].split(",")[1:]]
    assert xs[0] == pytest.approx(m["x0_mm"] + m["cell_mm"] / 2, abs=1e-4) and len(xs) == m["nx"]
    grid = np.array([[np.nan if c == "" else float(c) for c in ln.split(",")[1:]]
                     for ln in lines[2:]])
    np.testing.assert_allclose(grid, want, atol=2e-6)
    assert client.get(f"/api/scans/{'0' * 32}/heightmap.tiff").status_code == 404
    assert client.get(f"/api/scans/{scan_id}/heightmap.png").status_code == 422


def test_the_height_map_files_are_made_from_the_kept_map(client: TestClient,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """The JSON map, its TIFF and its CSV of one run and cell are one height map made
    once (service/heavy.py's cache), not three."""
    from stripescan.service import profiling

    r = client.post("/api/scans", json={"part": "inspection_block", **JOB["scan"]})
    scan_id = wait_status(client, r.json()["id"])["id"]
    made: list[str] = []
    real = profiling.heightmap

    def counted(manager: Any, run_id: str, cell_mm: float | None) -> Any:
        made.append(run_id)
        return real(manager, run_id, cell_mm)

    monkeypatch.setattr(profiling, "heightmap", counted)
    for suffix in ("", ".tiff", ".csv", ".tiff"):
        assert client.get(f"/api/scans/{scan_id}/heightmap{suffix}",
                          params={"cell_mm": 0.7}).status_code == 200
    assert made == [scan_id]
    assert client.get(f"/api/scans/{scan_id}/heightmap.csv",
                      params={"cell_mm": 0.9}).status_code == 200
    assert made == [scan_id, scan_id]  # another cell is another map


def test_the_measure_preview_draws_section_tools(client: TestClient) -> None:
    """POST /api/scans/{id}/measure gives each section tool its profile and what it found
    on it (the page draws them): checked against inspection_block's geometry (groove
    corners at x -34 and -26, 2 mm deep from the 5 mm plate, 45 deg walls; the gap's
    corners at -12 and -10, its pad 0.4 mm higher; the 8 deg slope from x 14)."""
    r = client.post("/api/scans", json={"part": "inspection_block", **JOB["scan"]})
    scan = wait_status(client, r.json()["id"])
    across = {"y_mm": 32.0, "x_mm": [-40.0, -20.0]}
    job = {**JOB, "tools": [
        JOB["tools"][0], JOB["tools"][1], JOB["tools"][2],
        {"name": "w", "type": "width", "section": across},
        {"name": "slope", "type": "angle", "axis": "x",
         "section": {"y_mm": 32.0, "x_mm": [16.0, 32.0]}}]}
    r = client.post(f"/api/scans/{scan['id']}/measure", json=job)
    assert r.status_code == 200, r.text
    tools = {t["name"]: t for t in r.json()["tools"]}
    assert tools["plate"]["profile"] is None and tools["plate"]["marks"] == []

    def marks(name: str, label: str) -> list[tuple[list[float], list[float]]]:
        return [(m["s_mm"], m["z_mm"]) for m in tools[name]["marks"] if m["label"] == label]

    prof = tools["groove"]["profile"]
    assert prof["along"] is False and prof["at_mm"] == 32.0
    s, z = np.array(prof["s_mm"]), np.array(prof["z_mm"])
    assert -40.0 <= s[0] < -39.5 and 20.5 > -s[-1] >= 20.0 and np.all(np.diff(s) > 0)
    assert abs(np.interp(-30.0, s, z) - 3.0) < 0.02 and abs(np.interp(-37.0, s, z) - 5.0) < 0.02
    corners = sorted(c[0][0] for c in marks("groove", "corner"))
    assert corners == pytest.approx([-34.0, -26.0], abs=0.05)
    (ds, dz), = marks("groove", "depth")
    assert ds[0] == pytest.approx(-30.0, abs=0.05) and dz[0] - dz[1] == pytest.approx(2.0, abs=0.02)
    (ws, wz), = marks("groove", "wall")
    assert wz[1] == pytest.approx(3.0, abs=0.02)  # the bottom
    assert ws[1] - ws[0] == pytest.approx(2.0, abs=0.05)  # 2 mm down a 45 deg wall
    edges = sorted(e[0][0] for e in marks("w", "edge"))
    assert edges == pytest.approx([-33.0, -27.0], abs=0.05)  # at half depth
    assert marks("w", "level")[0][1] == pytest.approx([4.0, 4.0], abs=0.02)
    corners = sorted(c[0][0] for c in marks("gap", "corner"))
    assert corners == pytest.approx([-12.0, -10.0], abs=0.05)
    (_, fz), = marks("gap", "flush")
    assert fz[1] - fz[0] == pytest.approx(0.4, abs=0.01)
    (ls, lz), = marks("slope", "line")
    assert (lz[1] - lz[0]) / (ls[1] - ls[0]) == pytest.approx(np.tan(np.radians(8.0)), abs=2e-3)
    assert ls[0] == pytest.approx(16.0, abs=0.3) and ls[1] == pytest.approx(32.0, abs=0.3)
