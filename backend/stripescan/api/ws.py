"""Websocket ``/ws/scans/{id}``: a run's live frames, previews and end.

On connect: ``state`` (the run and its compact trace so far); then ``frame`` (or
batched ``frames``) messages, ``preview`` + one binary JPEG at most
``preview_fps`` a second, ``state`` again when a queued run starts, and ``end``,
after which the server closes the socket. See docs/api.md.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from fastapi.responses import JSONResponse

from stripescan.api.deps import TOKEN_REQUIRED, ManagerDep, SettingsDep, token_ok
from stripescan.api.errors import NotFound
from stripescan.api.events import Subscription

log = logging.getLogger(__name__)

router = APIRouter(tags=["websocket"])

CLOSE_NORMAL = 1000
CLOSE_GOING_AWAY = 1001
CLOSE_POLICY = 1008
CLOSE_TRY_AGAIN = 1013
"""The client fell too far behind: reconnect for a fresh state."""


async def deny(websocket: WebSocket, status_code: int, detail: str) -> None:
    """Answer the handshake with an HTTP error (or a policy close without the extension)."""
    try:
        await websocket.send_denial_response(
            JSONResponse({"detail": detail}, status_code=status_code)
        )
    except RuntimeError:
        await websocket.close(code=CLOSE_POLICY, reason=detail[:120])


async def _watch_disconnect(websocket: WebSocket, sub: Subscription) -> None:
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


@router.websocket("/ws/scans/{scan_id}")
async def stream_scan(
    websocket: WebSocket, scan_id: str, manager: ManagerDep, settings: SettingsDep
) -> None:
    if not token_ok(websocket, settings):
        await deny(websocket, 401, TOKEN_REQUIRED)
        return
    loop = asyncio.get_running_loop()
    try:
        sub, state, end = manager.subscribe(scan_id, loop)
    except NotFound as exc:
        await deny(websocket, 404, str(exc))
        return
    watcher: asyncio.Task[None] | None = None
    try:
        await websocket.accept()
        await websocket.send_json(state.model_dump(mode="json"))
        if end is not None:
            await websocket.send_json(end.model_dump(mode="json"))
            await websocket.close(code=CLOSE_NORMAL)
            return
        watcher = asyncio.create_task(_watch_disconnect(websocket, sub))
        while True:
            batch = await sub.next()
            if not batch:
                break
            for item in batch:
                if item.binary is not None:
                    await websocket.send_bytes(item.binary)
                elif item.text is not None:
                    await websocket.send_text(item.text)
            if sub.ended:
                break
        if sub.overflowed:
            await websocket.close(code=CLOSE_TRY_AGAIN, reason="client too slow: reconnect")
        elif sub.ended:
            await websocket.close(code=CLOSE_NORMAL)
        elif not watcher.done():
            await websocket.close(code=CLOSE_GOING_AWAY, reason="server shutting down")
    except (WebSocketDisconnect, RuntimeError):
        pass  # the client went away while we sent
    finally:
        manager.unsubscribe(sub)
        if watcher is not None:
            watcher.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await watcher
