"""Smaller holes an outside red team found (issue 14): paging numbers SQLite cannot
hold, numbers given as booleans or strings, deleting on a full disk (a run, and a
run's files, through the trash: store/trash.py), temporary files a kill leaves, a
file read racing its deletion."""

from __future__ import annotations

import errno
import sqlite3
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import event
from tests.api.conftest import SHORT, make_settings, start, wait_status

from stripescan import atomic
from stripescan.api import create_app
from stripescan.store import Store
from stripescan.store.storage import DELETED_NOTE, disk_bytes, files_deleted


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(make_settings(tmp_path / "data")), raise_server_exceptions=False) as c:
        yield c


@pytest.mark.parametrize("query", ["offset=9223372036854775808", "offset=2147483648",
                                   "limit=9223372036854775808", "offset=-1"])
def test_paging_numbers_out_of_range_are_422(client: TestClient, query: str) -> None:
    r = client.get(f"/api/scans?{query}")
    assert r.status_code == 422, r.text
    assert r.json()["detail"].startswith(query.split("=")[0] + ": ")


def test_the_largest_offset_is_answered(client: TestClient) -> None:
    r = client.get("/api/scans?offset=2147483647")
    assert (r.status_code, r.json()) == (200, {"data": [], "count": 0})


@pytest.mark.parametrize(
    ("field", "value"),
    [("exposure_ms", True), ("exposure_ms", "2"), ("target_px", "10"), ("band_px", [True, 12]),
     ("band_px", ["8", 12]), ("step_mm", False), ("start_mm", "10")],
)
def test_numbers_must_be_numbers(client: TestClient, field: str, value: Any) -> None:
    r = client.post("/api/scans", json={**SHORT, field: value})
    assert r.status_code == 422, r.text
    assert r.json()["detail"].startswith(f"{field}"), r.json()
    assert "number" in r.json()["detail"]
    assert client.get("/api/scans").json()["count"] == 0


def test_integers_are_still_numbers(client: TestClient) -> None:
    body = {**SHORT, "mode": "fixed", "exposure_ms": 2, "band_px": [8, 12], "target_px": 10,
            "start_mm": 10, "stop_mm": 14}
    r = client.post("/api/scans", json=body)
    assert r.status_code == 202, r.text
    assert (r.json()["exposure_ms"], r.json()["config"]["band_px"]) == (2.0, [8.0, 12.0])
    wait_status(client, r.json()["id"])


def test_compare_faults_and_setpoint_numbers_are_strict(tmp_path: Path) -> None:
    settings = make_settings(tmp_path / "data", allow_fault_injection=True)
    with TestClient(create_app(settings)) as client:
        r = client.post("/api/compare", json={"part": "sphere", "target_px": True})
        assert (r.status_code, r.json()["detail"][:10]) == (422, "target_px:")
        r = client.post("/api/scans", json={**SHORT, "faults": {"stage_stall_at_mm": "12"}})
        assert (r.status_code, r.json()["detail"][:25]) == (422, "faults.stage_stall_at_mm:")
        r = client.post("/api/setpoint", json={"part": "sphere", "stages_mm": [True]})
        assert (r.status_code, r.json()["detail"][:12]) == (422, "stages_mm.0:")


class _FullDisk:
    """The run database on a disk that is full while ``full()`` is true: every write
    fails as SQLite's does (``database or disk is full``), on every connection of the
    store's engine."""

    def __init__(self, full: Callable[[], bool]) -> None:
        self._full = full

    def __call__(self, _conn: Any, _cursor: Any, statement: str, *_args: Any) -> None:
        writes = statement.lstrip().split(" ", 1)[0].upper() in ("INSERT", "UPDATE", "DELETE")
        if writes and self._full():
            raise sqlite3.OperationalError("database or disk is full")


def _on_disk(data_dir: Path, file: Path) -> Callable[[], bool]:
    """Whether ``file`` (by its inode) is still anywhere under ``data_dir``: in its run's
    folder or in the trash a deletion moved it to."""
    inode = file.stat().st_ino
    return lambda: any(p.lstat().st_ino == inode for p in data_dir.rglob("*"))


def test_a_run_can_be_deleted_while_the_disk_is_full(client: TestClient,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """Deleting frees the run's files first, so the database has room to forget it."""
    scan = wait_status(client, start(client, SHORT)["id"])
    store: Store = client.app.state.manager.store  # type: ignore[attr-defined]
    run_dir = store.run_dir(scan["id"])
    assert (run_dir / "cloud.ply").is_file()
    full = _FullDisk(run_dir.exists)
    event.listen(store.engine, "before_cursor_execute", full)
    assert client.post("/api/scans", json=SHORT).status_code == 503  # the disk is full
    r = client.delete(f"/api/scans/{scan['id']}")
    assert r.status_code == 204, r.text
    assert not run_dir.exists()
    assert client.get(f"/api/scans/{scan['id']}").status_code == 404
    event.remove(store.engine, "before_cursor_execute", full)


def test_a_deletion_on_a_full_disk_removes_the_trash_and_tries_again(
        client: TestClient) -> None:
    """The disk stays full while the run's files are anywhere on it (the deletion moved
    them to the trash): the row's deletion fails, the trash is removed at once, and the
    second try has the room."""
    scan = wait_status(client, start(client, SHORT)["id"])
    store: Store = client.app.state.manager.store  # type: ignore[attr-defined]
    run_dir = store.run_dir(scan["id"])
    on_disk = _on_disk(store.data_dir, run_dir / "cloud.ply")
    full = _FullDisk(on_disk)
    event.listen(store.engine, "before_cursor_execute", full)
    try:
        r = client.delete(f"/api/scans/{scan['id']}")
        assert r.status_code == 204, r.text
        assert not run_dir.exists() and not on_disk()
        assert list(store.trash.root.iterdir()) == []
        assert client.get(f"/api/scans/{scan['id']}").status_code == 404
    finally:
        event.remove(store.engine, "before_cursor_execute", full)


def test_a_deletion_that_finds_no_room_leaves_the_run_listed_without_its_files(
        client: TestClient) -> None:
    """Store.delete's promise: the files go first; with no room even then, the call
    fails (503) and the run stays listed, its files gone."""
    scan = wait_status(client, start(client, SHORT)["id"])
    store: Store = client.app.state.manager.store  # type: ignore[attr-defined]
    on_disk = _on_disk(store.data_dir, store.run_dir(scan["id"]) / "cloud.ply")
    full = _FullDisk(lambda: True)
    event.listen(store.engine, "before_cursor_execute", full)
    try:
        r = client.delete(f"/api/scans/{scan['id']}")
    finally:
        event.remove(store.engine, "before_cursor_execute", full)
    assert r.status_code == 503, r.text
    assert r.json() == {"detail": "could not write the run database: database or disk is full"}
    listed = client.get(f"/api/scans/{scan['id']}").json()
    assert (listed["status"], listed["files"], listed["disk_bytes"]) == ("finished", [], 0)
    assert not on_disk() and list(store.trash.root.iterdir()) == []
    assert client.delete(f"/api/scans/{scan['id']}").status_code == 204  # room again


def test_deleting_files_on_a_full_disk_writes_the_note_once_they_are_gone(
        client: TestClient, monkeypatch: pytest.MonkeyPatch) -> None:
    """"Delete files" moves them to the trash, then writes its note: on a disk that is
    full while they are on it, the note's write fails, they are measured and removed at
    once, and the note goes in, with their bytes."""
    scan = wait_status(client, start(client, {**SHORT, "keep_frames": True})["id"])
    store: Store = client.app.state.manager.store  # type: ignore[attr-defined]
    run_dir = store.run_dir(scan["id"])
    on_disk = _on_disk(store.data_dir, next((run_dir / "frames").iterdir()))
    heavy = sum(disk_bytes(run_dir / name) for name in ("cloud.ply", "mesh.ply", "frames"))
    write_json, refused = atomic.write_json, []

    def full(path: Any, *args: Any, **kwargs: Any) -> Any:
        if Path(path).name == DELETED_NOTE and on_disk():
            refused.append(path)
            raise OSError(errno.ENOSPC, "No space left on device")
        return write_json(path, *args, **kwargs)

    monkeypatch.setattr(atomic, "write_json", full)
    r = client.delete(f"/api/scans/{scan['id']}/files")
    assert r.status_code == 200, r.text
    assert len(refused) == 1, refused  # the first write, while they were in the trash
    assert r.json()["files_deleted_at"] is not None
    assert r.json()["files"] == ["report.json", "frames.csv"]
    assert not on_disk() and list(store.trash.root.iterdir()) == []
    note = files_deleted(run_dir)
    assert note is not None and note.bytes_freed == heavy > 0


def test_temporary_files_a_kill_left_are_removed_at_start(tmp_path: Path) -> None:
    """Every temporary name of stripescan.atomic (and of the helpers it replaced), in
    the data directory, its folders and the run folders; nothing else."""
    data_dir = tmp_path / "data"
    run = data_dir / "runs" / ("a" * 32)
    (run / "frames").mkdir(parents=True)
    (data_dir / "calibrations").mkdir()
    stale = [".cloud.ply.k2x_9qzt.tmp", ".mesh.ply.abcd1234.tmp", ".frames.csv.tmp",
             ".report.json.tmp", ".cloud.ply.tmp", ".preview.png.tmp",
             ".preview.json.0123456789abcdef.tmp", ".other.ply.abcd1234.tmp"]
    kept = ["cloud.ply", "frames", "notes.tmp", ".cloud.ply.x.tmp.keep"]
    for name in stale + kept[2:]:
        (run / name).write_text("x")
    (run / "frames" / ".index.csv.tmp").write_text("a run's frames are not looked into")
    (data_dir / ".retention.json.0123456789abcdef.tmp").write_text("x")
    (data_dir / "calibrations" / ".active.json.k2x_9qzt.tmp").write_text("x")
    (run / "cloud.ply").write_text("x")
    Store(data_dir).close()
    assert sorted(p.name for p in run.iterdir()) == sorted(kept)
    assert sorted(p.name for p in data_dir.rglob("*.tmp")) == [".index.csv.tmp", "notes.tmp"]


def test_a_file_deleted_as_it_is_asked_for_is_404(client: TestClient,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """A GET racing a DELETE of the same run: the DELETE wins between the lookup and the
    read; the GET is a clean 404, not a dropped connection."""
    scan = wait_status(client, start(client, SHORT)["id"])
    manager = client.app.state.manager  # type: ignore[attr-defined]
    lookup = manager.file

    def racing(run_id: str, name: str) -> Any:
        found = lookup(run_id, name)
        manager.delete(run_id)
        return found

    monkeypatch.setattr(manager, "file", racing)
    r = client.get(f"/api/scans/{scan['id']}/files/cloud.ply")
    assert r.status_code == 404, r.text
    assert r.json() == {"detail": f"scan {scan['id']} has no file 'cloud.ply' (it was deleted)"}
