"""Calibration manifests are bounded before work starts (issue 21, finding 2): a small
manifest naming one real image 3,000 times took 18 GB; now it is refused at once (422,
exit 2), the cost of views that share an image is that of the image, and 100 distinct
real views calibrate within 1 GB. Costs are measured in child processes (their own CPU
time and peak RSS, VmHWM)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import cv2
import httpx
import numpy as np
import pytest
from tests.api.conftest import make_settings
from tests.reliability.conftest import REPO, serving

from stripescan.api import create_app
from stripescan.calibrate import CalibrationError, run_calibration
from stripescan.calibrate.manifest import MAX_VIEWS
from stripescan.cli import main

REAL = REPO / "tests" / "data" / "real_calibration"
PATTERN = {"columns": 11, "rows": 6, "square_mm": 13.0}


def manifest(folder: Path, boards: list[str]) -> Path:
    path = folder / "manifest.json"
    path.write_text(json.dumps({"pattern": PATTERN, "views": [{"board": b} for b in boards]}))
    return path


def one_image(folder: Path, views: int) -> Path:
    (folder / "frame0.jpg").write_bytes((REAL / "frame0.jpg").read_bytes())
    return manifest(folder, ["frame0.jpg"] * views)


_CHILD = """
import json, sys, time
from pathlib import Path
from stripescan.calibrate import CalibrationError, run_calibration
start = time.process_time()
try:
    result, error = run_calibration(sys.argv[1]), None
except CalibrationError as exc:
    result, error = None, str(exc)
cpu_s = time.process_time() - start
peak = int(Path("/proc/self/status").read_text().split("VmHWM:")[1].split()[0]) / 1024
print(json.dumps({"error": error, "cpu_s": cpu_s, "peak_mb": peak,
                  "views_used": None if result is None else sum(v.used for v in result.views)}))
"""


def calibrate_in_child(path: Path) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": str(REPO / "backend")}
    done = subprocess.run([sys.executable, "-c", _CHILD, str(path)], env=env, cwd=REPO,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def test_3000_views_of_one_image_are_refused_at_once(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    path = one_image(tmp_path, 3000)
    assert path.stat().st_size < 100_000
    start = time.process_time()
    with pytest.raises(CalibrationError) as info:
        run_calibration(path)
    assert time.process_time() - start < 1.0
    assert str(info.value) == (f"manifest.json: 3000 views: at most {MAX_VIEWS} accepted (a "
                               "calibration needs 10 to 40)")
    code = main(["calibrate", str(path), "--out", str(tmp_path / "cal.json")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "3000 views: at most" in err
    assert not (tmp_path / "cal.json").exists()


def test_the_api_refuses_3000_views_with_a_422_at_once(tmp_path: Path) -> None:
    settings = make_settings(tmp_path / "data")
    views = json.dumps({"pattern": PATTERN, "views": [{"board": "frame0.jpg"}] * 3000})
    files = [("manifest", ("manifest.json", views.encode(), "application/json")),
             ("images", ("frame0.jpg", (REAL / "frame0.jpg").read_bytes(), "image/jpeg"))]
    with serving(create_app(settings)) as url, httpx.Client(base_url=url, timeout=60) as http:
        start = time.perf_counter()
        r = http.post("/api/calibrations", files=files)
        elapsed_s = time.perf_counter() - start
        listed = http.get("/api/calibrations").json()
    assert r.status_code == 422, r.text
    assert r.json()["detail"].startswith("manifest: manifest.json: 3000 views: at most")
    assert elapsed_s < 1.0
    assert listed["count"] == 0  # nothing kept


def test_views_of_one_image_cost_the_image_not_the_views(tmp_path: Path) -> None:
    """Before: each view re-read and re-searched its image and the joint fit grew with
    the views (100 views 7.4 s CPU; 400 views 29 s, 0.49 GB)."""
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    few = calibrate_in_child(one_image(tmp_path / "a", 10))
    many = calibrate_in_child(one_image(tmp_path / "b", MAX_VIEWS))
    assert few["error"] == many["error"] or many["error"] is not None
    assert many["cpu_s"] < 2 * few["cpu_s"] + 0.5, (few, many)
    assert many["peak_mb"] < 400, many


def test_100_distinct_real_views_calibrate_within_1_gb(tmp_path: Path) -> None:
    frames = sorted(REAL.glob("frame*.jpg"))
    names = []
    for i in range(100):  # each a distinct file: one pixel changed
        image = cv2.imread(str(frames[i % len(frames)]))
        image[0, i] = np.bitwise_xor(image[0, i], 1)
        names.append(f"view{i}.png")
        assert cv2.imwrite(str(tmp_path / names[-1]), image)
    got = calibrate_in_child(manifest(tmp_path, names))
    assert got["error"] is None, got
    assert got["views_used"] >= 16, got
    assert got["peak_mb"] < 1024, got
