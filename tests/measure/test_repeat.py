"""Repeatability of a job over seeds (`stripescan study --job`): the spreads, the
verdict, and the study measuring its kept scans."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from stripescan import cli
from stripescan.measure import parse_job, read_cloud, run_job
from stripescan.measure.repeat import TIE, markdown, most_repeatable, spreads, verdict


def rows(label: str, values: list[float]) -> list[dict[str, object]]:
    return [{"part": "p", "label": label, "values": {"t.step_mm": v, "t.angle_deg": 1.0 + v}}
            for v in values]


def test_spreads_and_the_verdict() -> None:
    found = spreads(rows("a", [1.0, 1.002, 0.998]) + rows("b", [1.0, 1.01, 0.99]))
    by = {(s.label, s.value): s for s in found}
    assert by["a", "t.step_mm"].std == pytest.approx(np.std([1.0, 1.002, 0.998], ddof=1))
    assert by["b", "t.step_mm"].range == pytest.approx(0.02)
    assert by["a", "t.step_mm"].n == 3 and by["a", "t.step_mm"].mean == pytest.approx(1.0)
    assert most_repeatable(found) == {"p/t.step_mm": "a", "p/t.angle_deg": "a"}
    assert verdict(found) == "a"
    text = markdown(found, seeds=3)
    assert "| t.step_mm | 2.00, 4.00 um | 10.00, 20.00 um | a |" in text
    assert text.rstrip().endswith("**a**.")


def test_identical_runs_are_a_tie() -> None:
    found = spreads(rows("a", [1.0, 1.01]) + rows("b", [1.0, 1.01]))
    assert set(most_repeatable(found).values()) == {TIE}
    assert verdict(found) is None
    assert "no label (tied, or no spread)" in markdown(found, seeds=2)


JOB = {"name": "plate", "part": "plate_matt_ceramic", "tools": [
    {"name": "plate", "type": "height", "region": {"x_mm": [-30.0, 30.0], "y_mm": [10.0, 11.5]}},
    {"name": "flat", "type": "flatness", "region": {"x_mm": [-30.0, 30.0], "y_mm": [10.0, 11.5]}}]}


def test_a_study_measures_its_job_on_every_scan(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    job = tmp_path / "job.json"
    job.write_text(json.dumps(JOB))
    out = tmp_path / "study"
    assert cli.main(["study", "--parts", "plate_matt_ceramic", "--runs", "Ta,adaptive",
                     "--seeds", "2", "--workers", "2", "--out", str(out), "--start-mm", "10",
                     "--stop-mm", "11.5", "--step-mm", "0.5", "--job", str(job)]) == 0
    with open(out / "repeatability.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert [(r["label"], r["seed"]) for r in table] == [
        ("Ta", "0"), ("Ta", "1"), ("adaptive", "0"), ("adaptive", "1")]
    for r in table:  # each row is the job measured on that kept scan
        folder = out / "runs" / r["variant"] / "plate_matt_ceramic" / r["label"] / f"seed{r['seed']}"
        again = run_job(parse_job(JOB), read_cloud(folder))
        assert float(r["plate.height_mm"]) == pytest.approx(again["tools"][0]["values"]["height_mm"])
        assert r["error"] == ""
    text = (out / "repeatability.md").read_text()
    assert "### plate_matt_ceramic (2 seeds)" in text and "| plate.height_mm |" in text
    assert json.loads((out / "study.json").read_text())["files"][-2:] == [
        "repeatability.csv", "repeatability.md"]
    assert cli.main(["study", "--parts", "pink_concave", "--runs", "Ta", "--seeds", "1",
                     "--out", str(tmp_path / "s2"), "--job", str(job)]) == 2
