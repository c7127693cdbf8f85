"""Typed dependencies of the routes: the settings, the manager, the model, the token check."""

from __future__ import annotations

import base64
import binascii
import hmac
from typing import Annotated

from fastapi import Depends, HTTPException, status
from starlette.requests import HTTPConnection

from stripescan.service.catalog import PartCatalog
from stripescan.service.errors import Unavailable
from stripescan.service.heavy import ExportSlots, HeightMaps
from stripescan.service.manager import ScanManager, Viewer
from stripescan.service.ownparts import OwnParts
from stripescan.service.work import WorkPool
from stripescan.settings import Settings
from stripescan.stripe import BpnnModel

TOKEN_HEADER = "X-Stripescan-Token"
TOKEN_QUERY = "token"
TOKEN_SUBPROTOCOL = "stripescan-token."
"""A websocket may offer the token as the subprotocol ``stripescan-token.<base64url of
the token, unpadded>`` (the operator UI does: no token in its URLs); the server then
selects :data:`WS_SUBPROTOCOL`, which the client offers beside it."""
WS_SUBPROTOCOL = "stripescan"
AMBIGUOUS = object()
"""The request carries the token more than once in its query: refused."""


def get_settings(conn: HTTPConnection) -> Settings:
    settings: Settings = conn.app.state.settings
    return settings


def get_manager(conn: HTTPConnection) -> ScanManager:
    manager: ScanManager = conn.app.state.manager
    return manager


def get_viewer(conn: HTTPConnection) -> Viewer | None:
    viewer: Viewer | None = conn.app.state.viewer
    return viewer


def get_model(conn: HTTPConnection) -> BpnnModel:
    """The BPNN read at start-up from ``Settings.models_dir``.

    Raises:
        Unavailable: the models directory has no model (503).
    """
    model: BpnnModel | None = conn.app.state.model
    if model is None:
        raise Unavailable(conn.app.state.model_missing)
    return model


def get_parts(conn: HTTPConnection) -> PartCatalog:
    parts: PartCatalog = conn.app.state.parts
    return parts


def get_own_parts(conn: HTTPConnection) -> OwnParts:
    own: OwnParts = conn.app.state.own_parts
    return own


def get_work(conn: HTTPConnection) -> WorkPool:
    work: WorkPool = conn.app.state.work
    return work


def get_heightmaps(conn: HTTPConnection) -> HeightMaps:
    maps: HeightMaps = conn.app.state.heightmaps
    return maps


def get_exports(conn: HTTPConnection) -> ExportSlots:
    exports: ExportSlots = conn.app.state.exports
    return exports


SettingsDep = Annotated[Settings, Depends(get_settings)]
PartsDep = Annotated[PartCatalog, Depends(get_parts)]
OwnPartsDep = Annotated[OwnParts, Depends(get_own_parts)]
WorkDep = Annotated[WorkPool, Depends(get_work)]
HeightMapsDep = Annotated[HeightMaps, Depends(get_heightmaps)]
ExportsDep = Annotated[ExportSlots, Depends(get_exports)]
ManagerDep = Annotated[ScanManager, Depends(get_manager)]
ViewerDep = Annotated[Viewer | None, Depends(get_viewer)]
ModelDep = Annotated[BpnnModel, Depends(get_model)]


def _subprotocol_token(conn: HTTPConnection) -> str | None:
    offered = conn.scope.get("subprotocols") or []
    for protocol in offered:
        if protocol.startswith(TOKEN_SUBPROTOCOL):
            encoded = protocol[len(TOKEN_SUBPROTOCOL):]
            try:
                return base64.urlsafe_b64decode(encoded + "=" * (-len(encoded) % 4)).decode()
            except (binascii.Error, UnicodeDecodeError):
                return ""
    return None


def presented_token(conn: HTTPConnection) -> str | object | None:
    """The token a request carries: ``Authorization: Bearer``, the X header, the websocket
    subprotocol or ``?token=`` (:data:`AMBIGUOUS` when the query repeats it)."""
    auth = conn.headers.get("authorization", "")
    scheme, _, value = auth.partition(" ")
    if scheme.lower() == "bearer" and value.strip():
        return value.strip()
    header = conn.headers.get(TOKEN_HEADER) or _subprotocol_token(conn)
    if header:
        return header
    queried = conn.query_params.getlist(TOKEN_QUERY)
    if len(queried) > 1:
        return AMBIGUOUS
    return queried[0] if queried else None


def token_ok(conn: HTTPConnection, settings: Settings) -> bool:
    """True when no token is set or the request carries the right one, once."""
    if settings.token is None:
        return True
    given = presented_token(conn)
    if not isinstance(given, str):
        return False
    return hmac.compare_digest(given.encode(), settings.token.get_secret_value().encode())


TOKEN_REQUIRED = (
    "a valid token is required (Authorization: Bearer <token>, "
    f"{TOKEN_HEADER}: <token>, or ?{TOKEN_QUERY}=<token>)"
)


def require_token(conn: HTTPConnection, settings: SettingsDep) -> None:
    """Refuse (401) a mutating request without the workstation's token, when one is set."""
    if not token_ok(conn, settings):
        raise HTTPException(
            status_code=status.HTTP_401_UNAUTHORIZED,
            detail=TOKEN_REQUIRED,
            headers={"WWW-Authenticate": "Bearer"},
        )


TokenDep = Annotated[None, Depends(require_token)]
