"""The stripe examples run and write their documents (quick settings, into a temp dir)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("script", "extra", "outputs"),
    [
        ("table1.py", ["--quick"], ["table1.md", "fig10_widths.png", "fig11_interval.png"]),
        ("table2.py", [], ["table2.md", "fig12_centres.png"]),
        ("real_images.py", ["--images", str(ROOT / "tests/data/real_stripes")],
         ["real_images.md", "real_overlay_fabscan.png", "real_overlay_3dss.png"]),
    ],
)
def test_example_writes_its_documents(tmp_path: Path, script: str, extra: list[str],
                                      outputs: list[str]) -> None:
    cmd = [sys.executable, str(ROOT / "examples" / script), "--out", str(tmp_path), *extra]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    for name in outputs:
        assert (tmp_path / name).stat().st_size > 0, name
