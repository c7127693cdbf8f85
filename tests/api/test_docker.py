"""docker-compose.yml and the Dockerfile agree with the Settings defaults."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest
import yaml
from tests.api.conftest import free_port

from stripescan.settings import Settings

if TYPE_CHECKING:
    from collections.abc import Iterator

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


def test_dockerfile_installs_serving_only_pinned_and_serves_on_all_interfaces() -> None:
    text = (REPO / "Dockerfile").read_text()
    assert text.startswith("#") and "FROM python:3.11-slim" in text
    installs = [line for line in _instructions(text) if "pip install" in line]
    assert installs == ["RUN pip install -c constraints.txt . && rm -rf /app/*"]
    assert "torch" not in "\n".join(_instructions(text))  # no extras: no torch, Dask, plots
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
    assert "constraints.txt" in names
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


def _instructions(text: str) -> list[str]:
    """The Dockerfile's instructions, continuation lines joined, comments dropped."""
    joined = text.replace("\\\n", " ")
    return [" ".join(line.split()) for line in joined.splitlines()
            if line.strip() and not line.lstrip().startswith("#")]


def test_the_healthcheck_is_kept_and_says_how_with_podman() -> None:
    text = (REPO / "Dockerfile").read_text()
    (check,) = [i for i in _instructions(text) if i.startswith("HEALTHCHECK ")]
    assert f"http://127.0.0.1:{PORT}/api/health" in check
    comment = text[:text.index("\nHEALTHCHECK ")].rsplit("\n\n", 1)[-1]
    assert "--format docker" in comment and "podman" in comment


def _pins() -> dict[str, str]:
    lines = (REPO / "constraints.txt").read_text().splitlines()
    pins = dict(line.split("==") for line in lines if line and not line.startswith("#"))
    assert all(line.startswith("#") or "==" in line for line in lines if line)
    return pins


def test_constraints_pin_the_runtime_dependencies_and_no_extra() -> None:
    """Every runtime requirement pinned within pyproject's range; none of the extras'."""
    import tomllib

    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    pins = _pins()
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    for line in project["dependencies"]:
        req = Requirement(line)
        name = canonicalize_name(req.name)
        assert name in pins, f"{name} is not pinned: rerun examples/constraints.py"
        assert req.specifier.contains(pins[name]), (name, pins[name], str(req.specifier))
    extras = [Requirement(r) for name, reqs in project["optional-dependencies"].items()
              if name != "dev" for r in reqs]
    assert {canonicalize_name(r.name) for r in extras} == {"torch", "dask", "matplotlib",
                                                            "pygobject"}
    for name in ("torch", "sympy", "dask", "distributed", "matplotlib", "pygobject"):
        assert name not in pins
    assert list(pins) == sorted(pins)


def test_constraints_match_this_venvs_runtime_resolution() -> None:
    """examples/constraints.py, run here, writes the committed file (else rerun it)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("constraints", REPO / "examples" /
                                                  "constraints.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    text = module.constraints_text(module.runtime_requirements())
    assert set(_pins()) == {line.split("==")[0] for line in text.splitlines()
                            if not line.startswith("#")}


def test_dockerignore_keeps_the_checkout_out_of_the_context() -> None:
    patterns = {line.strip().rstrip("/") for line in
                (REPO / ".dockerignore").read_text().splitlines()
                if line.strip() and not line.startswith("#")}
    assert {".venv", ".git", ".pytest_cache", ".mypy_cache", ".ruff_cache", "data",
            "test-artifacts", "build", "dist", "**/__pycache__"} <= patterns
    copied = {name for line in _instructions((REPO / "Dockerfile").read_text())
              if line.startswith("COPY ") for name in line.split()[1:-1]}
    assert not copied & patterns  # nothing the image needs is left out


def test_compose_passes_hosts_and_token_from_the_environment(
        service: dict[str, Any], monkeypatch: pytest.MonkeyPatch) -> None:
    env = service["environment"]
    assert env["STRIPESCAN_TOKEN"].startswith("${STRIPESCAN_TOKEN:?")
    assert env["STRIPESCAN_ALLOWED_HOSTS"] == "${STRIPESCAN_ALLOWED_HOSTS:-[]}"
    for key in [k for k in os.environ if k.startswith("STRIPESCAN_")]:
        monkeypatch.delenv(key)
    monkeypatch.setenv("STRIPESCAN_ALLOWED_HOSTS", "[]")  # compose's default
    assert Settings().allowed_hosts == []
    monkeypatch.setenv("STRIPESCAN_ALLOWED_HOSTS", '["scanner.lab"]')  # the comment's example
    assert Settings().allowed_hosts == ["scanner.lab"]


def _uncommented(text: str, keys: tuple[str, ...]) -> Iterator[str]:
    """``text`` with the commented block of each of ``keys`` (a ``# key:`` line at the
    service's indent and the ``#   - item`` lines under it) turned into YAML."""
    inside = False
    for line in text.splitlines():
        body = line.removeprefix("    # ")
        if line.startswith("    # ") and body.rstrip(":") in keys:
            inside = True
            yield "    " + body
        elif inside and line.startswith("    #   - "):
            yield "    " + body
        else:
            inside = False
            yield line


def test_compose_shows_the_devices_and_groups_of_a_real_rig(service: dict[str, Any]) -> None:
    assert "devices" not in service and "group_add" not in service  # commented: simulator
    text = (REPO / "docker-compose.yml").read_text()
    real = yaml.safe_load("\n".join(_uncommented(text, ("devices", "group_add"))))
    rig = real["services"]["stripescan"]
    assert rig["devices"] == ["/dev/video0:/dev/video0", "/dev/ttyUSB0:/dev/ttyUSB0"]
    assert rig["group_add"] == ["video", "dialout"]
    # The commented settings beside them are Settings fields, with the devices' values.
    names = {line.split(":")[0].strip("# ").removeprefix("STRIPESCAN_").lower(): line
             for line in text.splitlines() if line.startswith("      # STRIPESCAN_")}
    assert set(names) == {"rig", "camera_device", "serial_port", "calibration_path",
                          "database_url", "station"}  # and a shared history's (issue 27)
    assert set(names) <= set(Settings.model_fields)
    assert "v4l2_grbl" in names["rig"] and "/dev/video0" in names["camera_device"]
    assert "/dev/ttyUSB0" in names["serial_port"]
    assert "postgresql+psycopg://" in names["database_url"]
