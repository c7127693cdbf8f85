"""Deleting a run removes its folder outside every lock (store/trash.py).

A run with kept frames is hundreds of MB and thousands of files: removing its folder
takes seconds on a slow disk, and the old deletion did it holding the run queue's and
the store's locks, so a scan POST, an abort, the listing and the worker's start and
end of a run all waited for the disk. Here the disk's slowness is stood in for, in an
in-process server: ``shutil.rmtree`` is wrapped so that the removal of the deleted
run's folder (or of its frames, for "delete files") waits on a ``threading.Event``
that the test sets. Meanwhile the listing, an abort of the running run and a new
scan POST each answer within 1 s, and the worker records the aborted run's end, then
starts the new run and records its end; once the removal is let go the DELETE
answers and the files are gone from the disk. Retention after a run, in the worker,
leaves the removal to a thread of its own: the next run starts and ends meanwhile,
and the manager's stop waits for it, within its bound (what it leaves, the store's
next opening removes). A deleted calibration's folder is removed after the lock too,
and the bytes "delete files" notes are measured after it.
"""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest
from tests.api.conftest import LONG, SHORT, make_settings, wait_for
from tests.reliability.conftest import serving

from stripescan.api import create_app
from stripescan.store import Store
from stripescan.store import storage as run_storage

ANSWER_S = 1.0
"""How fast a request that needs the queue's or the store's lock answers meanwhile, s."""


class StalledRemoval:
    """``shutil.rmtree`` (or ``real``) of any path that holds ``part`` (a run's id) waits
    for :attr:`release`."""

    def __init__(self, part: str, real: Callable[..., Any] = shutil.rmtree) -> None:
        self.part = part
        self.entered = threading.Event()
        self.release = threading.Event()
        self.removed = threading.Event()
        self.real = real

    def __call__(self, path: Any, *args: Any, **kwargs: Any) -> Any:
        if self.part not in os.fspath(path):
            return self.real(path, *args, **kwargs)
        self.entered.set()
        assert self.release.wait(120), "the test never let the removal go"
        try:
            return self.real(path, *args, **kwargs)
        finally:
            self.removed.set()


def du(path: Path) -> int:
    out = subprocess.run(["du", "-s", "-B1", str(path)], capture_output=True, text=True,
                         check=True)
    return int(out.stdout.split()[0])


def _status(http: httpx.Client, scan_id: str) -> str:
    return str(http.get(f"/api/scans/{scan_id}").json()["status"])


def _quick(call: Any, what: str, *args: Any, **kwargs: Any) -> httpx.Response:
    """``call(...)`` on a client whose timeout is ANSWER_S; a timeout fails the test. Its
    answer time is printed (``pytest -s``)."""
    t0 = time.perf_counter()
    try:
        response: httpx.Response = call(*args, **kwargs)
    except httpx.TimeoutException:
        pytest.fail(f"{what} waited for the stalled disk (more than {ANSWER_S} s)")
    print(f"{what}: {(time.perf_counter() - t0) * 1e3:.0f} ms during the removal")
    return response


def _delete(url: str, path: str, answer: dict[str, Any]) -> None:
    with httpx.Client(base_url=url, timeout=120) as http:
        answer["response"] = http.delete(path)


@dataclass
class Deleting:
    """A DELETE under way in a thread of its own; its answer once it came."""

    thread: threading.Thread
    answer: dict[str, Any]

    @property
    def response(self) -> httpx.Response:
        response: httpx.Response = self.answer["response"]
        return response


@contextmanager
def deleting(url: str, path: str, stall: StalledRemoval) -> Iterator[Deleting]:
    """DELETE ``path`` from a thread while the block runs; then let the stalled work go
    and wait for the DELETE's answer."""
    answer: dict[str, Any] = {}
    thread = threading.Thread(target=_delete, args=(url, path, answer), daemon=True)
    thread.start()
    try:
        yield Deleting(thread, answer)
    finally:
        stall.release.set()
        thread.join(60)
    assert not thread.is_alive(), "the DELETE never answered"


@pytest.mark.parametrize("what", ["run", "files"])
def test_requests_and_the_worker_go_on_while_a_deleted_folder_is_removed(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, what: str) -> None:
    data = tmp_path / "data"
    app = create_app(make_settings(data))
    with serving(app) as url, httpx.Client(base_url=url, timeout=60) as http:
        old = http.post("/api/scans", json={**SHORT, "keep_frames": True}).json()
        wait_for(lambda: _status(http, old["id"]) == "finished", 60, "the run to delete")
        folder = data / "runs" / old["id"]
        assert (folder / "frames").is_dir()
        running = http.post("/api/scans", json=LONG).json()
        wait_for(lambda: _status(http, running["id"]) == "running", 60, "the long run")
        stall = StalledRemoval(old["id"])
        monkeypatch.setattr(shutil, "rmtree", stall)
        path = f"/api/scans/{old['id']}" + ("/files" if what == "files" else "")
        with deleting(url, path, stall) as deleter:
            assert stall.entered.wait(60), "the folder's removal never started"
            with httpx.Client(base_url=url, timeout=ANSWER_S) as quick:
                listed = _quick(quick.get, "the listing", "/api/scans")
                abort = _quick(quick.post, "an abort", f"/api/scans/{running['id']}/abort")
                new = _quick(quick.post, "a scan POST", "/api/scans", json=SHORT)
            assert abort.status_code == 202, abort.text
            assert new.status_code == 202, new.text
            # The worker records the abort's end, then starts the new run and ends it.
            wait_for(lambda: _status(http, running["id"]) == "aborted", 60, "the abort's end")
            wait_for(lambda: _status(http, new.json()["id"]) == "finished", 60, "the new run")
            scans = {s["id"]: s for s in listed.json()["data"]}
            if what == "run":  # gone from the list before its folder is gone from the disk
                assert old["id"] not in scans
            else:
                assert scans[old["id"]]["files_deleted_at"] is not None
                assert not (folder / "frames").exists()
            # The trash is no run's: the figures are du's while it waits to be removed.
            usage = http.get("/api/storage").json()
            runs = [p for p in (data / "runs").iterdir() if p.is_dir()]
            assert usage["runs"] == len(runs) == (3 if what == "files" else 2)
            assert usage["runs_bytes"] == sum(du(p) for p in runs)
            assert usage["data_bytes"] == du(data)
            assert not stall.removed.is_set() and deleter.thread.is_alive(), "not measured"
        assert deleter.response.status_code == (204 if what == "run" else 200)
        assert stall.removed.is_set()
        assert list((data / ".trash").iterdir()) == []
        ids = [s["id"] for s in http.get("/api/scans").json()["data"]]
        if what == "run":
            assert old["id"] not in ids and not folder.exists()
            assert http.get(f"/api/scans/{old['id']}").status_code == 404
        else:
            assert old["id"] in ids and (folder / "report.json").is_file()


def test_the_worker_goes_on_while_a_run_retention_deleted_is_removed(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Retention after a run deletes in the worker: the folder's removal runs in a thread
    of its own, so the next run starts and ends while it is stalled (the old worker
    removed it holding the queue's lock: the POST of the next run waited too)."""
    data = tmp_path / "data"
    app = create_app(make_settings(data, keep_runs=1))
    with serving(app) as url, httpx.Client(base_url=url, timeout=60) as http:
        old = http.post("/api/scans", json={**SHORT, "keep_frames": True}).json()
        wait_for(lambda: _status(http, old["id"]) == "finished", 60, "the first run")
        stall = StalledRemoval(old["id"])
        monkeypatch.setattr(shutil, "rmtree", stall)
        try:
            assert http.post("/api/scans", json=SHORT).status_code == 202  # its end: retention
            assert stall.entered.wait(60), "retention never removed the first run"
            with httpx.Client(base_url=url, timeout=ANSWER_S) as quick:
                gone = _quick(quick.get, "a read of the deleted run", f"/api/scans/{old['id']}")
                assert gone.status_code == 404, gone.text
                third = _quick(quick.post, "a scan POST", "/api/scans", json=SHORT)
            assert third.status_code == 202, third.text
            wait_for(lambda: _status(http, third.json()["id"]) == "finished", 60, "the next run")
            assert not stall.removed.is_set(), "not measured"
        finally:
            stall.release.set()
        wait_for(stall.removed.is_set, 60, "the removal")
        wait_for(lambda: not (data / "runs" / old["id"]).exists()
                 and list((data / ".trash").iterdir()) == [], 60, "an empty trash")
        wait_for(lambda: [s["id"] for s in http.get("/api/scans").json()["data"]]
                 == [third.json()["id"]], 60, "the newest run kept alone")


def _logged(caplog: pytest.LogCaptureFixture, *words: str) -> bool:
    return any(all(w in r.getMessage() for w in words) for r in caplog.records)


def _retention_stalled(http: httpx.Client, monkeypatch: pytest.MonkeyPatch,
                       ) -> tuple[str, StalledRemoval]:
    """A run kept its frames; the next run's end deletes it (keep_runs 1): its removal
    is stalled. The deleted run's id, and the stall."""
    old = http.post("/api/scans", json={**SHORT, "keep_frames": True}).json()
    wait_for(lambda: _status(http, old["id"]) == "finished", 60, "the first run")
    stall = StalledRemoval(old["id"])
    monkeypatch.setattr(shutil, "rmtree", stall)
    assert http.post("/api/scans", json=SHORT).status_code == 202  # its end: retention
    assert stall.entered.wait(60), "retention never removed the first run"
    return old["id"], stall


def test_the_stop_waits_for_a_removal_retention_left_running(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        caplog: pytest.LogCaptureFixture) -> None:
    """The manager's stop (the server's shutdown) joins retention's removal thread: let
    go while the stop waits, the removal ends before the stop returns (before, the stop
    returned at once and the trash kept the folder until the next start)."""
    caplog.set_level(logging.INFO, logger="stripescan.service.storage")
    data = tmp_path / "data"
    app = create_app(make_settings(data, keep_runs=1))
    with serving(app) as url, httpx.Client(base_url=url, timeout=60) as http:
        old, stall = _retention_stalled(http, monkeypatch)
        stopper = threading.Thread(target=app.state.manager.stop, daemon=True)
        try:
            stopper.start()
            wait_for(lambda: _logged(caplog, "removal(s) from the trash"), 30,
                     "the stop to wait for the removal")
            assert stopper.is_alive() and not stall.removed.is_set(), "not measured"
        finally:
            stall.release.set()
        stopper.join(60)
        assert not stopper.is_alive(), "the stop never returned"
        assert stall.removed.is_set()
        assert list((data / ".trash").iterdir()) == []
        assert not (data / "runs" / old).exists()
        assert not _logged(caplog, "left for the next start")


def test_a_stop_waits_for_a_removal_only_its_bound_and_the_next_start_ends_it(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        caplog: pytest.LogCaptureFixture) -> None:
    """A removal that never ends: the stop returns after its bound (the settings'
    worker_stop_s), says what it left; the store's next opening removes it."""
    caplog.set_level(logging.INFO, logger="stripescan.service.storage")
    data = tmp_path / "data"
    settings = make_settings(data, keep_runs=1, shutdown_grace_s=5.0)
    bound = settings.worker_stop_s
    app = create_app(settings)
    try:
        with serving(app) as url, httpx.Client(base_url=url, timeout=60) as http:
            old, stall = _retention_stalled(http, monkeypatch)
            t0 = time.perf_counter()
            app.state.manager.stop()
            took = time.perf_counter() - t0
            print(f"the stop took {took:.2f} s (bound {bound:.2f} s)")
            assert bound - 0.05 <= took < bound + 1.5, (took, bound)
            assert not stall.removed.is_set()
            left = [p.name for p in (data / ".trash").iterdir()]
            assert len(left) == 1 and left[0].startswith(old), left
            assert _logged(caplog, left[0], "left for the next start")
        monkeypatch.setattr(shutil, "rmtree", stall.real)  # the next start's disk is fast
        store = Store(data)
        try:
            assert list((data / ".trash").iterdir()) == []
            assert store.get(old) is None and not (data / "runs" / old).exists()
        finally:
            store.close()
    finally:
        stall.release.set()
    wait_for(stall.removed.is_set, 60, "the stalled thread's end")


def test_requests_go_on_while_a_deleted_calibrations_folder_is_removed(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A calibration's DELETE moves its folder out of the listing under the queue's lock
    and removes it after: the listing, a scan POST and the calibrations' listing answer
    while the removal is stalled."""
    data = tmp_path / "data"
    app = create_app(make_settings(data))
    with serving(app) as url, httpx.Client(base_url=url, timeout=120) as http:
        made = http.post("/api/calibrations", json={"simulated": {"seed": 0}})
        assert made.status_code == 201, made.text
        cal_id = made.json()["id"]
        # The first calibration became the default: the active one cannot be deleted.
        assert http.post("/api/calibrations/rig/activate").status_code == 200
        cals = data / "calibrations"
        assert (cals / cal_id).is_dir()
        stall = StalledRemoval(os.fspath(cals / ".incoming-"))
        monkeypatch.setattr(shutil, "rmtree", stall)
        with deleting(url, f"/api/calibrations/{cal_id}", stall) as deleter:
            assert stall.entered.wait(60), "the calibration's removal never started"
            with httpx.Client(base_url=url, timeout=ANSWER_S) as quick:
                _quick(quick.get, "the listing", "/api/scans").raise_for_status()
                new = _quick(quick.post, "a scan POST", "/api/scans", json=SHORT)
                listed = _quick(quick.get, "the calibrations", "/api/calibrations")
            assert new.status_code == 202, new.text
            assert listed.status_code == 200, listed.text
            assert cal_id not in [c["id"] for c in listed.json()["data"]]
            wait_for(lambda: _status(http, new.json()["id"]) == "finished", 60, "the new run")
            assert not stall.removed.is_set() and deleter.thread.is_alive(), "not measured"
        assert deleter.response.status_code == 204, deleter.response.text
        assert stall.removed.is_set()
        assert sorted(p.name for p in cals.iterdir()) == ["active.json"]


def test_requests_go_on_while_deleted_files_are_measured(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """"Delete files" notes the bytes it freed: a stat per kept frame, measured on the
    moved frames after the queue's lock (before, under it: a scan POST and an abort
    waited). Stalled, the listing, an abort and a scan POST answer meanwhile; the note's
    bytes are du's of the files before, once let go."""
    data = tmp_path / "data"
    app = create_app(make_settings(data))
    with serving(app) as url, httpx.Client(base_url=url, timeout=60) as http:
        old = http.post("/api/scans", json={**SHORT, "keep_frames": True}).json()
        wait_for(lambda: _status(http, old["id"]) == "finished", 60, "the run")
        folder = data / "runs" / old["id"]
        heavy = sum(du(folder / name) for name in ("cloud.ply", "mesh.ply", "frames"))
        running = http.post("/api/scans", json=LONG).json()
        wait_for(lambda: _status(http, running["id"]) == "running", 60, "the long run")
        real = run_storage.disk_bytes
        stall = StalledRemoval(old["id"], real=real)

        def measuring(path: Path) -> int:  # the frames, wherever they lie
            return int(stall(path) if "frames" in path.name else real(path))

        monkeypatch.setattr(run_storage, "disk_bytes", measuring)
        with deleting(url, f"/api/scans/{old['id']}/files", stall) as deleter:
            assert stall.entered.wait(60), "the frames were never measured"
            with httpx.Client(base_url=url, timeout=ANSWER_S) as quick:
                _quick(quick.get, "the listing", "/api/scans").raise_for_status()
                abort = _quick(quick.post, "an abort", f"/api/scans/{running['id']}/abort")
                new = _quick(quick.post, "a scan POST", "/api/scans", json=SHORT)
            assert abort.status_code == 202, abort.text
            assert new.status_code == 202, new.text
            assert not stall.removed.is_set() and deleter.thread.is_alive(), "not measured"
        assert deleter.response.status_code == 200, deleter.response.text
        assert deleter.response.json()["files_deleted_at"] is not None
        note = run_storage.files_deleted(folder)
        assert note is not None and note.bytes_freed == heavy
        assert list((data / ".trash").iterdir()) == []
