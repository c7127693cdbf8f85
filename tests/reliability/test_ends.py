"""Ends the history could not take (service/ends.py): kept in the run's folder, tried
again until it takes them, bounded; a station stopped meanwhile records them at its next
start instead of marking the run interrupted. On SQLite and a real PostgreSQL server,
the history's refusal made by failing every write of the store's engine."""

from __future__ import annotations

import sqlite3
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import event

from stripescan.service import ends
from stripescan.service.ends import END_FILE, End, UnrecordedEnds, record_kept_ends
from stripescan.store import RunState, Store

WHEN = datetime(2026, 12, 25, 9, 30, tzinfo=UTC)
END = End(RunState.FINISHED, {"ended_at": WHEN, "progress": 1.0, "frames": 12, "points": 340,
                              "metrics": {"R_eff": 0.9}, "error": None})


class _Away:
    """Every write fails, as when the server is away (``away`` False: back)."""

    def __init__(self) -> None:
        self.away = True

    def __call__(self, _conn: Any, _cursor: Any, statement: str, *_args: Any) -> None:
        if self.away and statement.lstrip().split(" ", 1)[0].upper() in ("INSERT", "UPDATE"):
            raise sqlite3.OperationalError("the server is away")


@pytest.fixture
def store(tmp_path: Path, history_url: str | None) -> Iterator[Store]:
    s = Store(tmp_path / "line", history_url, station="line-1")
    yield s
    s.close()


def _running(store: Store) -> str:
    rid = store.create(part="sphere", mode="adaptive", controller="linear", exposure_ms=2.0,
                       label=None, config={}).id
    store.transition(rid, RunState.RUNNING)
    return rid


def test_an_end_waits_in_its_folder_and_is_written_when_the_history_is_back(
        store: Store, monkeypatch: pytest.MonkeyPatch) -> None:
    rid = _running(store)
    away = _Away()
    event.listen(store.engine, "before_cursor_execute", away)
    waiting = UnrecordedEnds(store)
    waiting.add(rid, END)
    assert (store.run_dir(rid) / END_FILE).is_file() and waiting.get(rid) == END
    monkeypatch.setattr(ends, "MAX_TRIES", 3)
    for _ in range(3):
        assert waiting.retrying and not waiting.record()
    assert not waiting.retrying and len(waiting) == 1  # bounded: the worker stops trying
    assert store.get(rid).status is RunState.RUNNING  # type: ignore[union-attr]
    away.away = False
    assert waiting.record() and len(waiting) == 0
    row = store.get(rid)
    assert row is not None and (row.status, row.frames, row.points, row.ended_at) == (
        RunState.FINISHED, 12, 340, WHEN)
    assert row.metrics == {"R_eff": 0.9} and not (store.run_dir(rid) / END_FILE).exists()
    event.remove(store.engine, "before_cursor_execute", away)


def test_a_kept_end_is_recorded_at_the_next_start(store: Store) -> None:
    rid, other = _running(store), _running(store)
    away = _Away()
    event.listen(store.engine, "before_cursor_execute", away)
    UnrecordedEnds(store).add(rid, END)  # the station stops before the history is back
    event.remove(store.engine, "before_cursor_execute", away)
    assert record_kept_ends(store) == [rid]
    assert store.mark_interrupted("crash") == [other]  # the one without a kept end
    row = store.get(rid)
    assert row is not None and (row.status, row.frames) == (RunState.FINISHED, 12)
    assert not (store.run_dir(rid) / END_FILE).exists()


@pytest.fixture
def client(tmp_path: Path) -> Iterator[Any]:
    from fastapi.testclient import TestClient
    from tests.api.conftest import make_settings

    from stripescan.api import create_app

    with TestClient(create_app(make_settings(tmp_path / "data"))) as c:
        yield c


def test_a_run_due_while_the_history_is_away_starts_once_it_is_back(
        client: Any, caplog: pytest.LogCaptureFixture) -> None:
    """The worker takes the next queued run while the history refuses every write: the
    run stays queued there and is started when the history takes writes again (before:
    it was dropped from the worker's queue and stayed queued until the next restart)."""
    from tests.api.conftest import LONG, SHORT, start, wait_for, wait_status

    store = client.app.state.manager.store
    first, due = start(client, LONG), start(client, SHORT)
    wait_for(lambda: client.get(f"/api/scans/{first['id']}").json()["frames"] >= 3, 60,
             "the first run's frames")
    away = _Away()
    event.listen(store.engine, "before_cursor_execute", away)
    try:
        assert client.post(f"/api/scans/{first['id']}/abort").status_code == 202
        wait_for(lambda: any(f"scan {due['id']} not started" in r.getMessage()
                             for r in caplog.records), 60, "the worker's try to start it")
        assert client.get(f"/api/scans/{due['id']}").json()["status"] == "queued"
    finally:
        away.away = False
    ended = wait_status(client, due["id"], timeout_s=60)
    assert ended["status"] == "finished" and ended["frames"] == 9
    assert wait_status(client, first["id"])["status"] == "aborted"  # its end written too
    event.remove(store.engine, "before_cursor_execute", away)
