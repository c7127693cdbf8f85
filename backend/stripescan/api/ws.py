"""Websockets ``/ws/scans/{id}`` (a run's live frames, previews and end) and ``/ws/runs``
(every run's changes, for the page's run store).

On connect: ``state`` (the run and its compact trace so far); then ``frame`` (or
batched ``frames``) messages, ``preview`` + one binary JPEG at most
``preview_fps`` a second, ``state`` again when a queued run starts, and ``end``,
after which the server closes the socket. ``/ws/runs``: ``runs`` (the newest runs, as
GET /api/scans gives them), then ``run`` (a run changed, with the run) and
``run_deleted`` messages until the client or the server goes away (1013 when the feed may
have missed another station's changes: the client reconnects for a fresh snapshot).
See docs/api.md.

A client that stops reading is dropped: a message that waits longer than
``ws_send_timeout_s`` to be sent ends the stream (the server then drops the
connection, see :mod:`stripescan.api.serving`).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Awaitable
from functools import partial
from typing import Annotated, Any

from fastapi import APIRouter, Query, WebSocket, WebSocketDisconnect
from fastapi.responses import JSONResponse

from stripescan.api.deps import (
    TOKEN_REQUIRED,
    WS_SUBPROTOCOL,
    ManagerDep,
    SettingsDep,
    token_ok,
)
from stripescan.service.errors import NotFound
from stripescan.service.events import Outgoing, Subscription
from stripescan.service.manager import ScanManager
from stripescan.service.messages import EndMessage, RunsMessage, StateMessage
from stripescan.service.runsfeed import FeedSubscription
from stripescan.store import DB_ERRORS, db_message

log = logging.getLogger(__name__)

router = APIRouter(tags=["websocket"])

CLOSE_NORMAL = 1000
CLOSE_GOING_AWAY = 1001
CLOSE_POLICY = 1008
CLOSE_TRY_AGAIN = 1013
"""The client fell too far behind: reconnect for a fresh state."""
RESYNC = "changes may have been missed: reconnect for a fresh snapshot"
"""Why `/ws/runs` closes with 1013 after the feed lost another station's changes."""


async def deny(websocket: WebSocket, status_code: int, detail: str) -> None:
    """Answer the handshake with an HTTP error (or a policy close without the extension)."""
    try:
        await websocket.send_denial_response(
            JSONResponse({"detail": detail}, status_code=status_code)
        )
    except RuntimeError:
        await websocket.close(code=CLOSE_POLICY, reason=detail[:120])


class SlowClient(Exception):
    """A websocket message waited longer than the send timeout: the client does not read."""


async def within(send: Awaitable[None], timeout_s: float) -> None:
    """Await one websocket send, at most ``timeout_s`` (SlowClient after it)."""
    try:
        async with asyncio.timeout(timeout_s):  # a timer, not a task per message
            await send
    except TimeoutError:
        raise SlowClient from None


def _send(websocket: WebSocket, item: Outgoing) -> Awaitable[None]:
    if item.binary is not None:
        return websocket.send_bytes(item.binary)
    return websocket.send_text(item.text or "")


def accept_subprotocol(websocket: WebSocket) -> str | None:
    """``stripescan`` when the client offered it (it offers its token beside it)."""
    offered = websocket.scope.get("subprotocols") or []
    return WS_SUBPROTOCOL if WS_SUBPROTOCOL in offered else None


async def _watch_disconnect(websocket: WebSocket, sub: Subscription | FeedSubscription) -> None:
    """Read (and ignore) what the client sends, so a vanished client ends the stream."""
    try:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                break
    except (WebSocketDisconnect, RuntimeError):
        pass
    finally:
        sub.close()


async def _subscribe(manager: ScanManager,
                     scan_id: str) -> tuple[Subscription, StateMessage, EndMessage | None]:
    """``manager.subscribe`` in the loop's thread pool: it may read the run's files
    (frames.csv, its folder), and the event loop never waits on a lock or a disk. A
    handler cancelled meanwhile (the server stops) drops the subscription it got."""
    loop = asyncio.get_running_loop()
    pending = loop.run_in_executor(None, manager.subscribe, scan_id, loop)
    try:
        return await asyncio.shield(pending)
    except asyncio.CancelledError:
        def drop(done: asyncio.Future[Any]) -> None:
            if not done.cancelled() and done.exception() is None:
                manager.unsubscribe(done.result()[0])

        pending.add_done_callback(drop)
        raise


@router.websocket("/ws/scans/{scan_id}")
async def stream_scan(
    websocket: WebSocket, scan_id: str, manager: ManagerDep, settings: SettingsDep
) -> None:
    if not token_ok(websocket, settings):
        await deny(websocket, 401, TOKEN_REQUIRED)
        return
    try:
        sub, state, end = await _subscribe(manager, scan_id)
    except NotFound as exc:
        await deny(websocket, 404, str(exc))
        return
    watcher: asyncio.Task[None] | None = None
    timeout_s = settings.ws_send_timeout_s
    try:
        await websocket.accept(subprotocol=accept_subprotocol(websocket))
        await within(websocket.send_json(state.model_dump(mode="json")), timeout_s)
        if end is not None:
            await within(websocket.send_json(end.model_dump(mode="json")), timeout_s)
            await within(websocket.close(code=CLOSE_NORMAL), timeout_s)
            return
        watcher = asyncio.create_task(_watch_disconnect(websocket, sub))
        await _stream(websocket, sub, timeout_s)
        await _close(websocket, sub, watcher, timeout_s)
    except SlowClient:
        log.info("websocket of run %s: the client stopped reading; dropped", scan_id)
    except (WebSocketDisconnect, RuntimeError):
        pass  # the client went away while we sent
    finally:
        manager.unsubscribe(sub)
        if watcher is not None:
            watcher.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await watcher


async def _stream(websocket: WebSocket, sub: Subscription, timeout_s: float) -> None:
    """Send what the subscription gets until the run ends or the stream is cut."""
    while True:
        batch = await sub.next()
        if not batch:
            return
        for item in batch:
            await within(_send(websocket, item), timeout_s)
        if sub.ended:
            return


async def _close(websocket: WebSocket, sub: Subscription, watcher: asyncio.Task[None],
                 timeout_s: float) -> None:
    """Close the socket with the code that says why the stream ended (nothing to do when
    the client already went away)."""
    if sub.overflowed:
        close = websocket.close(code=CLOSE_TRY_AGAIN, reason="client too slow: reconnect")
    elif sub.ended:
        close = websocket.close(code=CLOSE_NORMAL)
    elif not watcher.done():
        close = websocket.close(code=CLOSE_GOING_AWAY, reason="server shutting down")
    else:
        return
    await within(close, timeout_s)


async def _snapshot(manager: ScanManager, limit: int) -> RunsMessage:
    """The newest runs as GET /api/scans gives them, read in the loop's thread pool (the
    store and the runs' folders: the event loop never waits on a lock or a disk), on a
    connection of its own (``now``: not behind a write the worker waits in)."""
    loop = asyncio.get_running_loop()
    listed = await loop.run_in_executor(None, partial(manager.list_scans, limit=limit, now=True))
    return RunsMessage(data=listed.data, count=listed.count)


@router.websocket("/ws/runs")
async def stream_runs(
    websocket: WebSocket, manager: ManagerDep, settings: SettingsDep,
    limit: Annotated[int, Query(ge=1, le=500)] = 100,
) -> None:
    """Every run's changes: the ``runs`` snapshot (the newest ``limit`` runs), then a
    ``run`` or ``run_deleted`` message per change, the latest change of each run only
    for a client that reads slowly (service/runsfeed.py)."""
    if not token_ok(websocket, settings):
        await deny(websocket, 401, TOKEN_REQUIRED)
        return
    sub = manager.feed.subscribe(asyncio.get_running_loop())  # before the snapshot: no
    watcher: asyncio.Task[None] | None = None  # change between the two is lost
    timeout_s = settings.ws_send_timeout_s
    try:
        try:
            snapshot = await _snapshot(manager, limit)
        except DB_ERRORS as exc:
            await deny(websocket, 503, f"the history database is unreachable: {db_message(exc)}")
            return
        await websocket.accept(subprotocol=accept_subprotocol(websocket))
        await within(websocket.send_text(snapshot.model_dump_json()), timeout_s)
        watcher = asyncio.create_task(_watch_disconnect(websocket, sub))
        while batch := await sub.next():
            for item in batch:
                await within(_send(websocket, item), timeout_s)
        if not watcher.done():  # the feed closed: a resync, or the server stops
            close = (websocket.close(code=CLOSE_TRY_AGAIN, reason=RESYNC) if sub.resync else
                     websocket.close(code=CLOSE_GOING_AWAY, reason="server shutting down"))
            await within(close, timeout_s)
    except SlowClient:
        log.info("websocket /ws/runs: the client stopped reading; dropped")
    except (WebSocketDisconnect, RuntimeError):
        pass  # the client went away while we sent
    finally:
        manager.feed.unsubscribe(sub)
        if watcher is not None:
            watcher.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await watcher
