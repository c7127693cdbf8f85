"""Fixtures of the reliability tests: workstations in a thread or in a child process,
on free 127.0.0.1 ports, always stopped by the test that started them."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import httpx
import pytest
from fastapi import FastAPI
from tests.api.conftest import free_port, wait_for

from stripescan.api.serving import WorkstationServer, uvicorn_config

REPO = Path(__file__).resolve().parents[2]
ARTIFACTS = REPO / "test-artifacts" / "reliability"


@pytest.fixture(autouse=True)
def _no_stripescan_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    """Settings come from the test alone, not from the shell that runs it."""
    for key in [k for k in os.environ if k.startswith("STRIPESCAN_")]:
        monkeypatch.delenv(key)


@contextmanager
def serving(app: FastAPI) -> Iterator[str]:
    """``app`` under uvicorn in a thread on its settings' port; its base URL. Stopped on
    exit (the port is free again)."""
    port = app.state.settings.port
    # As `stripescan serve` builds it: its timeouts, limits and protocols.
    server = WorkstationServer(uvicorn_config(app, app.state.settings, host="127.0.0.1",
                                           log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        wait_for(lambda: server.started or not thread.is_alive(), 30, "uvicorn")
        assert server.started, "uvicorn did not start"
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(30)
        assert not thread.is_alive(), "uvicorn did not stop"


class ServerProcess:
    """``python -m stripescan serve`` in a child process, without the 3D viewer.

    Args:
        data_dir: its data directory.
        log: where its stdout and stderr go.
        fast: scans as fast as the machine goes (``--fast``), not at the camera's rate.
        hook: Python run in the child before ``stripescan serve`` (a test hook: e.g. a
            slow stand-in for a function), or None.
        env: extra ``STRIPESCAN_*`` settings (and what a hook reads).
    """

    def __init__(self, data_dir: Path, log: IO[bytes], *, fast: bool = True,
                 log_level: str = "warning", hook: str | None = None, **env: str) -> None:
        self.data_dir = data_dir
        self.fast = fast
        self.log_level = log_level
        self.hook = hook
        self.port = free_port()
        self.base_url = f"http://127.0.0.1:{self.port}"
        self.ws_url = f"ws://127.0.0.1:{self.port}"
        self._log = log
        self._env = {k: v for k, v in os.environ.items() if not k.startswith("STRIPESCAN_")}
        self._env.update({"STRIPESCAN_VIEWER": "false", **env})
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> ServerProcess:
        launch = ["-m", "stripescan"] if self.hook is None else [
            "-c", f"{self.hook}\nimport runpy\nrunpy.run_module('stripescan', "
            "run_name='__main__', alter_sys=True)"]
        self.proc = subprocess.Popen(
            [sys.executable, *launch, "serve", "--port", str(self.port),
             "--viser-port", str(free_port()), "--data-dir", str(self.data_dir),
             "--log-level", self.log_level, *(["--fast"] if self.fast else [])],
            cwd=REPO, env=self._env, stdout=self._log, stderr=subprocess.STDOUT,
        )
        with httpx.Client(base_url=self.base_url, timeout=5) as http:
            def up() -> bool:
                assert self.proc is not None and self.proc.poll() is None, "the server exited"
                try:
                    return http.get("/api/health").status_code == 200
                except httpx.TransportError:
                    return False

            wait_for(up, 60, "the server")
        return self

    @property
    def pid(self) -> int:
        assert self.proc is not None
        return self.proc.pid

    def signal(self, signum: signal.Signals) -> None:
        os.kill(self.pid, signum)

    def wait(self, timeout_s: float) -> int:
        assert self.proc is not None
        return self.proc.wait(timeout_s)

    def kill(self) -> None:
        """SIGKILL it (if it still runs) and reap it."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)


@pytest.fixture
def server_log(tmp_path: Path) -> Iterator[IO[bytes]]:
    with open(tmp_path / "server.log", "wb") as log:
        yield log


@pytest.fixture
def spawn(tmp_path: Path, server_log: IO[bytes]) -> Iterator[Any]:
    """Start a :class:`ServerProcess` (``spawn(fast=True, log_level="warning", **env)``)
    on ``tmp_path/data``; every one is killed at the end."""
    started: list[ServerProcess] = []

    def start(*, fast: bool = True, log_level: str = "warning", hook: str | None = None,
              **env: str) -> ServerProcess:
        server = ServerProcess(tmp_path / "data", server_log, fast=fast, log_level=log_level,
                               hook=hook, **env)
        started.append(server)
        return server.start()

    yield start
    for server in started:
        server.kill()


def wait_frames(http: httpx.Client, scan_id: str, frames: int, timeout_s: float = 60) -> Any:
    """The scan once it has taken at least ``frames`` frames (still running)."""
    def check() -> Any:
        scan = http.get(f"/api/scans/{scan_id}").json()
        assert scan["status"] in ("queued", "running"), scan
        return scan if scan["frames"] >= frames else None

    return wait_for(check, timeout_s, f"{frames} frames of {scan_id}")


def wait_ended(http: httpx.Client, scan_id: str, timeout_s: float = 60) -> Any:
    def check() -> Any:
        scan = http.get(f"/api/scans/{scan_id}").json()
        return scan if scan["status"] not in ("queued", "running") else None

    return wait_for(check, timeout_s, f"the end of {scan_id}")


def write_artifact(name: str, text: str) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / name
    path.write_text(text)
    return path
