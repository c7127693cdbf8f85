"""docker-compose.yml and the Dockerfile agree with the Settings defaults."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from tests.api.conftest import free_port

from stripescan.settings import Settings

REPO = Path(__file__).resolve().parents[2]
PORT = Settings.model_fields["port"].default
VISER_PORT = Settings.model_fields["viser_port"].default


@pytest.fixture(scope="module")
def service() -> dict[str, Any]:
    compose = yaml.safe_load((REPO / "docker-compose.yml").read_text())
    result: dict[str, Any] = compose["services"]["stripescan"]
    return result


def test_ports_volume_and_environment(service: dict[str, Any]) -> None:
    # One port: the 3D view goes through /viewer; viser listens on loopback only.
    assert service["ports"] == [f"{PORT}:{PORT}"]
    assert any(v.endswith(":/data") for v in service["volumes"])
    env = service["environment"]
    assert env["STRIPESCAN_DATA_DIR"] == "/data"
    assert env["STRIPESCAN_TOKEN"].startswith("${STRIPESCAN_TOKEN")
    command = service["command"]
    assert command[:2] == ["stripescan", "serve"]
    assert command[command.index("--host") + 1] == "0.0.0.0"
    assert command[command.index("--port") + 1] == str(PORT)
    assert command[command.index("--viser-port") + 1] == str(VISER_PORT)


def test_dockerfile_installs_torch_first_and_serves_on_all_interfaces() -> None:
    text = (REPO / "Dockerfile").read_text()
    assert text.startswith("#") and "FROM python:3.11-slim" in text
    assert text.index("torch==2.13.0") < text.index("pip install .")
    assert "pip install -e" not in text  # the wheel carries the UI, model and parts
    assert 'CMD ["stripescan", "serve", "--host", "0.0.0.0"]' in text
    assert "ENV STRIPESCAN_DATA_DIR=/data" in text
    assert "EXPOSE 8000\n" in text and f"EXPOSE {PORT} {VISER_PORT}" not in text
    assert f"http://127.0.0.1:{PORT}/api/health" in text


def test_dockerfile_copies_everything_the_build_reads() -> None:
    """setup.py and MANIFEST.in build the wheel; the three folders become its package data."""
    text = (REPO / "Dockerfile").read_text()
    copied = [line.split()[1:-1] for line in text.splitlines() if line.startswith("COPY ")]
    names = {name for names in copied for name in names}
    assert {"pyproject.toml", "setup.py", "MANIFEST.in", "README.md", "backend", "frontend",
            "models", "sample_parts"} <= names
    setup = (REPO / "setup.py").read_text()
    assert 'SHIPPED = ("frontend", "models", "sample_parts")' in setup


def test_the_healthcheck_command_passes_against_a_live_server(
    service: dict[str, Any], live_server: int
) -> None:
    test = service["healthcheck"]["test"]
    assert test[:3] == ["CMD", "python", "-c"]
    code = test[3]
    assert f"http://127.0.0.1:{PORT}/api/health" in code
    code = code.replace(f":{PORT}/", f":{live_server}/")
    assert subprocess.run([sys.executable, "-c", code], timeout=30).returncode == 0
    dead = code.replace(f":{live_server}/", f":{free_port()}/")
    assert subprocess.run([sys.executable, "-c", dead], timeout=30,
                          capture_output=True).returncode != 0
