from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from starlette.testclient import WebSocketDenialResponse
from tests.api.conftest import LONG, SHORT, make_settings, wait_status

from stripescan.api import create_app

TOKEN = "s3cret-token"
DETAIL = ("a valid token is required (Authorization: Bearer <token>, X-Stripescan-Token: "
          "<token>, or ?token=<token>)")


@pytest.fixture
def guarded(tmp_path: Path) -> Iterator[TestClient]:
    settings = make_settings(tmp_path / "data", token=TOKEN)
    with TestClient(create_app(settings)) as c:
        yield c


def test_mutating_routes_need_the_token(guarded: TestClient) -> None:
    sid = "0" * 32
    for method, url, kwargs in (
        ("POST", "/api/scans", {"json": SHORT}),
        ("POST", f"/api/scans/{sid}/abort", {}),
        ("POST", f"/api/scans/{sid}/reprocess", {"json": {"asw_method": "gf"}}),
        ("DELETE", f"/api/scans/{sid}", {}),
        ("POST", "/api/compare", {"json": {"part": "sphere"}}),
        ("POST", "/api/asw", {"files": {"file": ("a.png", b"x", "image/png")}}),
        ("POST", "/api/calibrations", {"json": {"simulated": {}}}),
        ("POST", "/api/calibrations", {"files": {"manifest": ("m.json", b"{}", "text/plain")}}),
        ("POST", f"/api/calibrations/{sid}/activate", {}),
        ("POST", "/api/calibrations/rig/activate", {}),
        ("DELETE", f"/api/calibrations/{sid}", {}),
    ):
        for headers in ({}, {"Authorization": "Bearer wrong"}, {"X-Stripescan-Token": "wrong"},
                        {"Authorization": f"Basic {TOKEN}"}):
            r = guarded.request(method, url, headers=headers, **kwargs)  # type: ignore[arg-type]
            assert r.status_code == 401, (method, url, headers)
            assert r.json() == {"detail": DETAIL}
            assert r.headers["www-authenticate"] == "Bearer"
    assert guarded.get("/api/scans").json()["count"] == 0
    assert guarded.get("/api/calibrations").json()["count"] == 0


@pytest.mark.parametrize(
    ("headers", "params"),
    [({"Authorization": f"Bearer {TOKEN}"}, {}), ({"X-Stripescan-Token": TOKEN}, {}),
     ({}, {"token": TOKEN})],
)
def test_the_token_opens_them(guarded: TestClient, headers: dict[str, str],
                              params: dict[str, str]) -> None:
    r = guarded.post("/api/scans", json=LONG, headers=headers, params=params)
    assert r.status_code == 202
    sid = r.json()["id"]
    assert guarded.post(f"/api/scans/{sid}/abort", headers=headers, params=params).status_code == 202
    wait_status(guarded, sid)
    assert guarded.delete(f"/api/scans/{sid}", headers=headers, params=params).status_code == 204


def test_reading_needs_no_token(guarded: TestClient) -> None:
    for url in ("/api/health", "/api/parts", "/api/scans", "/api/parts/sphere/thumbnail.png",
                "/api/calibrations"):
        assert guarded.get(url).status_code == 200, url


def test_websockets_need_the_token(guarded: TestClient) -> None:
    r = guarded.post("/api/scans", json=SHORT, headers={"X-Stripescan-Token": TOKEN})
    sid = r.json()["id"]
    wait_status(guarded, sid)
    for url in (f"/ws/scans/{sid}", f"/ws/scans/{sid}?token=wrong"):
        with pytest.raises(WebSocketDenialResponse) as denied:
            with guarded.websocket_connect(url):
                pass
        assert denied.value.status_code == 401
    with guarded.websocket_connect(f"/ws/scans/{sid}?token={TOKEN}") as ws:
        assert ws.receive_json()["type"] == "state"
    with guarded.websocket_connect(f"/ws/scans/{sid}",
                                   headers={"Authorization": f"Bearer {TOKEN}"}) as ws:
        assert ws.receive_json()["type"] == "state"
