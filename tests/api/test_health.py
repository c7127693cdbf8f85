from __future__ import annotations

from fastapi.testclient import TestClient

from stripescan import __version__
from stripescan.settings import Settings


def test_health_answers_with_its_fields(client: TestClient, settings: Settings) -> None:
    r = client.get("/api/health")
    assert r.status_code == 200
    assert r.json() == {
        "status": "ok",
        "version": __version__,
        "scan_running": False,
        "active_scan": None,
        "queued": 0,
        "viser_port": settings.viser_port,
        "viewer": False,
        "station": settings.station,
        "history": "ok",
        "history_error": None,
        "unrecorded": 0,
    }


def test_openapi_lists_every_route(client: TestClient) -> None:
    paths = client.get("/openapi.json").json()["paths"]
    for path in (
        "/api/health", "/api/parts", "/api/parts/{name}", "/api/parts/{name}/thumbnail.png",
        "/api/scans", "/api/scans/{scan_id}", "/api/scans/{scan_id}/abort",
        "/api/scans/{scan_id}/files/{name}", "/api/scans/{scan_id}/trace", "/api/compare",
        "/api/asw",
    ):
        assert path in paths, path


def test_unknown_api_path_is_a_json_404(client: TestClient) -> None:
    r = client.get("/api/nothing-here")
    assert r.status_code == 404
    assert r.json() == {"detail": "Not Found"}


def test_cors_is_closed_by_default(client: TestClient) -> None:
    r = client.get("/api/health", headers={"Origin": "http://evil.example"})
    assert "access-control-allow-origin" not in r.headers


def test_the_operator_ui_is_served_at_the_root(client: TestClient) -> None:
    from stripescan.resources import frontend_dir

    r = client.get("/")
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("text/html")
    assert r.text == (frontend_dir() / "index.html").read_text()
