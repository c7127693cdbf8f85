"""Storage that cannot be written is reported, not crashed on.

The tests run as root, whom file modes do not stop, so a full disk is injected:
the writer raises ``OSError(ENOSPC)``, SQLite ``database or disk is full``.
"""

from __future__ import annotations

import errno
import sqlite3
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from tests.api.conftest import SHORT, free_port, make_settings, start, wait_status

from stripescan.api import create_app
from stripescan.cli import main
from stripescan.commands import serve
from stripescan.recording import outputs
from stripescan.store import DB_ERRORS, RunState, Store

ENOSPC = OSError(errno.ENOSPC, "No space left on device")


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(make_settings(tmp_path / "data"))) as c:
        yield c


def _serve(data_dir: Path) -> int:
    return main(["serve", "--data-dir", str(data_dir), "--port", str(free_port()),
                 "--viser-port", str(free_port())])


def test_serve_refuses_a_data_dir_that_is_a_file(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "data"
    path.write_text("not a directory")
    assert _serve(path) == 2
    assert capsys.readouterr().err == f"stripescan serve: error: --data-dir {path}: not a directory\n"


def test_serve_refuses_a_data_dir_it_cannot_write(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str],
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    def full(*args: Any, **kwargs: Any) -> Any:
        raise ENOSPC

    monkeypatch.setattr(serve.tempfile, "TemporaryFile", full)
    assert _serve(tmp_path / "data") == 2
    assert capsys.readouterr().err == (
        f"stripescan serve: error: --data-dir {tmp_path / 'data'}: cannot write there "
        "(No space left on device)\n"
    )


def test_serve_refuses_a_broken_run_database(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    data_dir = tmp_path / "data"
    data_dir.mkdir()
    (data_dir / "stripescan.db").write_bytes(b"this is no SQLite file" * 100)
    assert _serve(data_dir) == 2
    assert capsys.readouterr().err == (
        f"stripescan serve: error: --data-dir {data_dir}: the run database stripescan.db "
        "cannot be opened (file is not a database)\n"
    )
    with pytest.raises(DB_ERRORS):
        Store(data_dir)
    (data_dir / "stripescan.db").unlink()
    Store(data_dir).close()  # the failed opens released the directory


def test_a_full_disk_mid_run_fails_the_run_and_the_service_goes_on(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    written = outputs.Recorder.frame
    calls = {"n": 0}

    def frame(self: Any, record: Any, image: Any = None) -> None:
        calls["n"] += 1
        if calls["n"] > 3:
            raise ENOSPC
        written(self, record, image)

    monkeypatch.setattr(outputs.Recorder, "frame", frame)
    done = wait_status(client, start(client, SHORT)["id"])
    assert done["status"] == "failed"
    assert done["error"] == "could not write the run's data: No space left on device"
    assert done["frames"] == 3 and done["ended_at"] is not None
    rows = client.get(f"/api/scans/{done['id']}/files/frames.csv").text.splitlines()
    assert len(rows) == 1 + 3  # the header and the frames written before the disk filled
    assert client.get("/api/health").json()["scan_running"] is False
    monkeypatch.undo()
    assert wait_status(client, start(client, SHORT)["id"])["status"] == "finished"


def test_a_full_database_refuses_new_runs_with_503(client: TestClient,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    def full(**fields: Any) -> Any:
        raise sqlite3.OperationalError("database or disk is full")

    monkeypatch.setattr(client.app.state.manager.store, "create", full)  # type: ignore[attr-defined]
    r = client.post("/api/scans", json=SHORT)
    assert r.status_code == 503
    assert r.json() == {"detail": "could not write the run database: database or disk is full"}
    assert client.get("/api/scans").status_code == 200
    assert client.get("/api/health").json()["status"] == "ok"


def test_an_end_the_database_cannot_record_is_shown_and_written_later(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    data_dir = tmp_path / "data"
    with TestClient(create_app(make_settings(data_dir))) as client:
        store = client.app.state.manager.store  # type: ignore[attr-defined]
        transition = store.transition

        def refuse_the_end(run_id: str, new: RunState, **fields: Any) -> Any:
            if new is not RunState.RUNNING:
                raise sqlite3.OperationalError("database or disk is full")
            return transition(run_id, new, **fields)

        monkeypatch.setattr(store, "transition", refuse_the_end)
        scan = wait_status(client, start(client, SHORT)["id"])
        assert (scan["status"], scan["frames"], scan["error"]) == ("finished", 9, None)
        assert client.get("/api/health").json()["scan_running"] is False
        stored = store.get(scan["id"])
        assert stored is not None and stored.status is RunState.RUNNING  # not written yet
        monkeypatch.undo()  # the disk has room again: the next run writes it first
        assert wait_status(client, start(client, SHORT)["id"])["status"] == "finished"
    store = Store(data_dir)
    try:
        row = store.get(scan["id"])
        assert row is not None and (row.status, row.frames) == (RunState.FINISHED, 9)
    finally:
        store.close()
