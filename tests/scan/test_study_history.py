"""``stripescan study --history``: the scans of a study on Dask recorded as runs of a
lab's shared history (a real PostgreSQL server), with the numbers of its study.csv."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from tests.scan.test_study import TINY, _same

from stripescan import cli
from stripescan.store import RunState, Store


def test_a_study_records_its_scans_in_the_shared_history(
        tmp_path: Path, pg_url: str, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("STRIPESCAN_DATABASE_URL", pg_url)
    monkeypatch.setenv("STRIPESCAN_STATION", "cluster")
    out = tmp_path / "study"
    assert cli.main(["study", "--parts", "plate_matt_ceramic", "--runs", "Ta,adaptive",
                     "--seeds", "1", "--workers", "1", "--out", str(out), "--history",
                     "--json", *TINY]) == 0
    recorded = json.loads(capsys.readouterr().out)["history"]
    assert recorded["station"] == "cluster" and len(recorded["runs"]) == 2
    with open(out / "study.csv", newline="") as fh:
        rows = {r["label"]: r for r in csv.DictReader(fh)}
    desk = Store(tmp_path / "desk", pg_url, station="desk")
    try:
        runs, count = desk.list_runs()
        assert count == 2 and {r.id for r in runs} == set(recorded["runs"])
        for run in runs:
            study = run.config["study"]
            row = rows[study["label"]]
            assert (run.station, run.status, run.part, run.mode) == (
                "cluster", RunState.FINISHED, "plate_matt_ceramic", row["mode"])
            assert study["id"] == recorded["study_id"] and study["seed"] == 0
            assert run.label == f"study {study['label']} seed 0"
            for key in ("R_eff", "R_in", "points", "truth_rmse_mm"):
                assert _same(row[key], run.metrics[key]), key
            assert run.points == int(float(row["points"])) > 0
            assert desk.files(run.id) == []
    finally:
        desk.close()
