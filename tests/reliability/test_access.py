"""Access: what tests/api/test_auth.py and test_settings.py do not already show.

- every mutating operation of the OpenAPI schema, today's and tomorrow's, needs the
  token (test_auth lists the known ones by hand; websockets are there too);
- the token is compared in constant time and exactly;
- a host other than loopback is refused without a token from the environment too;
- CORS opens to the configured origins only.
"""

from __future__ import annotations

import hmac
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from tests.api.conftest import make_settings

from stripescan.api import create_app, deps
from stripescan.cli import main

TOKEN = "s3cret-token"
MUTATING = ("post", "put", "patch", "delete")


@pytest.fixture
def guarded(tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(make_settings(tmp_path / "data", token=TOKEN))) as c:
        yield c


def _operations(client: TestClient) -> list[tuple[str, str]]:
    """(method, url) of every mutating operation, path parameters filled with ids of
    the right form."""
    paths: dict[str, Any] = client.get("/openapi.json").json()["paths"]
    out = []
    for template, operations in paths.items():
        url = re.sub(r"\{scan_id\}", "0" * 32, template)
        url = re.sub(r"\{[^}]+\}", "sphere", url)
        out += [(method, url) for method in operations if method in MUTATING]
    return out


def test_every_mutating_operation_needs_the_token(guarded: TestClient) -> None:
    operations = _operations(guarded)
    assert len(operations) >= 6  # scans, abort, delete, compare, asw, viewer
    for method, url in operations:
        for headers in ({}, {"X-Stripescan-Token": TOKEN[:-1]}):
            r = guarded.request(method.upper(), url, json={}, headers=headers)
            assert r.status_code == 401, (method, url, r.text)
            assert r.json() == {"detail": deps.TOKEN_REQUIRED}
    paths = guarded.get("/openapi.json").json()["paths"]
    for method, url in operations:
        template = next(t for t in paths if method in paths[t] and
                        re.fullmatch(re.sub(r"\{[^}]+\}", "[^/]+", t), url))
        assert "401" in paths[template][method]["responses"], (method, template)


@pytest.mark.parametrize(
    "given",
    [TOKEN[:-1], TOKEN + "x", TOKEN.upper(), f" {TOKEN}x", "", "t\u00f6ken", "x" * 10_000],
)
def test_only_the_exact_token_opens_and_it_is_compared_in_constant_time(
    guarded: TestClient, monkeypatch: pytest.MonkeyPatch, given: str
) -> None:
    compared: list[tuple[bytes, bytes]] = []
    constant_time = hmac.compare_digest

    def compare_digest(a: bytes, b: bytes) -> bool:
        compared.append((a, b))
        return constant_time(a, b)

    monkeypatch.setattr(deps.hmac, "compare_digest", compare_digest)
    r = guarded.post(f"/api/scans/{'0' * 32}/abort", params={"token": given})
    assert r.status_code == 401
    if given:
        assert compared == [(given.encode(), TOKEN.encode())]
    r = guarded.post(f"/api/scans/{'0' * 32}/abort", params={"token": TOKEN})
    assert r.status_code == 404  # past the token check
    assert compared[-1] == (TOKEN.encode(), TOKEN.encode())


def test_an_open_host_from_the_environment_needs_a_token(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("STRIPESCAN_HOST", "0.0.0.0")
    assert main(["serve"]) == 2
    assert capsys.readouterr().err == (
        "stripescan serve: error: host '0.0.0.0' is reachable from other machines: set a token "
        "(--token or STRIPESCAN_TOKEN) or bind 127.0.0.1\n"
    )


def test_cors_opens_to_the_configured_origins_only(tmp_path: Path) -> None:
    allowed, other = "http://localhost:5173", "http://evil.example"
    settings = make_settings(tmp_path / "data", cors_origins=[allowed])
    preflight = {"Access-Control-Request-Method": "POST",
                 "Access-Control-Request-Headers": "content-type"}
    with TestClient(create_app(settings)) as client:
        r = client.get("/api/health", headers={"Origin": allowed})
        assert r.headers["access-control-allow-origin"] == allowed
        r = client.get("/api/health", headers={"Origin": other})
        assert "access-control-allow-origin" not in r.headers
        r = client.options("/api/scans", headers={"Origin": allowed, **preflight})
        assert r.status_code == 200
        assert r.headers["access-control-allow-origin"] == allowed
        assert "POST" in r.headers["access-control-allow-methods"]
        r = client.options("/api/scans", headers={"Origin": other, **preflight})
        assert r.status_code == 400
        assert "access-control-allow-origin" not in r.headers


def test_no_cors_by_default_not_even_a_preflight(tmp_path: Path) -> None:
    with TestClient(create_app(make_settings(tmp_path / "data"))) as client:
        r = client.options("/api/scans", headers={"Origin": "http://localhost:5173",
                                                  "Access-Control-Request-Method": "POST"})
        assert r.status_code == 405
        assert r.headers["allow"] == "GET, POST"
        assert not any(h.startswith("access-control-") for h in r.headers)
