"""A shared history (issue 27) lists every station's calibrations: one made on the line
shows at the desk with its numbers and station, read-only there (its views stay on the
line); a calibration made before the history kept them is recorded at the next start;
deleted on the line, it leaves the desk's list. Two workstations on one real
PostgreSQL database."""

from __future__ import annotations

from pathlib import Path

from fastapi.testclient import TestClient
from tests.api.conftest import make_settings

from stripescan.api import create_app


def test_the_stations_list_each_others_calibrations(tmp_path: Path, pg_url: str) -> None:
    line_app = create_app(make_settings(tmp_path / "line", database_url=pg_url,
                                        station="line-1"))
    desk_app = create_app(make_settings(tmp_path / "desk", database_url=pg_url, station="desk"))
    with TestClient(line_app) as line, TestClient(desk_app) as desk:
        made = line.post("/api/calibrations", json={"simulated": {"seed": 0}})
        assert made.status_code == 201, made.text
        cal = made.json()
        listed = desk.get("/api/calibrations").json()
        assert listed["station"] == "desk" and listed["active"] is None
        [seen] = listed["data"]
        assert seen["id"] == cal["id"] and seen["station"] == "line-1"
        assert not seen["active"]
        for key in ("created", "source", "rms_px", "plane_sigma_mm", "views_used", "views",
                    "laser_plane"):
            assert seen[key] == cal[key], key
        r = desk.get(f"/api/calibrations/{cal['id']}")
        assert r.status_code == 404
        assert r.json()["detail"].startswith(
            f"calibration {cal['id']} was made on station 'line-1': its views and images are "
            "kept there")
        assert desk.post(f"/api/calibrations/{cal['id']}/activate").status_code == 404
        assert desk.delete(f"/api/calibrations/{cal['id']}").status_code == 404
        assert line.get("/api/calibrations").json()["data"][0]["station"] == "line-1"
        assert line.post("/api/calibrations/rig/activate").status_code == 200
        assert line.delete(f"/api/calibrations/{cal['id']}").status_code == 204
        assert desk.get("/api/calibrations").json()["data"] == []


def test_calibrations_made_before_the_history_kept_them_are_recorded_at_start(
        tmp_path: Path, pg_url: str) -> None:
    with TestClient(create_app(make_settings(tmp_path / "line", station="line-1"))) as alone:
        cal = alone.post("/api/calibrations", json={"simulated": {"seed": 1}}).json()
    line_app = create_app(make_settings(tmp_path / "line", database_url=pg_url,
                                        station="line-1"))
    desk_app = create_app(make_settings(tmp_path / "desk", database_url=pg_url, station="desk"))
    with TestClient(line_app), TestClient(desk_app) as desk:
        assert [c["id"] for c in desk.get("/api/calibrations").json()["data"]] == [cal["id"]]
