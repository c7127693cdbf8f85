"""What a browser may do with the workstation: the ``Host`` and ``Origin`` checks and the
security headers of every response (one ASGI middleware, outermost).

- ``Host`` must be a name of this workstation: ``localhost``, an IP address (a browser
  sends one only to the address it names), the bind host or one of ``allowed_hosts``.
  Any other name is refused with 400, so a page that rebinds its own DNS name to the
  workstation's address (DNS rebinding) reads nothing.
- ``Origin``, where a request carries one, must be the workstation's own origin (its
  host and port are the request's ``Host``), one of ``allowed_origins`` or of
  ``cors_origins``; otherwise every websocket and every POST, PUT, PATCH and DELETE is
  refused with 403. Browsers send ``Origin`` on both; a request without one (curl, a
  script) is not a browser's cross-site request and goes on.
- Every HTTP response carries ``Content-Security-Policy`` (the UI loads its own files
  only; viser's one-file client at ``/viewer/`` needs inline script and eval),
  ``X-Frame-Options: SAMEORIGIN`` (the UI frames ``/viewer/``),
  ``X-Content-Type-Options: nosniff`` and ``Referrer-Policy: no-referrer``; a redirect's
  ``Location`` names no host (a path), whatever ``Host`` said.
"""

from __future__ import annotations

import ipaddress
from types import MappingProxyType
from urllib.parse import urlsplit, urlunsplit

from starlette.datastructures import Headers, MutableHeaders
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send
from starlette.websockets import WebSocket

from stripescan.settings import Settings

SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
UI_CSP = ("default-src 'self'; img-src 'self' data: blob:; object-src 'none'; "
          "base-uri 'none'; form-action 'self'; frame-ancestors 'self'")
VIEWER_CSP = ("default-src 'self'; script-src 'self' 'unsafe-inline' 'unsafe-eval' "
              "'wasm-unsafe-eval' blob:; style-src 'self' 'unsafe-inline'; "
              "img-src 'self' data: blob:; font-src 'self' data:; worker-src 'self' blob:; "
              "connect-src 'self' data: blob:; object-src 'none'; base-uri 'none'; "
              "frame-ancestors 'self'")
COMMON_HEADERS = MappingProxyType({
    "x-frame-options": "SAMEORIGIN",
    "x-content-type-options": "nosniff",
    "referrer-policy": "no-referrer",
})
REDIRECTS = frozenset({301, 302, 303, 307, 308})


def host_name(host: str) -> str:
    """The name in a ``Host`` header, lower case, without port or brackets."""
    host = host.strip().lower()
    if host.startswith("["):
        return host[1:].partition("]")[0]
    name, _, port = host.rpartition(":")
    return name.rstrip(".") if name and port.isdigit() else host.rstrip(".")


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


class BrowserGuardMiddleware:
    """Refuse foreign ``Host`` names (400) and cross-site origins (403); add the security
    headers (see the module docstring)."""

    def __init__(self, app: ASGIApp, *, settings: Settings) -> None:
        self.app = app
        self.hosts = {host_name(h) for h in (*settings.allowed_hosts, settings.host)}
        self.hosts.add("localhost")
        self.origins = {o.rstrip("/").lower() for o in
                        (*settings.allowed_origins, *settings.cors_origins)}

    def refusal(self, scope: Scope) -> tuple[int, str] | None:
        """(status, detail) when the request must be refused, else None."""
        headers = Headers(scope=scope)
        host = headers.get("host")
        if host is not None:
            name = host_name(host)
            if not (name in self.hosts or _is_ip(name)):
                return 400, (f"Host {host!r} is not a name of this workstation "
                             "(add it to allowed_hosts to serve it)")
        if scope["type"] == "http" and scope["method"] in SAFE_METHODS:
            return None
        origin = headers.get("origin")
        if origin is None or self._own_origin(origin, host):
            return None
        return 403, (f"cross-origin request refused: Origin {origin!r} is not this "
                     "workstation's (add it to allowed_origins to allow it)")

    def _own_origin(self, origin: str, host: str | None) -> bool:
        if origin.rstrip("/").lower() in self.origins:
            return True
        parts = urlsplit(origin.strip())
        return (host is not None and parts.scheme in ("http", "https")
                and parts.netloc.lower() == host.strip().lower())

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        refused = self.refusal(scope)
        if scope["type"] == "websocket":
            if refused is None:
                await self.app(scope, receive, send)
            else:
                await _deny_websocket(WebSocket(scope, receive, send), *refused)
            return
        send = _with_headers(scope, send)
        if refused is None:
            await self.app(scope, receive, send)
        else:
            await JSONResponse({"detail": refused[1]}, status_code=refused[0])(
                scope, receive, send)


async def _deny_websocket(websocket: WebSocket, status_code: int, detail: str) -> None:
    """Answer the handshake with an HTTP error (a policy close without the extension)."""
    try:
        await websocket.send_denial_response(
            JSONResponse({"detail": detail}, status_code=status_code))
    except RuntimeError:
        await websocket.close(code=1008, reason=detail[:120])


def _with_headers(scope: Scope, send: Send) -> Send:
    """``send`` that adds the security headers and makes a redirect's Location a path."""
    csp = VIEWER_CSP if str(scope.get("path", "")).startswith("/viewer/") else UI_CSP

    async def wrapped(message: Message) -> None:
        if message["type"] == "http.response.start":
            headers = MutableHeaders(scope=message)
            for name, value in (*COMMON_HEADERS.items(), ("content-security-policy", csp)):
                headers.setdefault(name, value)
            location = headers.get("location")
            if message["status"] in REDIRECTS and location is not None:
                parts = urlsplit(location)
                headers["location"] = urlunsplit(("", "", parts.path or "/", parts.query,
                                                  parts.fragment))
        await send(message)

    return wrapped
