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
- At most ``max_connections`` connections (and tasks) are served; requests beyond are
  answered 503 (uvicorn's ``limit_concurrency``).
- A connection the server closes while the client reads none of what is left to send
  is reset once its send buffer has not shrunk for :data:`CLOSE_GRACE_S` (asyncio
  otherwise keeps it, and its file descriptor, until the client reads). With the
  websockets' ``ws_send_timeout_s`` (api/ws.py, api/viewer_proxy.py) a websocket that
  stops reading is gone after about ``ws_send_timeout_s + CLOSE_GRACE_S``.
- ``?token=`` (also percent-encoded inside another parameter, as in the 3D view's
  page address) is replaced by ``token=[redacted]`` in uvicorn's access and error logs.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import re
import socket
import struct
from typing import Any, cast

import uvicorn
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from stripescan.settings import Settings

CLOSE_GRACE_S = 5.0
"""A closed connection whose send buffer does not shrink for this long is aborted, s."""
MAX_HEADER_BYTES = 64 * 1024
"""Most bytes a request may send before its headers are complete (uvicorn's httptools
protocol has no limit); over it: 431 and the connection is closed."""
TOO_LARGE = (b"HTTP/1.1 431 Request Header Fields Too Large\r\ncontent-type: text/plain\r\n"
             b"content-length: 0\r\nconnection: close\r\n\r\n")
REQUEST_TIMEOUT = (b"HTTP/1.1 408 Request Timeout\r\ncontent-type: text/plain\r\n"
                   b"content-length: 0\r\nconnection: close\r\n\r\n")
_TOKEN_RE = re.compile(r"(?i)((?:^|[?&;])token=)[^&;\s\"]*|((?:%3F|%26)token%3D)(?:(?!%26)[^&\s\"])*")


def redact(text: str) -> str:
    """``text`` with every ``token=`` value (plain or percent-encoded) replaced."""
    return _TOKEN_RE.sub(lambda m: (m.group(1) or m.group(2)) + "[redacted]", text)


class RedactTokens(logging.Filter):
    """Redacts ``token=`` in a record's arguments (uvicorn formats the path from them)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.args, tuple):
            record.args = tuple(redact(a) if isinstance(a, str) else a for a in record.args)
        if isinstance(record.msg, str):
            record.msg = redact(record.msg)
        return True


def redact_tokens_in_logs() -> None:
    """Add :class:`RedactTokens` to uvicorn's access and error loggers (once)."""
    for name in ("uvicorn.access", "uvicorn.error"):
        logger = logging.getLogger(name)
        if not any(isinstance(f, RedactTokens) for f in logger.filters):
            logger.addFilter(RedactTokens())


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


class GuardedHttpProtocol(HttpToolsProtocol):
    """uvicorn's httptools protocol with a header timeout, a header size limit and
    closes that reset a connection whose client does not read (the limits: the class
    attributes, set by :func:`guarded_http_protocol`)."""

    header_timeout_s: float = 10.0
    close_grace_s: float = CLOSE_GRACE_S
    _header_timer: asyncio.TimerHandle | None = None
    _header_bytes = 0
    _header_tail = b""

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
        self._arm()

    def on_message_begin(self) -> None:
        super().on_message_begin()
        self._arm()

    def on_headers_complete(self) -> None:
        self._disarm()
        super().on_headers_complete()

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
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



def guarded_http_protocol(header_timeout_s: float, close_grace_s: float = CLOSE_GRACE_S
                          ) -> type[asyncio.Protocol]:
    """:class:`GuardedHttpProtocol` with these limits (uvicorn's ``http`` option)."""
    return type("GuardedHttpProtocol", (GuardedHttpProtocol,),
                {"header_timeout_s": header_timeout_s, "close_grace_s": close_grace_s})


def uvicorn_config(app: Any, settings: Settings, **options: Any) -> uvicorn.Config:
    """The uvicorn configuration of the workstation ``app`` (``options`` on top)."""
    values: dict[str, Any] = {
        "host": settings.host,
        "port": settings.port,
        "http": guarded_http_protocol(settings.header_timeout_s),
        "timeout_keep_alive": settings.keep_alive_timeout_s,
        "limit_concurrency": settings.max_connections,
        "timeout_graceful_shutdown": int(settings.connections_grace_s),
        # Previews are JPEG: compressing them again for every viewer costs CPU, saves nothing.
        "ws_per_message_deflate": False,
    }
    config = uvicorn.Config(app, **{**values, **options})
    redact_tokens_in_logs()
    return config
