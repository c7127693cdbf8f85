"""A writer killed between its write and its rename: the old file stays whole, and the
next workstation start sweeps the temporary it left (stripescan.atomic)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from tests.api.conftest import make_settings

from stripescan import atomic
from stripescan.api import create_app
from stripescan.geometry import read_ply_points, write_ply_points

REPO = Path(__file__).resolve().parents[2]
RUN = "b" * 32

HOOK = """
import os, sys, threading
def between(src, dst):  # the write is done and fsynced: stop before the rename
    print(src, flush=True)
    threading.Event().wait()
os.replace = between
"""
WRITERS = {
    # The last-frame picture, whose fixed temporary name the old sweep missed.
    "preview": (f"runs/{RUN}/preview.png",
                "from stripescan.service.last_preview import atomic;"
                "atomic.write_bytes(sys.argv[1], b'new picture' * 1000)"),
    # A cloud through geometry's PLY writer.
    "cloud": (f"runs/{RUN}/cloud.ply",
              "import numpy as np; from stripescan.geometry import write_ply_points;"
              "write_ply_points(sys.argv[1], np.ones((500, 3)))"),
    # The calibrations' active.json, through their JSON writer.
    "calibration": ("calibrations/active.json",
                    "from pathlib import Path; from stripescan.service.calibrations import "
                    "write_json; write_json(Path(sys.argv[1]), {'id': 'c' * 32})"),
    # The data directory's retention.json.
    "retention": ("retention.json",
                  "from stripescan import atomic;"
                  "atomic.write_json(sys.argv[1], {'keep_runs': 1, 'keep_gb': None})"),
}


def _old(path: Path) -> bytes:
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".ply":
        write_ply_points(path, np.zeros((3, 3)))
    else:
        path.write_bytes(b'{"old": true}\n')
    return path.read_bytes()


def _killed_between_write_and_rename(code: str, target: Path) -> Path:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        p for p in (str(REPO / "backend"), os.environ.get("PYTHONPATH")) if p)}
    proc = subprocess.Popen([sys.executable, "-c", HOOK + code, str(target)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()  # printed at the hook; EOF if the writer failed
        assert line, proc.communicate(timeout=30)[1]
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    return Path(line.strip())


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_a_killed_writer_leaves_the_old_file_and_the_next_start_its_temporary(
        tmp_path: Path, writer: str) -> None:
    data_dir = tmp_path / "data"
    rel, code = WRITERS[writer]
    target = data_dir / rel
    old = _old(target)
    temp = _killed_between_write_and_rename(code, target)

    assert temp.parent == target.parent and atomic.is_temp_name(temp.name)
    assert temp.name.startswith(f".{target.name}.")
    assert temp.stat().st_size > 0  # the new bytes were written, only the rename is missing
    assert target.read_bytes() == old
    if target.suffix == ".ply":
        assert read_ply_points(target)[0].shape == (3, 3)

    with TestClient(create_app(make_settings(data_dir))) as client:
        assert client.get("/api/health").status_code == 200
    assert not temp.exists()
    assert target.read_bytes() == old
    left = [p for p in data_dir.rglob("*") if atomic.is_temp_name(p.name)]
    assert left == []
