"""The 3D view through the workstation's own port: ``GET /viewer/`` serves viser's web
client, and the websocket ``/viewer`` passes its traffic to the viser server, which
listens on loopback only. So the 3D view needs the workstation's token like every
other websocket, and a workstation on a network exposes one port.

The page is opened as ``/viewer/?websocket=ws://<host>/viewer?token=<token>`` (the
operator UI does it, with the token only when the workstation has one); viser's client
otherwise derives its websocket address from the page's, without the query. It offers
no subprotocol but its own, so this is the one websocket whose token rides in the URL
(kept out of the access log, see :mod:`stripescan.api.serving`).

The proxy's own connection to viser carries the secret viser demands of it
(``viewer.proxy_headers``, :mod:`stripescan.viewer._guard`). A browser that stops
reading is dropped after ``ws_send_timeout_s``.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from pathlib import Path

import websockets
from fastapi import APIRouter, HTTPException, Request, WebSocket, status
from fastapi.responses import Response
from websockets.asyncio.client import ClientConnection, connect
from websockets.typing import Subprotocol

from stripescan.api.deps import TOKEN_REQUIRED, SettingsDep, token_ok
from stripescan.api.ws import SlowClient, deny, within

log = logging.getLogger(__name__)

router = APIRouter(tags=["viewer"])

VISER_MAX_MESSAGE = 64 * 1024 * 1024
"""Largest message taken from the viser server (it sends point clouds in chunks of a
few MB; its own limit is 50 MB)."""
VIEWER_OFF = "the 3D viewer is off (the workstation was started without it)"


def _proxy_headers(websocket: WebSocket) -> dict[str, str]:
    headers: dict[str, str] = getattr(websocket.app.state.viewer, "proxy_headers", {})
    return headers


def _viewer_port(request: Request | WebSocket) -> int | None:
    viewer = request.app.state.viewer
    return None if viewer is None else int(viewer.port)


def _client_page() -> Path:
    from stripescan.viewer import client_index_path

    return client_index_path()


@router.get("/viewer/", include_in_schema=False)
def viewer_page(request: Request) -> Response:
    """viser's web client (static; what it shows comes through the websocket), without
    its software-rendering notice (:mod:`stripescan.api.viewer_page`)."""
    if _viewer_port(request) is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=VIEWER_OFF)
    return Response(request.app.state.viewer_page.html(_client_page()), media_type="text/html",
                    headers={"Cache-Control": "no-cache"})


async def _to_browser(upstream: ClientConnection, websocket: WebSocket,
                      timeout_s: float) -> None:
    try:
        async for message in upstream:
            if isinstance(message, bytes):
                await within(websocket.send_bytes(message), timeout_s)
            else:
                await within(websocket.send_text(message), timeout_s)
    except SlowClient:
        log.info("3D viewer: a browser stopped reading; dropped")


async def _to_viser(websocket: WebSocket, upstream: ClientConnection) -> None:
    while True:
        message = await websocket.receive()
        if message["type"] == "websocket.disconnect":
            return
        if message.get("bytes") is not None:
            await upstream.send(message["bytes"])
        elif message.get("text") is not None:
            await upstream.send(message["text"])


@router.websocket("/viewer")
async def viewer_socket(websocket: WebSocket, settings: SettingsDep) -> None:
    if not token_ok(websocket, settings):
        await deny(websocket, status.HTTP_401_UNAUTHORIZED, TOKEN_REQUIRED)
        return
    port = _viewer_port(websocket)
    if port is None:
        await deny(websocket, status.HTTP_503_SERVICE_UNAVAILABLE, VIEWER_OFF)
        return
    offered = websocket.scope.get("subprotocols") or []
    protocols = [Subprotocol(p) for p in offered if p.startswith("viser-v")]
    try:
        upstream = await connect(f"ws://127.0.0.1:{port}/", subprotocols=protocols or None,
                                 additional_headers=_proxy_headers(websocket),
                                 max_size=VISER_MAX_MESSAGE, compression=None,
                                 open_timeout=5)
    except (OSError, TimeoutError, websockets.exceptions.WebSocketException) as exc:
        log.error("3D viewer: the viser server on port %d did not answer: %s", port, exc)
        await deny(websocket, status.HTTP_503_SERVICE_UNAVAILABLE,
                   "the 3D viewer does not answer")
        return
    async with upstream:
        await websocket.accept(subprotocol=upstream.subprotocol)
        tasks = [asyncio.create_task(_to_browser(upstream, websocket,
                                                 settings.ws_send_timeout_s)),
                 asyncio.create_task(_to_viser(websocket, upstream))]
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for task in tasks:
                task.cancel()
            for task in tasks:
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await task
        with contextlib.suppress(Exception):
            await websocket.close()
