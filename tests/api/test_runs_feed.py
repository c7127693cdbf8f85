"""``/ws/runs``: the runs feed the page's run store reads (issue 24): a snapshot as GET
/api/scans gives it, then every change of any run in order; a slow client gets the
latest state of each run; the guards refuse what they refuse for ``/ws/scans``."""

from __future__ import annotations

import asyncio
import base64
import json
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from starlette.testclient import WebSocketDenialResponse
from starlette.websockets import WebSocketDisconnect
from tests.api.conftest import LONG, SHORT, make_settings, start, wait_for, wait_status
from tests.api.importzips import turntable_zip

from stripescan.api import create_app
from stripescan.schemas.scans import ScanPublic
from stripescan.service.events import Message
from stripescan.service.messages import RunDeletedMessage, RunMessage, parse_message
from stripescan.service.runsfeed import FeedSubscription, RunsFeed

RANK = {"queued": 0, "running": 1, "finished": 2, "aborted": 2, "failed": 2, "interrupted": 2}


def until(ws: Any, done: Any, limit: int = 500) -> list[dict[str, Any]]:
    """Messages of the feed until ``done(message)`` holds (that one included)."""
    out: list[dict[str, Any]] = []
    for _ in range(limit):
        message = ws.receive_json()
        parse_message(json.dumps(message))  # each one is a declared message
        out.append(message)
        if done(message):
            return out
    raise AssertionError(f"no such message in {limit}: {[m['type'] for m in out]}")


def of_run(messages: list[dict[str, Any]], run_id: str) -> list[dict[str, Any]]:
    return [m for m in messages
            if (m["type"] == "run" and m["scan"]["id"] == run_id)
            or (m["type"] == "run_deleted" and m["id"] == run_id)]


def ended(run_id: str, status: str = "finished") -> Any:
    return lambda m: (m["type"] == "run" and m["scan"]["id"] == run_id
                      and m["event"] == "ended" and m["scan"]["status"] == status)


def test_the_snapshot_is_what_get_api_scans_gives(
        client: TestClient, finished_scan: dict[str, Any]) -> None:
    other = wait_status(client, start(client, SHORT)["id"])
    with client.websocket_connect("/ws/runs?limit=1") as ws:
        snapshot = ws.receive_json()
    listed = client.get("/api/scans?limit=1").json()
    assert snapshot == {"type": "runs", **listed}
    assert [s["id"] for s in snapshot["data"]] == [other["id"]] and snapshot["count"] == 2
    with client.websocket_connect("/ws/runs") as ws:
        assert ws.receive_json()["data"] == client.get("/api/scans").json()["data"]
    for bad in ("0", "501", "many"):
        with pytest.raises(WebSocketDisconnect) as refused:  # FastAPI: a policy close
            with client.websocket_connect(f"/ws/runs?limit={bad}") as ws:
                ws.receive_json()
        assert refused.value.code == 1008


def test_a_run_queued_started_ended_then_deleted_in_order(client: TestClient) -> None:
    blocker = start(client, LONG)
    wait_status(client, blocker["id"], {"running"})
    with client.websocket_connect("/ws/runs") as ws:
        snapshot = ws.receive_json()
        assert snapshot["type"] == "runs"
        assert [s["id"] for s in snapshot["data"]] == [blocker["id"]]
        scan = start(client, SHORT)
        queued = until(ws, lambda m: m["type"] == "run" and m["scan"]["id"] == scan["id"])
        assert queued[-1]["event"] == "queued" and queued[-1]["scan"]["status"] == "queued"
        assert client.post(f"/api/scans/{blocker['id']}/abort").status_code == 202
        seen = until(ws, ended(scan["id"]))
        stored = client.get(f"/api/scans/{scan['id']}").json()
        assert client.delete(f"/api/scans/{scan['id']}").status_code == 204
        seen += until(ws, lambda m: m["type"] == "run_deleted")

    mine = of_run(seen, scan["id"])
    events = [m.get("event", m["type"]) for m in mine]
    assert events[0] == "started" and events[-2:] == ["ended", "run_deleted"], events
    assert set(events[1:-2]) <= {"state"}  # building its surface, in between
    statuses = [RANK[m["scan"]["status"]] for m in mine[:-1]]
    assert statuses == sorted(statuses)  # never back
    end = mine[-2]["scan"]
    assert end == stored  # the run as the API gives it, once ended
    assert end["frames"] == 9 and end["progress"] == 1.0 and "cloud.ply" in end["files"]
    assert mine[-1] == {"type": "run_deleted", "id": scan["id"]}
    # The blocker: its abort taken (a state message saying so), then its end, before the
    # queued run started (one rig).
    theirs = of_run(seen, blocker["id"])
    assert theirs[0]["event"] == "state" and theirs[0]["scan"]["abort_requested_at"]
    assert theirs[-1]["event"] == "ended" and theirs[-1]["scan"]["status"] == "aborted"
    assert seen.index(theirs[-1]) < seen.index(mine[0])


def test_a_client_that_reads_nothing_for_a_while_gets_the_final_state(
        client: TestClient) -> None:
    with client.websocket_connect("/ws/runs") as ws:
        assert ws.receive_json()["data"] == []
        first = start(client, SHORT)
        second = start(client, SHORT)
        wait_status(client, first["id"])
        wait_status(client, second["id"])
        assert client.delete(f"/api/scans/{first['id']}").status_code == 204
        seen = until(ws, lambda m: m["type"] == "run_deleted")
    last = {}
    for m in seen:
        last[m["scan"]["id"] if m["type"] == "run" else m["id"]] = m
    assert last[first["id"]] == {"type": "run_deleted", "id": first["id"]}
    assert last[second["id"]]["scan"]["status"] == "finished"
    assert last[second["id"]]["scan"]["frames"] == 9


def test_files_deleted_and_an_import_are_changes_too(
        client: TestClient, finished_scan: dict[str, Any]) -> None:
    with client.websocket_connect("/ws/runs") as ws:
        ws.receive_json()
        r = client.delete(f"/api/scans/{finished_scan['id']}/files")
        assert r.status_code == 200
        files = until(ws, lambda m: m["type"] == "run")[-1]
        assert files["event"] == "files_deleted" and files["scan"] == r.json()
        assert files["scan"]["disk_bytes"] < finished_scan["disk_bytes"]
        r = client.post("/api/imports", files={"file": ("turn.zip", turntable_zip(frames=8),
                                                         "application/zip")})
        assert r.status_code == 201, r.text
        imported = until(ws, lambda m: m["type"] == "run")[-1]
    assert imported["event"] == "imported" and imported["scan"] == r.json()
    assert imported["scan"]["status"] == "finished"


@pytest.fixture
def guarded(tmp_path: Path) -> Any:
    with TestClient(create_app(make_settings(tmp_path / "data", token="s3cret"))) as c:
        yield c


def test_the_feed_needs_the_token_and_refuses_a_foreign_origin(guarded: TestClient) -> None:
    for url, headers in (("/ws/runs", {}), ("/ws/runs?token=wrong", {}),
                         ("/ws/runs", {"Authorization": "Bearer wrong"})):
        with pytest.raises(WebSocketDenialResponse) as denied:
            with guarded.websocket_connect(url, headers=headers):
                pass
        assert denied.value.status_code == 401
    with pytest.raises(WebSocketDenialResponse) as denied:
        with guarded.websocket_connect("/ws/runs?token=s3cret",
                                       headers={"Origin": "http://evil.example"}):
            pass
    assert denied.value.status_code == 403
    assert guarded.app.state.manager.feed.subscribers == 0  # none left behind
    with guarded.websocket_connect("/ws/runs?token=s3cret",
                                   headers={"Origin": "http://testserver"}) as ws:
        assert ws.receive_json()["type"] == "runs"
    with guarded.websocket_connect("/ws/runs", headers={"Authorization": "Bearer s3cret"}) as ws:
        assert ws.receive_json() == {"type": "runs", "data": [], "count": 0}
    # As the page offers it (frontend/api.js wsProtocols): beside "stripescan".
    offered = "stripescan-token." + base64.urlsafe_b64encode(b"s3cret").decode().rstrip("=")
    with guarded.websocket_connect("/ws/runs", subprotocols=["stripescan", offered]) as ws:
        assert ws.accepted_subprotocol == "stripescan"  # never the token back
        assert ws.receive_json()["type"] == "runs"
    wrong = "stripescan-token." + base64.urlsafe_b64encode(b"s3cre").decode().rstrip("=")
    with pytest.raises(WebSocketDenialResponse) as denied:
        with guarded.websocket_connect("/ws/runs", subprotocols=["stripescan", wrong]):
            pass
    assert denied.value.status_code == 401
    wait_for(lambda: guarded.app.state.manager.feed.subscribers == 0, 10, "unsubscribed")


def _scan(run_id: str, status: str, frames: int) -> ScanPublic:
    return ScanPublic.model_validate({
        "id": run_id, "part": "sphere", "mode": "fixed", "controller": "fixed",
        "exposure_ms": 1.0, "label": None, "status": status, "progress": frames / 100,
        "frames": frames, "points": 0, "created_at": "2026-12-25T00:00:00Z",
        "started_at": None, "ended_at": None, "error": None, "metrics": {}, "files": [],
        "comparison_id": None, "config": {}})


def test_a_mailbox_keeps_the_latest_change_of_each_run_only() -> None:
    async def run() -> list[str]:
        loop = asyncio.get_running_loop()
        feed = RunsFeed()
        sub = feed.subscribe(loop)
        for frames in range(1000):  # a reader that does not read: no backlog
            for run_id in ("a", "b", "c"):
                feed.changed("state", _scan(run_id, "running", frames))
        assert sub.pending == 3
        feed.changed("ended", _scan("a", "finished", 1000))  # now the latest change
        feed.deleted("b")
        texts = [o.text or "" for o in await asyncio.wait_for(sub.next(), 5)]
        feed.unsubscribe(sub)
        assert await asyncio.wait_for(sub.next(), 5) == []
        feed.changed("queued", _scan("d", "queued", 0))  # after it closed: not kept
        assert sub.pending == 0
        return texts

    texts = asyncio.run(run())
    got = [parse_message(t) for t in texts]
    assert [type(m) for m in got] == [RunMessage, RunMessage, RunDeletedMessage]
    c, a, b = got  # in the order of each run's latest change
    assert isinstance(c, RunMessage) and c.scan.id == "c" and c.scan.frames == 999
    assert isinstance(b, RunDeletedMessage) and b.id == "b"
    assert isinstance(a, RunMessage) and (a.event, a.scan.status.value) == ("ended", "finished")


def test_one_encoding_for_every_subscriber() -> None:
    async def run() -> None:
        loop = asyncio.get_running_loop()
        subs = [FeedSubscription(loop) for _ in range(3)]
        shared = Message(RunDeletedMessage(id="x"))
        for sub in subs:
            sub.put("x", shared)
        outs = [(await sub.next())[0] for sub in subs]
        assert all(o.text is outs[0].text for o in outs)

    asyncio.run(run())
