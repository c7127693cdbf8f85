"""Small simulated scans the measurement tests share (fixed exposure 1.0 ms, where the
simulated scanner's own height bias is a few micrometres; docs/measure.md gives the
adaptive runs' figures)."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import pytest

from stripescan.measure import Cloud, read_cloud
from stripescan.recording.records import ScanConfig
from stripescan.resources import parts_dir
from stripescan.scan.engine import run_scan

SCAN = {"mode": "fixed", "exposure_ms": 1.0}


def inspection_params() -> dict[str, float]:
    """The inspection part's geometry as its manifest gives it."""
    data = tomllib.loads((parts_dir() / "inspection_block.toml").read_text())
    return dict(data["geometry"]["params"])


def scan_to(out: Path, part: str, start: float, stop: float, step: float) -> tuple[Cloud, Path]:
    """A short headless scan into ``out``: its cloud, read back, and the folder."""
    result = run_scan(ScanConfig(part=part, step_mm=step, start_mm=start, stop_mm=stop,
                                 **SCAN), out_dir=out)  # type: ignore[arg-type]
    assert result.status == "finished"
    return read_cloud(out), out


def placed_part(folder: Path, **pose: float) -> Path:
    """A copy of the inspection part's manifest moved and turned on the stage."""
    text = (parts_dir() / "inspection_block.toml").read_text()
    extra = ", ".join(f"{k} = {v}" for k, v in pose.items())
    text = text.replace('name = "inspection_block"', 'name = "inspection_placed"')
    text = text.replace("slope_deg = 8.0 }", f"slope_deg = 8.0, {extra} }}")
    path = folder / "inspection_placed.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="session")
def inspection_scan(tmp_path_factory: pytest.TempPathFactory) -> tuple[Cloud, Any]:
    return scan_to(tmp_path_factory.mktemp("insp"), "inspection_block", 26.0, 46.0, 0.2)


@pytest.fixture(scope="session")
def placed_scan(tmp_path_factory: pytest.TempPathFactory) -> tuple[Cloud, Any]:
    folder = tmp_path_factory.mktemp("placed")
    part = placed_part(folder, shift_x_mm=2.0, shift_y_mm=2.0, rotate_deg=1.0)
    return scan_to(folder / "run", str(part), 26.0, 46.0, 0.2)
