"""``/ws/runs`` on a shared PostgreSQL history (issue 27): a page at the desk sees the
line's runs live, queued to finished, and their deletion; the desk's own runs come once;
the desk's listener survives its connection being killed (``pg_terminate_backend``),
tells its clients to resync and delivers the later changes; stopped, it leaves no thread
and no connection behind. Two workstations on one real PostgreSQL database: the desk
under a real uvicorn on 127.0.0.1 (a websocket client with a bound on every wait), the
line in process (TestClient)."""

from __future__ import annotations

import json
import statistics
import threading
import time
from collections.abc import Callable, Iterator
from datetime import datetime
from pathlib import Path
from typing import Any

import httpx
import psycopg
import pytest
import uvicorn
from fastapi import FastAPI
from fastapi.testclient import TestClient
from tests.api.conftest import SHORT, free_port, make_settings, start, wait_for, wait_status
from tests.pg import PgServer
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

from stripescan.api import create_app
from stripescan.service.messages import parse_message
from stripescan.service.stations import APPLICATION_NAME

BOUND_S = 10.0
"""The longest a change of the line may take to reach the desk's client, s (measured
in the tens of milliseconds; the bound leaves room for a loaded machine)."""
RANK = {"queued": 0, "running": 1, "finished": 2, "aborted": 2, "failed": 2, "interrupted": 2}
Message = dict[str, Any]


class Feed:
    """A client of a workstation's ``/ws/runs``: its snapshot, then every message with
    the wall-clock time it arrived, each wait bounded."""

    def __init__(self, port: int) -> None:
        self.ws: ClientConnection = connect(f"ws://127.0.0.1:{port}/ws/runs", open_timeout=30)
        self.snapshot = self._receive(30)
        assert self.snapshot["type"] == "runs"
        self.seen: list[tuple[float, Message]] = []

    def _receive(self, timeout_s: float) -> Message:
        text = self.ws.recv(timeout=timeout_s)
        assert isinstance(text, str)
        parse_message(text)  # each one a declared message
        message: Message = json.loads(text)
        return message

    def until(self, done: Callable[[Message], bool], timeout_s: float = BOUND_S,
              ) -> tuple[float, Message]:
        """The first message for which ``done`` holds (kept in ``seen`` with the others)
        and when it came; AssertionError after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            try:
                message = self._receive(max(left, 0.0))
            except TimeoutError:
                raise AssertionError(f"no such message in {timeout_s} s: "
                                     f"{[m['type'] for _, m in self.seen]}") from None
            arrived = (time.time(), message)
            self.seen.append(arrived)
            if done(message):
                return arrived

    def of_run(self, run_id: str) -> list[Message]:
        return [m for _, m in self.seen if is_of(m, run_id)]

    def close(self) -> None:
        self.ws.close()


def is_of(m: Message, run_id: str) -> bool:
    return ((m["type"] == "run" and m["scan"]["id"] == run_id)
            or (m["type"] == "run_deleted" and m["id"] == run_id))


def ended(run_id: str) -> Callable[[Message], bool]:
    """The run's first message with its final status (its `ended`, or a `queued` one
    when the listener took every change of a quick run together)."""
    return lambda m: (m["type"] == "run" and m["scan"]["id"] == run_id
                      and RANK[m["scan"]["status"]] == 2)


def deleted(run_id: str) -> Callable[[Message], bool]:
    return lambda m: m["type"] == "run_deleted" and m["id"] == run_id


def seconds(stamp: str) -> float:
    return datetime.fromisoformat(stamp.replace("Z", "+00:00")).timestamp()


def listeners(pg: PgServer) -> list[tuple[int, str]]:
    """The runs feeds' listening connections on the server: (pid, application_name)."""
    with psycopg.connect(pg.dsn(), autocommit=True) as conn:
        rows = conn.execute("SELECT pid, application_name FROM pg_stat_activity "
                            "WHERE application_name LIKE %s", (f"{APPLICATION_NAME}%",)).fetchall()
    return [(int(pid), str(name)) for pid, name in rows]


def _feed_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "stripescan-stations"]


@pytest.fixture
def desk(tmp_path: Path, pg_url: str, pg: PgServer) -> Iterator[tuple[FastAPI, int]]:
    """The desk's workstation under a real uvicorn on a free port: its app and port (the
    line's files read from the shared root). Stopped, it leaves no listener thread and no
    listening connection."""
    port = free_port()
    app = create_app(make_settings(tmp_path / "desk", database_url=pg_url, station="desk",
                                   port=port, shared_data_root=tmp_path / "stations"))
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port,
                                           log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    wait_for(lambda: server.started or not thread.is_alive(), 30, "uvicorn started")
    assert server.started, "uvicorn did not start"
    wait_for(app.state.manager.stations.connected.is_set, 30, "the desk listening")
    try:
        yield app, port
    finally:
        server.should_exit = True
        thread.join(30)
    assert not thread.is_alive()
    assert _feed_threads() == []
    wait_for(lambda: not [n for _, n in listeners(pg) if n.endswith(" desk")], 10,
             "the desk's listening connection closed")


@pytest.fixture
def line(tmp_path: Path, pg_url: str) -> Iterator[TestClient]:
    """The line's workstation, in process; its data folder under the desk's shared root."""
    app = create_app(make_settings(tmp_path / "stations" / "line-1", database_url=pg_url,
                                   station="line-1"))
    with TestClient(app) as client:
        yield client


def test_the_desk_sees_the_lines_runs_queued_to_finished_then_deleted(
        desk: tuple[FastAPI, int], line: TestClient) -> None:
    _, port = desk
    feed = Feed(port)
    created, ends, deletions = [], [], []
    try:
        assert feed.snapshot["data"] == [] and feed.snapshot["count"] == 0
        for _ in range(5):
            scan = start(line, SHORT)
            came, first = feed.until(lambda m, i=scan["id"]: is_of(m, i))
            created.append(came - seconds(scan["created_at"]))
            came, end = feed.until(ended(scan["id"]))
            stored = wait_status(line, scan["id"])
            ends.append(came - seconds(stored["ended_at"]))
            # the run as the desk's API gives it (the desk serves none of the line's files)
            assert end["scan"] == httpx.get(f"http://127.0.0.1:{port}/api/scans/{scan['id']}",
                                            timeout=10).json()
            asked = time.time()
            assert line.delete(f"/api/scans/{scan['id']}").status_code == 204
            came, _ = feed.until(deleted(scan["id"]))
            deletions.append(came - asked)

            mine = feed.of_run(scan["id"])
            assert mine[0]["event"] == "queued"  # a new run: the page counts it
            assert mine[0]["scan"]["station"] == "line-1"
            events = [m.get("event", m["type"]) for m in mine]
            assert events[-1] == "run_deleted" and events.count("run_deleted") == 1, events
            assert set(events[1:-1]) <= {"started", "state", "ended"}, events
            assert events[1:-1].count("ended") <= 1, events
            ranks = [RANK[m["scan"]["status"]] for m in mine[:-1]]
            assert ranks == sorted(ranks), events  # never back
            assert mine[-2]["scan"]["status"] == "finished"
            assert mine[-2]["scan"]["frames"] == 9 and mine[-2]["scan"]["progress"] == 1.0
    finally:
        feed.close()
    every = created + ends + deletions
    print(f"\ncross-station latency over {len(every)} changes: median "
          f"{statistics.median(every) * 1000:.0f} ms, worst {max(every) * 1000:.0f} ms "
          f"(created {max(created) * 1000:.0f}, ended {max(ends) * 1000:.0f}, "
          f"deleted {max(deletions) * 1000:.0f} ms at worst)")
    assert max(every) < BOUND_S


def test_the_desks_own_runs_come_once(desk: tuple[FastAPI, int], line: TestClient) -> None:
    app, port = desk
    feed_of = app.state.manager.feed
    from_listener: list[str] = []
    changed, deleted_ = feed_of.changed, feed_of.deleted

    def record(run_id: str) -> None:
        if threading.current_thread().name == "stripescan-stations":
            from_listener.append(run_id)

    feed_of.changed = lambda event, scan: (record(scan.id), changed(event, scan))
    feed_of.deleted = lambda run_id: (record(run_id), deleted_(run_id))
    feed = Feed(port)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30) as http:
            r = http.post("/api/scans", json=SHORT)
            assert r.status_code == 202, r.text
            own = r.json()["id"]
            feed.until(ended(own))
            assert http.delete(f"/api/scans/{own}").status_code == 204
            feed.until(deleted(own))
        # The line's run after it: the desk's listener has had the desk's own
        # notifications by the time this one's come (commit order).
        theirs = start(line, SHORT)["id"]
        feed.until(ended(theirs))
    finally:
        feed.close()
    events = [m.get("event", m["type"]) for m in feed.of_run(own)]
    assert events[0] == "queued" and events.count("queued") == 1, events
    assert events.count("ended") == 1 and events[-2:] == ["ended", "run_deleted"], events
    assert events.count("started") == 1, events
    assert own not in from_listener and theirs in from_listener


def test_the_listener_survives_its_connection_killed(
        desk: tuple[FastAPI, int], line: TestClient, pg: PgServer) -> None:
    app, port = desk
    watch = app.state.manager.stations
    killed = watch.listener.pid
    assert killed in [pid for pid, name in listeners(pg) if name.endswith(" desk")]
    feed = Feed(port)
    try:
        with psycopg.connect(pg.dsn(), autocommit=True) as conn:
            assert conn.execute("SELECT pg_terminate_backend(%s)", (killed,)).fetchone() == (True,)
        gap = start(line, SHORT)["id"]  # while the desk reconnects, or just after
        wait_status(line, gap)
        with pytest.raises(ConnectionClosed) as closed:  # told to resync
            feed.until(lambda m: False, timeout_s=30)
        assert closed.value.rcvd is not None and closed.value.rcvd.code == 1013
        assert "reconnect for a fresh snapshot" in closed.value.rcvd.reason
    finally:
        feed.close()
    assert watch.connections == 2 and watch.listener.pid not in (None, killed)
    again = Feed(port)
    try:
        [seen] = [s for s in again.snapshot["data"] if s["id"] == gap]
        assert seen["status"] == "finished" and seen["station"] == "line-1"
        later = start(line, SHORT)["id"]
        _, end = again.until(ended(later))
        assert end["scan"]["status"] == "finished"
        assert line.delete(f"/api/scans/{later}").status_code == 204
        again.until(deleted(later))
    finally:
        again.close()


def test_the_listener_reconnects_after_the_server_restarts(
        desk: tuple[FastAPI, int], line: TestClient, pg: PgServer) -> None:
    app, port = desk
    watch = app.state.manager.stations
    feed = Feed(port)
    try:
        pg.stop()  # fast: every connection cut, as when the server goes away
        wait_for(lambda: not watch.connected.is_set(), 30, "the desk noticing")
        pg.start()
        with pytest.raises(ConnectionClosed) as closed:  # back: told to resync
            feed.until(lambda m: False, timeout_s=30)
        assert closed.value.rcvd is not None and closed.value.rcvd.code == 1013
    finally:
        feed.close()
    assert watch.connected.is_set() and watch.connections >= 2
    again = Feed(port)
    try:
        later = start(line, SHORT)["id"]
        _, end = again.until(ended(later))
        assert end["scan"]["status"] == "finished" and end["scan"]["station"] == "line-1"
    finally:
        again.close()


def test_the_lines_files_deleted_reach_the_desk(
        desk: tuple[FastAPI, int], line: TestClient) -> None:
    """What the row does not show, announced by the line's store: its files deleted."""
    _, port = desk
    scan = wait_status(line, start(line, SHORT)["id"])
    assert scan["status"] == "finished"
    feed = Feed(port)
    try:
        [listed] = [s for s in feed.snapshot["data"] if s["id"] == scan["id"]]
        assert "cloud.ply" in listed["files"]  # the desk serves it from the shared root
        assert line.delete(f"/api/scans/{scan['id']}/files").status_code == 200
        _, message = feed.until(lambda m: is_of(m, scan["id"]))
    finally:
        feed.close()
    assert message["event"] == "files_deleted" and message["scan"]["status"] == "finished"
    assert "cloud.ply" not in message["scan"]["files"]
    assert message["scan"] == httpx.get(f"http://127.0.0.1:{port}/api/scans/{scan['id']}",
                                        timeout=10).json()
