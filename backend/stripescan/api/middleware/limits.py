"""Limits a request meets before any route reads its body, answered in the API's own
words (JSON ``detail``): the token of a mutating request (401), the size of its body
(413).

Both are ASGI middlewares, so they act on the headers alone: a request refused here
has no byte of its body read, let alone parsed.
"""

from __future__ import annotations

from collections.abc import Mapping

from fastapi import FastAPI, HTTPException
from starlette.datastructures import Headers
from starlette.requests import HTTPConnection
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from stripescan.api.deps import TOKEN_REQUIRED, token_ok
from stripescan.settings import Settings

MUTATING = frozenset({"POST", "PUT", "PATCH", "DELETE"})


def _close(scope: Scope) -> dict[str, str]:
    """``Connection: close`` for a request refused with its body unread: the server then
    drops the connection instead of reading (and discarding) the rest of the body."""
    headers = Headers(scope=scope)
    declared = headers.get("content-length", "0")
    pending = "chunked" in headers.get("transfer-encoding", "").lower() or declared != "0"
    return {"Connection": "close"} if pending else {}


class TokenMiddleware:
    """Refuse (401) a mutating request without the workstation's token, before its body
    is read. (The routes check it again, as a dependency, for their OpenAPI schema.)"""

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.settings = settings

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if (
            scope["type"] == "http"
            and scope["method"] in MUTATING
            and not token_ok(HTTPConnection(scope), self.settings)
        ):
            response = JSONResponse({"detail": TOKEN_REQUIRED}, status_code=401,
                                    headers={"WWW-Authenticate": "Bearer", **_close(scope)})
            await response(scope, receive, send)
            return
        await self.app(scope, receive, send)


class BodyLimitMiddleware:
    """Refuse request bodies over their path's limit: at once when Content-Length says
    so, else as soon as the streamed body passes it.

    Args:
        app: the app behind.
        max_bytes: the limit of every path not in ``per_path``.
        per_path: larger (or smaller) limits of exact paths (the image upload).
    """

    def __init__(self, app: ASGIApp, max_bytes: int,
                 per_path: Mapping[str, int] | None = None) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.per_path = dict(per_path or {})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.per_path.get(scope.get("path", ""), self.max_bytes)
        detail = f"request body larger than the {limit} bytes accepted"
        declared = Headers(scope=scope).get("content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            response = JSONResponse({"detail": detail}, status_code=413, headers=_close(scope))
            await response(scope, receive, send)
            return
        total = 0

        async def limited() -> Message:
            nonlocal total
            message = await receive()
            if message["type"] == "http.request":
                total += len(message.get("body", b""))
                if total > limit:
                    raise HTTPException(status_code=413, detail=detail)
            return message

        await self.app(scope, limited, send)


UPLOAD_PATHS = ("/api/asw", "/api/parts")
"""Paths that take a file upload (multipart) and so ``max_upload_bytes``; every other
body is JSON, held to ``max_json_bytes``."""
IMPORT_PATH = "/api/imports"
"""Takes a zip of a recording: ``max_import_bytes``."""
CALIBRATION_PATH = "/api/calibrations"
"""Takes a manifest and its images at once: ``max_calibration_bytes`` (each image is
held to ``max_upload_bytes``)."""


def add_limits(app: FastAPI, settings: Settings) -> None:
    """The token check, then the body limits, in front of ``app`` (call it before adding
    middleware that must answer first, such as CORS)."""
    app.add_middleware(
        BodyLimitMiddleware, max_bytes=settings.max_json_bytes,
        per_path={**{path: settings.max_upload_bytes for path in UPLOAD_PATHS},
                  CALIBRATION_PATH: settings.max_calibration_bytes,
                  IMPORT_PATH: settings.max_import_bytes},
    )
    app.add_middleware(TokenMiddleware, settings=settings)  # added last: it runs first
