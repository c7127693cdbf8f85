"""Revision 0004's announcements of run changes, on a real PostgreSQL server: one per
insert, update and delete of a run row, at commit, in commit order, none for a rollback;
the listener reconnects after its connection is killed; SQLite announces nothing. And the
runs feed's reading of them (service/stations.py): changes taken together, their
event."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import psycopg
import pytest
import sqlalchemy as sa
from tests.pg import PgServer

from stripescan.service.runsfeed import RunsFeed
from stripescan.service.stations import StationsWatch, coalesce, event_of
from stripescan.store import RunState, Store
from stripescan.store.notify import ChangeListener, ListenerLost, RunChange, announces, parse_change
from stripescan.store.tables import runs


def _new(store: Store) -> str:
    return store.create(part="sphere", mode="adaptive", controller="linear", exposure_ms=2.0,
                        label="x", config={"part": "sphere"}).id


def _changes(listener: ChangeListener, n: int, timeout_s: float = 10.0) -> list[RunChange | str]:
    """The next ``n`` notifications (AssertionError when they do not come in time)."""
    got: list[RunChange | str] = []
    deadline = time.monotonic() + timeout_s
    while len(got) < n:
        left = deadline - time.monotonic()
        assert left > 0, f"{len(got)} of {n} notifications in {timeout_s} s: {got}"
        got += listener.wait(left)
    return got


def test_every_change_of_a_run_row_is_announced_at_commit(tmp_path: Path, pg_url: str) -> None:
    line = Store(tmp_path / "line", pg_url, station="line-1")
    listener = ChangeListener(line.engine, name="test-listener")
    try:
        listener.connect()
        rid = _new(line)
        line.transition(rid, RunState.RUNNING)
        line.update(rid, progress=0.5, frames=3)
        line.transition(rid, RunState.FINISHED, frames=9)
        with pytest.raises(RuntimeError), line.engine.begin() as conn:  # rolled back
            conn.execute(sa.update(runs).where(runs.c.id == rid).values(label="never"))
            raise RuntimeError("rollback")
        line.delete(rid)
        got = _changes(listener, 5)
        assert got == [
            RunChange(rid, "line-1", "insert", "queued", None),
            RunChange(rid, "line-1", "update", "running", "queued"),
            RunChange(rid, "line-1", "update", "running", "running"),
            RunChange(rid, "line-1", "update", "finished", "running"),
            RunChange(rid, "line-1", "delete", None, "finished"),
        ]
        assert listener.wait(0.2) == []  # the rollback sent nothing
        kept = _new(line)
        line.transition(kept, RunState.RUNNING)
        row = line.transition(kept, RunState.FINISHED)
        _changes(listener, 3)
        line.announce_files_deleted(row)  # the row unchanged: the store says it
        assert _changes(listener, 1) == [RunChange(kept, "line-1", "files", "finished",
                                                   "finished")]
    finally:
        listener.close()
        line.close()


def test_the_listener_is_woken_and_notices_its_connection_killed(
        tmp_path: Path, pg_url: str, pg: PgServer) -> None:
    line = Store(tmp_path / "line", pg_url, station="line-1")
    listener = ChangeListener(line.engine, name="test-killed")
    try:
        listener.connect()
        woken = threading.Timer(0.1, listener.wake)
        woken.start()
        started = time.monotonic()
        assert listener.wait(30) == []  # the wake, long before 30 s
        assert time.monotonic() - started < 10
        woken.join()
        killed = listener.pid
        with psycopg.connect(pg.dsn(), autocommit=True) as conn:
            conn.execute("SELECT pg_terminate_backend(%s)", (killed,))
        with pytest.raises(ListenerLost):
            for _ in range(100):  # the server's goodbye, then the lost connection
                listener.wait(10)
        listener.connect()
        assert listener.pid not in (None, killed)
        rid = _new(line)
        assert _changes(listener, 1) == [RunChange(rid, "line-1", "insert", "queued", None)]
    finally:
        listener.close()
        line.close()


def test_sqlite_announces_nothing_and_no_thread_starts(tmp_path: Path) -> None:
    store = Store(tmp_path / "solo")
    try:
        assert not announces(store.engine)
        rid = _new(store)
        store.transition(rid, RunState.RUNNING)
        store.announce_files_deleted(store.transition(rid, RunState.FINISHED))  # a no-op
        watch = StationsWatch(store=store, feed=RunsFeed(), public=lambda row: None)  # type: ignore[arg-type,return-value]
        watch.start()
        assert watch.listener is None
        assert not [t for t in threading.enumerate() if t.name == "stripescan-stations"]
        watch.stop()
    finally:
        store.close()


def test_a_payload_that_is_no_change_is_told_apart() -> None:
    assert parse_change('{"id": "a", "station": "s", "op": "update", "status": "running", '
                        '"was": "queued"}') == RunChange("a", "s", "update", "running", "queued")
    for bad in ("", "stop", "[]", '{"id": "a"}', '{"id": "a", "station": "s", "op": "truncate"}'):
        assert parse_change(bad) is None


def test_changes_taken_together_give_each_run_once_with_its_event() -> None:
    def c(rid: str, op: str, status: str | None, was: str | None) -> RunChange:
        return RunChange(rid, "line-1", op, status, was)  # type: ignore[arg-type]

    seen = coalesce([
        c("a", "insert", "queued", None), c("b", "update", "running", "running"),
        c("a", "update", "running", "queued"), c("c", "update", "finished", "running"),
        c("d", "insert", "finished", None), c("b", "update", "finished", "running"),
        c("e", "update", "failed", "running"), c("e", "delete", None, "failed"),
    ])
    assert list(seen) == ["a", "c", "d", "b", "e"]  # the order of each run's latest change
    assert event_of(seen["a"], RunState.RUNNING) == "queued"  # new: the page counts it
    assert event_of(seen["c"], RunState.FINISHED) == "ended"
    assert event_of(seen["d"], RunState.FINISHED) == "imported"
    assert event_of(seen["b"], RunState.FINISHED) == "ended"
    assert seen["e"].deleted
    files = coalesce([c("h", "update", "finished", "running"),
                      c("h", "files", "finished", "finished")])
    assert event_of(files["h"], RunState.FINISHED) == "ended"  # both: its end first
    files = coalesce([c("h", "files", "finished", "finished")])
    assert event_of(files["h"], RunState.FINISHED) == "files_deleted"
    progress = coalesce([c("f", "update", "running", "running")])
    assert event_of(progress["f"], RunState.RUNNING) == "state"
    started = coalesce([c("g", "update", "running", "queued")])
    assert event_of(started["g"], RunState.RUNNING) == "started"


def test_rows_now_reads_many_ids_in_batches(tmp_path: Path, pg_url: str) -> None:
    """A history copied in at once announces thousands of runs together: their rows are
    read a thousand ids a query (PostgreSQL takes at most 65535 parameters a query)."""
    store = Store(tmp_path / "desk", pg_url, station="desk")
    try:
        made = [_new(store) for _ in range(3)]
        asked = [f"{i:032x}" for i in range(70_000)] + made + ["not an id"]
        rows = store.rows_now(asked)
        assert sorted(rows) == sorted(made) and all(rows[i].id == i for i in made)
        assert store.rows_now([]) == {}
    finally:
        store.close()
