"""The run store: the transition table, id checks, WAL, threads; on SQLite and on a real
PostgreSQL server (``history_url``, tests/conftest.py)."""

from __future__ import annotations

import sqlite3
import threading
from pathlib import Path

import pytest

from stripescan.store import (
    ACTIVE,
    FINAL,
    TRANSITIONS,
    RunState,
    Store,
    TransitionError,
    check_transition,
    is_run_id,
    new_run_id,
    read_csv_rows,
    to_jsonable,
)


@pytest.fixture
def store(tmp_path: Path, history_url: str | None):  # type: ignore[no-untyped-def]
    s = Store(tmp_path, history_url)
    yield s
    s.close()


def _new(store: Store) -> str:
    return store.create(part="sphere", mode="adaptive", controller="linear", exposure_ms=2.0,
                        label="x", config={"part": "sphere"}).id


def test_the_named_sets_split_the_states() -> None:
    assert ACTIVE | FINAL == set(RunState) and not ACTIVE & FINAL
    for state in FINAL:
        assert TRANSITIONS[state] == frozenset()
    assert RunState.RUNNING in TRANSITIONS[RunState.QUEUED]
    assert RunState.FINISHED not in TRANSITIONS[RunState.QUEUED]


@pytest.mark.parametrize("current", list(RunState))
@pytest.mark.parametrize("new", list(RunState))
def test_check_transition_follows_the_table(current: RunState, new: RunState) -> None:
    if new in TRANSITIONS[current]:
        check_transition("r", current, new)
    else:
        with pytest.raises(TransitionError, match=f"scan r is {current.value}: it cannot "
                                                  f"become {new.value}"):
            check_transition("r", current, new)


def test_transition_is_checked_and_atomic(store: Store) -> None:
    rid = _new(store)
    row = store.transition(rid, RunState.RUNNING, progress=0.5)
    assert (row.status, row.progress) == (RunState.RUNNING, 0.5)
    store.transition(rid, RunState.FINISHED, metrics={"R_eff": float("nan"), "n": 3})
    assert store.get(rid).metrics == {"R_eff": None, "n": 3}  # type: ignore[union-attr]
    with pytest.raises(TransitionError):
        store.transition(rid, RunState.RUNNING)
    with pytest.raises(KeyError):
        store.transition(new_run_id(), RunState.RUNNING)
    with pytest.raises(ValueError, match="cannot update status"):
        store.update(rid, status="queued")


def test_only_run_ids_reach_the_database_or_the_disk(store: Store) -> None:
    assert is_run_id(new_run_id())
    for bad in ("", "..", "../../etc/passwd", "A" * 32, "0" * 33, "0" * 31, "0" * 31 + "/"):
        assert not is_run_id(bad)
        assert store.get(bad) is None
        assert store.file_path(bad, "cloud.ply") is None
        with pytest.raises(KeyError):
            store.run_dir(bad)
    rid = _new(store)
    (store.run_dir(rid) / "secret.txt").write_text("x")
    assert store.file_path(rid, "secret.txt") is None
    assert store.files(rid) == []


def test_wal_mode(tmp_path: Path) -> None:
    Store(tmp_path).close()
    db = sqlite3.connect(tmp_path / "stripescan.db")
    assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    db.close()


def test_threads_may_write_at_once(store: Store) -> None:
    ids = [_new(store) for _ in range(4)]

    def work(rid: str) -> None:
        for i in range(50):
            store.update(rid, frames=i + 1, points=i)

    threads = [threading.Thread(target=work, args=(rid,)) for rid in ids]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert {store.get(rid).frames for rid in ids} == {50}  # type: ignore[union-attr]


def test_delete_refuses_active_runs(store: Store) -> None:
    rid = _new(store)
    with pytest.raises(TransitionError, match="is queued: abort it before deleting"):
        store.delete(rid)
    store.transition(rid, RunState.ABORTED)
    store.delete(rid)
    assert store.get(rid) is None and not store.run_dir(rid).exists()


def _ended_with_files(store: Store) -> str:
    rid = _new(store)
    store.transition(rid, RunState.ABORTED)
    (store.run_dir(rid) / "frames").mkdir()
    (store.run_dir(rid) / "frames" / "000000.png").write_bytes(b"x" * 5000)
    (store.run_dir(rid) / "cloud.ply").write_bytes(b"ply")
    return rid


def test_discard_moves_the_folder_to_the_trash_for_the_caller_to_remove(store: Store) -> None:
    rid = _ended_with_files(store)
    moved = store.discard(rid)
    assert store.get(rid) is None and not store.run_dir(rid).exists()
    assert moved is not None and moved.parent == store.data_dir / ".trash"
    assert (moved / "frames" / "000000.png").read_bytes() == b"x" * 5000
    assert store.list_runs() == ([], 0)
    store.trash.remove(moved)
    assert not moved.exists() and list(store.trash.root.iterdir()) == []
    with pytest.raises(KeyError):
        store.discard(rid)


def test_a_deletion_the_history_refuses_puts_the_folder_back(store: Store) -> None:
    """Not for lack of room (a locked database, a server away): the run stays whole."""
    from sqlalchemy import event

    rid = _ended_with_files(store)

    def refuse(_conn: object, _cursor: object, statement: str, *_args: object) -> None:
        if statement.lstrip().upper().startswith("DELETE"):
            raise sqlite3.OperationalError("database is locked")

    event.listen(store.engine, "before_cursor_execute", refuse)
    try:
        with pytest.raises(Exception, match="database is locked"):
            store.delete(rid)
    finally:
        event.remove(store.engine, "before_cursor_execute", refuse)
    assert store.get(rid) is not None and store.files(rid) == ["cloud.ply"]
    assert (store.run_dir(rid) / "frames" / "000000.png").is_file()
    assert list(store.trash.root.iterdir()) == []


def test_what_a_crash_left_in_the_trash_is_removed_when_the_store_opens(tmp_path: Path) -> None:
    """A crash between a deletion's move and its removal; the run folders stay."""
    trash = tmp_path / ".trash"
    left = trash / f"{'a' * 32}.0123abcd"
    (left / "frames").mkdir(parents=True)
    (left / "frames" / "000000.png").write_bytes(b"x" * 5000)
    (trash / f"{'b' * 32}-cloud.ply.89abcdef").write_bytes(b"ply")
    kept = tmp_path / "runs" / ("c" * 32) / "report.json"
    kept.parent.mkdir(parents=True)
    kept.write_text("{}")
    store = Store(tmp_path)
    try:
        assert list(trash.iterdir()) == [] and kept.read_text() == "{}"
    finally:
        store.close()


def test_csv_reader_skips_a_half_written_line() -> None:
    text = b"index,points\n0,3\n1,5\n2,"
    assert read_csv_rows(text) == [{"index": "0", "points": "3"}, {"index": "1", "points": "5"}]
    assert read_csv_rows(b"index,points\n") == [] and read_csv_rows(b"ind") == []


def test_an_interrupted_run_is_recounted_from_its_complete_frame_rows(store: Store) -> None:
    rid = _new(store)
    store.transition(rid, RunState.RUNNING)
    store.run_dir(rid).mkdir(parents=True, exist_ok=True)
    (store.run_dir(rid) / "frames.csv").write_bytes(
        b"index,time_s,points\n0,0.0,3\n1,0.1,x\n2,0.2,5\n3,0.3,7"
    )
    assert store.mark_interrupted("crash") == [rid]
    row = store.get(rid)
    assert row is not None and (row.frames, row.points) == (2, 8)  # rows 0 and 2


def test_to_jsonable() -> None:
    import numpy as np

    assert to_jsonable({"a": np.float32(1.5), "b": [np.int64(2), float("inf")],
                        "c": np.arange(2)}) == {"a": 1.5, "b": [2, None], "c": [0, 1]}


def test_reads_wait_for_no_writer(tmp_path: Path) -> None:
    """WAL: while another process holds the write lock, every read answers at once (a
    read that began as a writer would wait the busy timeout, 10 s, then fail)."""
    import time

    store = Store(tmp_path)
    try:
        rid = _new(store)
        other = sqlite3.connect(tmp_path / "stripescan.db", isolation_level=None)
        other.execute("BEGIN IMMEDIATE")
        other.execute("UPDATE runs SET frames = 7")
        try:
            start = time.monotonic()
            assert store.get(rid).frames == 0  # type: ignore[union-attr]  # not committed
            assert store.list_runs()[1] == 1 and store.ids_in(ACTIVE) == [rid]
            assert store.count_now(RunState.QUEUED) == 1 == store.count(RunState.QUEUED)
            assert store.recipes.list() == [] and store.jobs.list_jobs() == []
            assert time.monotonic() - start < 2.0
        finally:
            other.execute("ROLLBACK")
            other.close()
    finally:
        store.close()
