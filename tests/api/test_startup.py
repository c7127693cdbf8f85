"""What ``stripescan serve`` prints first: the operator's URL, not viser's internal port."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from tests.api.conftest import free_port

REPO = Path(__file__).resolve().parents[2]


def test_serve_starts_with_the_operator_url_and_no_viser_banner(tmp_path: Path) -> None:
    port, viser_port = free_port(), free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("STRIPESCAN_")}
    proc = subprocess.Popen(
        [sys.executable, "-m", "stripescan", "serve", "--port", str(port), "--viser-port",
         str(viser_port), "--data-dir", str(tmp_path / "data")],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    try:
        assert proc.stdout is not None
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line.rstrip("\n"))
            if "Application startup complete" in line:
                break
    finally:
        proc.send_signal(signal.SIGTERM)
        rest, _ = proc.communicate(timeout=60)
    output = lines + rest.splitlines()
    assert lines and lines[0] == f"stripescan workstation: open http://127.0.0.1:{port}/ in a browser"
    assert any("Application startup complete" in line for line in lines), output
    # viser's box (its own HTTP and websocket URLs) is not shown to the operator
    assert not any(str(viser_port) in line for line in output), output
    assert not any("╭" in line or "Websocket" in line for line in output), output
