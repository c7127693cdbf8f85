"""How uvicorn serves the workstation: connection limits and timeouts, and a log without
tokens. ``stripescan serve`` builds its server with :func:`uvicorn_config`.

What holds (settings in :class:`stripescan.settings.Settings`):

- A connection must send a request's headers within ``header_timeout_s`` of opening
  (or of the request's first byte on a kept-alive connection); else it is answered 408
  and closed. uvicorn has no such timeout (its ``timeout_keep_alive`` runs only between
  requests): :func:`guarded_http_protocol` adds it to uvicorn's httptools protocol.
- A request may send at most :data:`MAX_HEADER_BYTES` before its headers are complete;
  beyond: 431 and the connection is closed.
- An idle kept-alive connection is closed after ``keep_alive_timeout_s``.
- At most ``max_client_connections`` connections of one client address and
  ``max_connections`` in all are open (:class:`ConnectionLimits`): a new connection over
  either closes the oldest idle one (of that client, then of any), one that has sent
  no request or waits between two; when none is idle the new one is answered 503 and
  closed. A flood of idle sockets from one address so holds at most its own share, and
  every other client is served. uvicorn's ``limit_concurrency`` (503 to everyone) is
  set above the cap, as a last guard.
- :class:`WorkstationServer` stops the app's slow-work pool (``app.state.work``) as
  soon as SIGTERM arrives: a slow request under way answers 503 then, not after the
  grace.
- A connection the server closes while the client reads none of what is left to send
  is reset once its send buffer has not shrunk for :data:`CLOSE_GRACE_S` (asyncio
  otherwise keeps it, and its file descriptor, until the client reads). With the
  websockets' ``ws_send_timeout_s`` (api/ws.py, api/viewer_proxy.py) a websocket that
  stops reading is gone after about ``ws_send_timeout_s + CLOSE_GRACE_S``.
- No log line holds the token (:mod:`stripescan.api.logredact`): the token in any
  form, and any ``token=`` value (its name or the whole query percent-encoded too), is
  replaced by ``[redacted]`` in every record of every logger.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import struct
import threading
from collections import OrderedDict
from types import FrameType
from typing import Any, cast

import uvicorn
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from stripescan.api.logredact import RedactTokens, redact, redact_tokens_in_logs
from stripescan.settings import Settings

__all__ = ["RedactTokens", "guarded_http_protocol", "redact", "redact_tokens_in_logs",
           "uvicorn_config"]

CLOSE_GRACE_S = 5.0
"""A closed connection whose send buffer does not shrink for this long is aborted, s."""
MAX_HEADER_BYTES = 64 * 1024
"""Most bytes a request may send before its headers are complete (uvicorn's httptools
protocol has no limit); over it: 431 and the connection is closed."""
TOO_LARGE = (b"HTTP/1.1 431 Request Header Fields Too Large\r\ncontent-type: text/plain\r\n"
             b"content-length: 0\r\nconnection: close\r\n\r\n")
UNAVAILABLE = (b"HTTP/1.1 503 Service Unavailable\r\ncontent-type: text/plain\r\n"
               b"content-length: 0\r\nconnection: close\r\n\r\n")
REQUEST_TIMEOUT = (b"HTTP/1.1 408 Request Timeout\r\ncontent-type: text/plain\r\n"
                   b"content-length: 0\r\nconnection: close\r\n\r\n")

class _AbortingTransport:
    """A transport whose ``close()`` becomes ``abort()`` when the client stops reading:
    its send buffer has not shrunk for ``grace_s``."""

    def __init__(self, transport: asyncio.Transport, loop: asyncio.AbstractEventLoop,
                 grace_s: float) -> None:
        self._transport = transport
        self._loop = loop
        self._grace_s = grace_s
        self._watching = False

    def close(self) -> None:
        self._transport.close()
        if not self._watching:
            self._watching = True
            self._watch(self._transport.get_write_buffer_size())

    def _watch(self, before: int) -> None:
        def check() -> None:
            left = self._transport.get_write_buffer_size()
            if left == 0:  # sent (or the connection is gone): asyncio closes it
                return
            if left >= before:
                self.reset()
            else:
                self._watch(left)

        self._loop.call_later(self._grace_s, check)

    def reset(self) -> None:
        """Drop the connection now, with a TCP reset: a plain close would leave the kernel
        holding it (its FIN queued behind the data the client never reads)."""
        sock = self._transport.get_extra_info("socket")
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        self._transport.abort()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._transport, name)


def _header_part(data: bytes) -> int:
    """How many bytes of ``data`` belong to the request's headers: up to and including
    the blank line that ends them, or all of it while they go on (a body sent with the
    headers is not counted against the header limit)."""
    end = data.find(b"\r\n\r\n")
    return len(data) if end < 0 else end + 4


class ConnectionLimits:
    """The open connections of one server, by client address (used in its event loop
    only: no lock). A connection is idle while it has sent no byte of a request and is
    sending no response; a websocket never is."""

    def __init__(self, *, per_client: int, total: int) -> None:
        self.per_client = per_client
        self.total = total
        self._clients: dict[str, OrderedDict[GuardedHttpProtocol, None]] = {}

    def admit(self, conn: GuardedHttpProtocol, client: str) -> bool:
        """Count ``conn`` in, closing the oldest idle one over a cap; False: no room."""
        mine = self._clients.setdefault(client, OrderedDict())
        self._prune(mine)
        if len(mine) >= self.per_client and not _close_oldest_idle(mine):
            return False
        if self.open() >= self.total and not any(
                _close_oldest_idle(c) for c in list(self._clients.values())):
            return False
        mine[conn] = None
        return True

    def leave(self, conn: GuardedHttpProtocol, client: str) -> None:
        mine = self._clients.get(client)
        if mine is not None:
            mine.pop(conn, None)
            if not mine:
                del self._clients[client]

    def open(self) -> int:
        """Open connections (the closed ones left out now)."""
        for mine in list(self._clients.values()):
            self._prune(mine)
        return sum(len(c) for c in self._clients.values())

    @staticmethod
    def _prune(mine: OrderedDict[GuardedHttpProtocol, None]) -> None:
        for conn in [c for c in mine if c.closed]:  # websockets: closed without telling us
            del mine[conn]


def _close_oldest_idle(conns: OrderedDict[GuardedHttpProtocol, None]) -> bool:
    for conn in conns:
        if conn.idle:
            del conns[conn]
            conn.close_idle()
            return True
    return False


class GuardedHttpProtocol(HttpToolsProtocol):
    """uvicorn's httptools protocol with a header timeout, a header size limit,
    connection caps per client and in all, and closes that reset a connection whose
    client does not read (the limits: the class attributes, set by
    :func:`guarded_http_protocol`)."""

    header_timeout_s: float = 10.0
    close_grace_s: float = CLOSE_GRACE_S
    limits: ConnectionLimits | None = None
    _header_timer: asyncio.TimerHandle | None = None
    _header_bytes = 0
    _header_tail = b""
    _upgraded = False
    _client_key = ""

    @property
    def idle(self) -> bool:
        """No request under way: none begun, or between two on a kept-alive connection."""
        return (not self._upgraded and not self.transport.is_closing()
                and (self.cycle is None or self.cycle.response_complete)
                and not (self._header_timer is not None and self._header_bytes > 0))

    @property
    def closed(self) -> bool:
        return bool(self.transport.is_closing())

    def close_idle(self) -> None:
        """Close this idle connection for a newer one (a cap): it no longer counts."""
        self.connections.discard(self)
        self._disarm()
        self.transport.close()

    def handle_websocket_upgrade(self) -> None:
        self._upgraded = True
        super().handle_websocket_upgrade()

    def data_received(self, data: bytes) -> None:
        if self._header_timer is not None:
            self._header_bytes += _header_part(self._header_tail + data) - len(self._header_tail)
            self._header_tail = data[-3:]
            if self._header_bytes > MAX_HEADER_BYTES:
                self._disarm()
                self._refuse(TOO_LARGE)
                return
        super().data_received(data)

    def connection_made(self, transport: asyncio.BaseTransport) -> None:  # type: ignore[override]
        wrapped = _AbortingTransport(cast(asyncio.Transport, transport), self.loop,
                                     self.close_grace_s)
        super().connection_made(cast(asyncio.Transport, wrapped))
        if self.limits is not None:
            peer = transport.get_extra_info("peername")
            self._client_key = str(peer[0]) if isinstance(peer, tuple) and peer else ""
            if not self.limits.admit(self, self._client_key):
                self.connections.discard(self)
                self.transport.write(UNAVAILABLE)
                self.transport.close()
                return
        self._arm()

    def on_message_begin(self) -> None:
        super().on_message_begin()
        self._arm()

    def on_headers_complete(self) -> None:
        self._disarm()
        super().on_headers_complete()

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        if self.limits is not None:
            self.limits.leave(self, self._client_key)
        super().connection_lost(exc)

    def _arm(self) -> None:
        if self._header_timer is None:
            self._header_bytes = 0
            self._header_tail = b""
            self._header_timer = self.loop.call_later(self.header_timeout_s, self._timed_out)

    def _disarm(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _timed_out(self) -> None:
        self._header_timer = None
        self._refuse(REQUEST_TIMEOUT)

    def _refuse(self, response: bytes) -> None:
        """Answer ``response`` (unless another is under way) and close."""
        if self.transport.is_closing():
            return
        if self.cycle is None or self.cycle.response_complete:
            self.transport.write(response)
        self.transport.close()



def guarded_http_protocol(header_timeout_s: float, close_grace_s: float = CLOSE_GRACE_S,
                          limits: ConnectionLimits | None = None) -> type[asyncio.Protocol]:
    """:class:`GuardedHttpProtocol` with these limits (uvicorn's ``http`` option)."""
    return type("GuardedHttpProtocol", (GuardedHttpProtocol,),
                {"header_timeout_s": header_timeout_s, "close_grace_s": close_grace_s,
                 "limits": limits})


class WorkstationServer(uvicorn.Server):
    """uvicorn's server; at SIGTERM (or SIGINT) it also stops the app's slow-work pool,
    so slow requests answer 503 at once and the shutdown keeps its grace."""

    def handle_exit(self, sig: int, frame: FrameType | None) -> None:
        super().handle_exit(sig, frame)
        work = getattr(getattr(self.config.app, "state", None), "work", None)
        if work is not None:  # from a thread: the signal may interrupt a holder of its lock
            threading.Thread(target=work.stop, name="stripescan-stop", daemon=True).start()


def uvicorn_config(app: Any, settings: Settings, **options: Any) -> uvicorn.Config:
    """The uvicorn configuration of the workstation ``app`` (``options`` on top)."""
    values: dict[str, Any] = {
        "host": settings.host,
        "port": settings.port,
        "http": guarded_http_protocol(settings.header_timeout_s, limits=ConnectionLimits(
            per_client=settings.max_client_connections, total=settings.max_connections)),
        "timeout_keep_alive": settings.keep_alive_timeout_s,
        "limit_concurrency": settings.max_connections + 64,
        "timeout_graceful_shutdown": int(settings.connections_grace_s),
        # Previews are JPEG: compressing them again for every viewer costs CPU, saves nothing.
        "ws_per_message_deflate": False,
    }
    config = uvicorn.Config(app, **{**values, **options})
    redact_tokens_in_logs(settings.token)
    return config
