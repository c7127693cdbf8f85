"""Fixtures of the API tests: a workstation on a temporary data directory, fast scans."""

from __future__ import annotations

import os
import socket
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import uvicorn
from fastapi.testclient import TestClient

from stripescan.api import create_app
from stripescan.settings import Settings

SHORT: dict[str, Any] = {
    "part": "plate_matt_ceramic", "start_mm": 10.0, "stop_mm": 14.0, "step_mm": 0.5,
}
"""A scan of 9 frames: about a second."""
LONG: dict[str, Any] = {"part": "plate_matt_ceramic", "step_mm": 0.2}
"""A scan of 300 frames (tens of seconds): it keeps the rig busy until aborted."""

FINAL = {"finished", "aborted", "failed", "interrupted"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def make_settings(data_dir: Path, **overrides: Any) -> Settings:
    values: dict[str, Any] = {
        "data_dir": data_dir, "realtime": False, "viewer": False,
        "port": free_port(), "viser_port": free_port(),
        # TestClient's requests name the host "testserver".
        "allowed_hosts": ["testserver"],
    }
    values.update(overrides)
    return Settings(**values)


@pytest.fixture(autouse=True)
def _no_stripescan_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    """Settings come from the test alone, not from the shell that runs it."""
    for key in [k for k in os.environ if k.startswith("STRIPESCAN_")]:
        monkeypatch.delenv(key)


@pytest.fixture
def data_dir(tmp_path: Path) -> Path:
    return tmp_path / "data"


@pytest.fixture
def settings(data_dir: Path) -> Settings:
    return make_settings(data_dir)


@pytest.fixture
def client(settings: Settings) -> Iterator[TestClient]:
    with TestClient(create_app(settings)) as c:
        yield c


def wait_for(predicate: Callable[[], Any], timeout_s: float = 30.0, what: str = "") -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what or predicate}")


def wait_status(
    client: TestClient, scan_id: str, statuses: set[str] = FINAL, timeout_s: float = 60.0
) -> dict[str, Any]:
    def check() -> dict[str, Any] | None:
        scan = client.get(f"/api/scans/{scan_id}").json()
        return scan if scan["status"] in statuses else None

    result: dict[str, Any] = wait_for(check, timeout_s, f"scan {scan_id} in {statuses}")
    return result


def start(client: TestClient, body: dict[str, Any], **headers: str) -> dict[str, Any]:
    r = client.post("/api/scans", json=body, headers=headers)
    assert r.status_code == 202, r.text
    scan: dict[str, Any] = r.json()
    return scan


@pytest.fixture
def finished_scan(client: TestClient) -> dict[str, Any]:
    scan = start(client, {**SHORT, "label": "short"})
    done = wait_status(client, scan["id"])
    assert done["status"] == "finished", done
    return done


@pytest.fixture
def live_server(tmp_path: Path) -> Iterator[int]:
    """The app under a real uvicorn on a free port (viewer off, fast scans); its port."""
    port = free_port()
    settings = make_settings(tmp_path / "live", port=port)
    server = uvicorn.Server(uvicorn.Config(create_app(settings), host="127.0.0.1", port=port,
                                           log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        assert time.monotonic() < deadline and thread.is_alive(), "uvicorn did not start"
        time.sleep(0.05)
    yield port
    server.should_exit = True
    thread.join(30)
    assert not thread.is_alive()
