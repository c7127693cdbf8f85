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
from stripescan.measure.repeat import (
    TIE,
    contenders,
    markdown,
    most_repeatable,
    smaller_spread,
    spreads,
    verdict,
)


def rows(label: str, values: list[float]) -> list[dict[str, object]]:
    return [{"part": "p", "label": label, "values": {"t.step_mm": v, "t.angle_deg": 1.0 + v}}
            for v in values]


def test_spreads_their_intervals_and_the_verdict() -> None:
    """Three seeds a label: the std's 95 % chi-square interval is 0.5207 s .. 6.2847 s
    (2 degrees of freedom), and one label is more repeatable than another only where the
    variances' ratio passes F(0.975; 2, 2) = 39, a ratio of stds above 6.245."""
    a, b, c = [1.0, 1.0005, 0.9995], [1.0, 1.01, 0.99], [1.0, 1.002, 0.998]
    found = spreads(rows("a", a) + rows("b", b))
    by = {(s.label, s.value): s for s in found}
    sa = by["a", "t.step_mm"]
    assert sa.std == pytest.approx(np.std(a, ddof=1))
    assert (sa.low, sa.high) == pytest.approx((0.52065 * sa.std, 6.28466 * sa.std), rel=1e-4)
    assert by["b", "t.step_mm"].range == pytest.approx(0.02)
    assert sa.n == 3 and sa.mean == pytest.approx(1.0)
    assert most_repeatable(found) == {"p/t.step_mm": "a", "p/t.angle_deg": "a"}  # 20x
    assert verdict(found) == "a"
    text = markdown(found, seeds=3)
    assert "| t.step_mm | 0.50 [0.26, 3.14], 1.00 um | 10.00 [5.21, 62.85], 20.00 um | a |" in text
    assert text.rstrip().endswith("**a**; values won: a 2, of 2.")
    near = spreads(rows("c", c) + rows("b", b))  # stds 5x apart: within the intervals
    assert set(most_repeatable(near).values()) == {TIE} and verdict(near) is None
    assert contenders(near)["p/t.step_mm"] == ["c", "b"]
    assert "| tie (c, b) |" in markdown(near, seeds=3)
    three = spreads(rows("a", a) + rows("c", c) + rows("b", b))  # a beats b, not c
    assert contenders(three)["p/t.step_mm"] == ["a", "c"]
    assert most_repeatable(three)["p/t.step_mm"] == TIE


def test_identical_runs_are_a_tie() -> None:
    found = spreads(rows("a", [1.0, 1.01]) + rows("b", [1.0, 1.01]))
    assert set(most_repeatable(found).values()) == {TIE}
    assert verdict(found) is None
    assert markdown(found, seeds=2).rstrip().endswith(
        "no label (no value separates the labels); values won: none, of 2.")
    assert not smaller_spread(found[0], found[0])


def test_one_seed_gives_no_spread_and_no_verdict() -> None:
    found = spreads(rows("a", [1.0]) + rows("b", [1.0, 1.5, 2.0]))
    by = {(s.label, s.value): s for s in found}
    assert np.isnan(by["a", "t.step_mm"].std) and np.isnan(by["a", "t.step_mm"].high)
    assert most_repeatable(found) == {"p/t.step_mm": TIE, "p/t.angle_deg": TIE}
    assert "| t.step_mm | n = 1 |" in markdown(found, seeds=1)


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


def test_a_study_measures_a_folder_of_jobs_each_on_its_part(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`--job FOLDER`: every *.json job of it, each measured on its own part's scans; a
    folder without a job, or with two jobs of one part, is refused (exit 2)."""
    pytest.importorskip("distributed")
    jobs = tmp_path / "jobs"
    jobs.mkdir()
    pink = {**JOB, "name": "pink", "part": "plate_pink_resin"}
    (jobs / "a.json").write_text(json.dumps(JOB))
    (jobs / "b.json").write_text(json.dumps(pink))
    out = tmp_path / "study"
    args = ["study", "--parts", "plate_matt_ceramic,plate_pink_resin", "--runs", "Ta",
            "--seeds", "2", "--workers", "1", "--start-mm", "10", "--stop-mm", "11.5",
            "--step-mm", "0.5"]
    assert cli.main([*args, "--out", str(out), "--job", str(jobs)]) == 0
    with open(out / "repeatability.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert [(r["part"], r["seed"]) for r in table] == [
        ("plate_matt_ceramic", "0"), ("plate_matt_ceramic", "1"),
        ("plate_pink_resin", "0"), ("plate_pink_resin", "1")]
    for r, job in zip(table, (JOB, JOB, pink, pink), strict=True):
        folder = out / "runs" / r["variant"] / r["part"] / "Ta" / f"seed{r['seed']}"
        again = run_job(parse_job(job), read_cloud(folder))
        assert float(r["plate.height_mm"]) == pytest.approx(again["tools"][0]["values"]["height_mm"])
    text = (out / "repeatability.md").read_text()
    assert "### plate_matt_ceramic (2 seeds)" in text and "### plate_pink_resin (2 seeds)" in text
    (jobs / "c.json").write_text(json.dumps({**pink, "name": "pink2"}))
    capsys.readouterr()
    assert cli.main([*args, "--out", str(tmp_path / "s2"), "--job", str(jobs)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"stripescan study: error: --job {jobs}: more than one job inspects plate_pink_resin")
    empty = tmp_path / "empty"
    empty.mkdir()
    assert cli.main([*args, "--out", str(tmp_path / "s3"), "--job", str(empty)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"stripescan study: error: --job {empty}: the folder holds no *.json job")
