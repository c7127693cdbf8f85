"""Issue 24, acceptance 3: no thread lock on an await path.

The worker is stalled inside a real SQLite write for 5 s: when the running run ends,
another connection holds the database's write lock, so the end's
``Store.transition`` waits on SQLite's busy timeout while the run queue's lock is
held. Meanwhile ``/api/health`` and a *new* websocket subscription to that running
run answer within 100 ms (the old handler took the queue's lock in the event loop
and froze every request for the whole stall), and the subscription still gets the
run's end once the write goes through.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
from tests.api.conftest import SHORT, make_settings, wait_for
from tests.reliability.conftest import serving
from websockets.sync.client import connect

from stripescan.api import create_app
from stripescan.store import RunState

STALL_S = 5.0
"""How long the end's SQLite write waits for the lock another connection holds, s."""
ANSWER_S = 0.1
"""How fast health and a new subscription answer meanwhile, s."""


class WriteStall:
    """Holds SQLite's write lock of ``db`` from another connection for ``STALL_S``."""

    def __init__(self, db: Path) -> None:
        self.db = db
        self.held = threading.Event()
        self.released = threading.Event()
        self._thread = threading.Thread(target=self._hold, daemon=True)

    def _hold(self) -> None:
        conn = sqlite3.connect(self.db, timeout=30, isolation_level=None)
        try:
            conn.execute("BEGIN IMMEDIATE")  # the write lock: every other writer waits
            self.held.set()
            threading.Event().wait(STALL_S)  # the fault: a write that takes 5 s
            conn.execute("ROLLBACK")
        finally:
            conn.close()
            self.released.set()

    def start(self) -> None:
        self._thread.start()
        assert self.held.wait(30), "the write lock was not taken"


def _subscribe(url: str) -> tuple[float, dict[str, Any], Any]:
    """Open a websocket; (seconds to its first message, that message, the socket)."""
    t0 = time.perf_counter()
    ws = connect(url, open_timeout=30, max_size=None)
    first = json.loads(ws.recv(timeout=30))
    return time.perf_counter() - t0, first, ws


@dataclass
class Stalled:
    """A run whose end waits on SQLite's write lock (held from another connection)."""

    url: str
    http: httpx.Client
    warm: dict[str, Any]
    scan: dict[str, Any]
    returned: threading.Event
    stall: WriteStall


@contextmanager
def stalled_end(tmp_path: Path) -> Iterator[Stalled]:
    """A served workstation whose second run's end is stalled inside SQLite's write for
    STALL_S (the first run and a subscription to it warm the server up)."""
    data = tmp_path / "data"
    app = create_app(make_settings(data))
    with serving(app) as url, httpx.Client(base_url=url, timeout=60) as http:
        store = app.state.manager.store
        real = store.transition
        stall = WriteStall(data / "stripescan.db")
        stalled = threading.Event()
        returned = threading.Event()
        warmups: list[str] = []

        def transition(run_id: str, new: RunState, **fields: Any) -> Any:
            if new is RunState.FINISHED and warmups and run_id not in warmups \
                    and not stalled.is_set():
                stall.start()  # before the real write: it waits for the lock
                stalled.set()
                try:
                    return real(run_id, new, **fields)
                finally:
                    returned.set()
            return real(run_id, new, **fields)

        store.transition = transition  # an instance attribute: the queue's store is this one
        # A first run and a subscription to it warm the server up (its first websocket
        # handshake takes 0.1-0.2 s on this box, stall or none).
        warm = http.post("/api/scans", json=SHORT).json()
        warmups.append(warm["id"])
        wait_for(lambda: http.get(f"/api/scans/{warm['id']}").json()["status"] == "finished",
                 60, "the warm-up run")
        _subscribe(f"{url.replace('http', 'ws')}/ws/scans/{warm['id']}")[2].close()
        scan = http.post("/api/scans", json=SHORT).json()
        assert stalled.wait(60), "the run never reached its end"
        yield Stalled(url, http, warm, scan, returned, stall)


def test_health_and_a_new_subscription_answer_while_the_worker_waits_on_sqlite(
        tmp_path: Path) -> None:
    with stalled_end(tmp_path) as st:
        url, http, scan, returned, stall = st.url, st.http, st.scan, st.returned, st.stall
        health, subs = [], []
        with httpx.Client(base_url=url, timeout=30) as probe:
            for _ in range(5):
                t0 = time.perf_counter()
                assert probe.get("/api/health").status_code == 200
                health.append(time.perf_counter() - t0)
        for _ in range(3):
            subs.append(_subscribe(f"{url.replace('http', 'ws')}/ws/scans/{scan['id']}"))
        during = not returned.is_set()
        answers = [s[0] for s in subs]
        firsts = [s[1] for s in subs]
        try:
            assert max(health) < ANSWER_S, f"health {[round(h * 1e3) for h in health]} ms"
            assert max(answers) < ANSWER_S, f"subscriptions {[round(a * 1e3) for a in answers]} ms"
            assert during, "the stall ended before the checks: not measured"
            for first in firsts:
                assert first["type"] == "state" and first["scan"]["status"] == "running"
                assert [f["index"] for f in first["trace"]] == list(range(9))
            # Once the write goes through, each subscription gets the run's end.
            for _, _, ws in subs:
                end = json.loads(ws.recv(timeout=3 * STALL_S))
                assert end["type"] == "end" and end["scan"]["status"] == "finished", end
        finally:
            for _, _, ws in subs:
                ws.close()
        assert stall.released.wait(30)
        wait_for(returned.is_set, 30, "the end's write")
        assert http.get(f"/api/scans/{scan['id']}").json()["status"] == "finished"


def test_the_runs_feed_answers_while_the_worker_waits_on_sqlite(tmp_path: Path) -> None:
    """``/ws/runs`` meanwhile: its snapshot (the store's list, read off the event loop)
    within 100 ms, the stalled run running in it; its end on the feed once written."""
    with stalled_end(tmp_path) as s:
        answer, snapshot, feed = _subscribe(f"{s.url.replace('http', 'ws')}/ws/runs")
        during = not s.returned.is_set()
        try:
            assert answer < ANSWER_S, f"the runs feed {round(answer * 1e3)} ms"
            assert during, "the stall ended before the check: not measured"
            listed = {r["id"]: r["status"] for r in snapshot["data"]}
            assert listed == {s.warm["id"]: "finished", s.scan["id"]: "running"}, listed
            # Once the write goes through: the run's end (after its surface's states).
            while (change := json.loads(feed.recv(timeout=3 * STALL_S)))["event"] != "ended":
                assert change["scan"]["id"] == s.scan["id"]
            assert change["scan"]["id"] == s.scan["id"] and change["scan"]["status"] == "finished"
        finally:
            feed.close()
        assert s.stall.released.wait(30)
