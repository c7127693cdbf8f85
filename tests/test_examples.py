"""The scripts in examples/ that make the docs' figures keep working."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.py"))


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_starts_and_explains_itself(script: Path) -> None:
    out = subprocess.run([sys.executable, str(script), "--help"], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("usage:")


def test_table1_runs_end_to_end_on_a_quick_setting(tmp_path: Path) -> None:
    script = next(p for p in EXAMPLES if p.stem == "table1")
    out = subprocess.run([sys.executable, str(script), "--quick", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    text = (tmp_path / "table1.md").read_text()
    assert "| ASW GF (px) |" in text and "| ASW BPNN (px) |" in text
    assert (tmp_path / "fig10_widths.png").stat().st_size > 1000


@pytest.mark.slow
def test_results_runs_its_study_end_to_end_on_a_quick_setting(tmp_path: Path) -> None:
    """examples/results.py --quick: the study runner on a 2-worker LocalCluster, every run
    label on the four parts, 2 seeds; its table has a row per part and label."""
    from stripescan.scan.study import known_labels

    script = next(p for p in EXAMPLES if p.stem == "results")
    out = subprocess.run([sys.executable, str(script), "--quick", "--seeds", "2",
                          "--out", str(tmp_path / "docs"), "--runs", str(tmp_path / "runs")],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    text = (tmp_path / "docs" / "results.md").read_text()
    for part in ("aluminum_stamped", "mickey_mouse", "brown_convex", "pink_concave"):
        assert f"| {part} | Ta | 2 |" in text and f"| {part} | adaptive | 2 |" in text
    with open(tmp_path / "runs" / "study.csv", newline="") as fh:
        lines = fh.read().splitlines()
    assert len(lines) == 1 + 4 * len(known_labels()) * 2  # header, parts x labels x seeds
