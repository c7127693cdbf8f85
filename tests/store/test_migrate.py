"""Acceptance 2 of issue 27: a history made by the store before SQLAlchemy
(tests/data/history_v0, made at fac32bf), upgraded by ``stripescan db upgrade`` and
copied into a real PostgreSQL server by ``stripescan db copy --to``: the same runs,
metrics, recipes, jobs and verdicts, row by row, as that store read from it."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path
from typing import Any

import pytest
import sqlalchemy as sa

from stripescan.cli import main
from stripescan.store import Store
from stripescan.store.engine import open_engine, sqlite_url
from stripescan.store.migrate import current, head
from stripescan.store.tables import HISTORY

V0 = Path(__file__).resolve().parents[1] / "data" / "history_v0"
STATION = "station-a"


def _plain(obj: Any) -> dict[str, Any]:
    d = dataclasses.asdict(obj)
    return {k: (v.isoformat() if hasattr(v, "isoformat") else v) for k, v in d.items()}


def _as_read(store: Store) -> dict[str, Any]:
    """What a store reads from its history, as tests/data/history_v0/dump.py wrote it."""
    runs, _ = store.list_runs(limit=1000)
    jobs = store.jobs.list_jobs()
    return {"runs": [_plain(r) for r in runs], "recipes": [_plain(r) for r in store.recipes.list()],
            "jobs": [_plain(j) for j in jobs],
            "job_runs": [_plain(r) for j in jobs for r in store.jobs.runs(j.id)],
            "verdicts": [list(v) for v in store.jobs.verdicts()]}


def _expected() -> dict[str, Any]:
    """as_read.json, each run naming the station that upgraded the history."""
    expected = json.loads((V0 / "as_read.json").read_text(encoding="utf-8"))
    for run in expected["runs"]:
        run["station"] = STATION
    return expected


def _table_rows(engine: sa.Engine) -> dict[str, list[dict[str, Any]]]:
    """Every row of every table, by primary key."""
    with engine.connect() as conn:
        return {t.name: [dict(r._mapping) for r in conn.execute(
            sa.select(t).order_by(*t.primary_key.columns))] for t in HISTORY}


@pytest.fixture
def v0_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("STRIPESCAN_STATION", STATION)
    monkeypatch.delenv("STRIPESCAN_DATABASE_URL", raising=False)
    data = tmp_path / "station-a"
    data.mkdir()
    shutil.copy(V0 / "stripescan.db", data / "stripescan.db")
    return data


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> dict[str, Any]:
    assert main(["db", *argv, "--json"]) == 0
    return dict(json.loads(capsys.readouterr().out))


def test_the_fixture_is_a_history_before_alembic(v0_dir: Path) -> None:
    engine = open_engine(sqlite_url(v0_dir))
    try:
        assert current(engine) is None
        assert "station" not in {c["name"] for c in sa.inspect(engine).get_columns("runs")}
    finally:
        engine.dispose()


def test_upgrade_keeps_every_row(v0_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    done = _cli(capsys, "upgrade", "--data-dir", str(v0_dir))
    assert done["revision"] == head() == "0004"
    assert done["rows"] == {"runs": 13, "recipes": 3, "jobs": 2, "job_runs": 3, "calibrations": 0}
    store = Store(v0_dir, station=STATION)
    try:
        assert _as_read(store) == _expected()
    finally:
        store.close()
    assert _cli(capsys, "upgrade", "--data-dir", str(v0_dir))["rows"] == done["rows"]  # again: no-op


def test_upgraded_and_copied_into_postgresql_row_by_row(
        v0_dir: Path, pg_url: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _cli(capsys, "upgrade", "--data-dir", str(v0_dir))
    copied = _cli(capsys, "copy", "--to", pg_url, "--data-dir", str(v0_dir))
    assert copied["tables"] == {"runs": {"copied": 13, "present": 0},
                                "recipes": {"copied": 3, "present": 0},
                                "jobs": {"copied": 2, "present": 0},
                                "job_runs": {"copied": 3, "present": 0},
                                "calibrations": {"copied": 0, "present": 0}}
    source, target = open_engine(sqlite_url(v0_dir)), open_engine(pg_url)
    try:
        assert current(target) == head()
        assert _table_rows(target) == _table_rows(source)  # every column of every row
    finally:
        source.dispose()
        target.dispose()
    shared = Store(tmp_path / "desk", pg_url, station="desk")
    try:
        assert _as_read(shared) == _expected()  # what another station of the lab reads
    finally:
        shared.close()
    again = _cli(capsys, "copy", "--to", pg_url, "--data-dir", str(v0_dir))
    assert {t: c["copied"] for t, c in again["tables"].items()} == dict.fromkeys(
        ("runs", "recipes", "jobs", "job_runs", "calibrations"), 0)


def test_copy_of_a_history_not_yet_upgraded_upgrades_it_first(
        v0_dir: Path, pg_url: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _cli(capsys, "copy", "--to", pg_url, "--data-dir", str(v0_dir))
    shared = Store(tmp_path / "desk", pg_url, station="desk")
    try:
        assert _as_read(shared) == _expected()
    finally:
        shared.close()


def test_a_bad_url_is_one_line(v0_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["db", "copy", "--to", "mysql://lab/history", "--data-dir", str(v0_dir)]) == 2
    assert capsys.readouterr().err == (
        "stripescan db: error: mysql://lab/history: not an SQLite or postgresql+psycopg:// URL\n")
