"""The web service: FastAPI app, routes, websockets, the scan manager.

``create_app(settings)`` builds the app; its lifespan opens the store (runs a
crash left queued or running are marked interrupted), starts the 3D viewer on
exactly ``settings.viser_port`` and the scan worker, and on shutdown aborts the
running scan (it ends as aborted) and stops the viewer. The BPNN is read once,
from ``settings.models_dir``, into ``app.state.model`` (None, and /api/asw answers
503, when the folder has none). The operator UI (``settings.frontend_dir``) is
served at ``/``; it never claims an ``/api`` or ``/ws`` path, so a
wrong method there is a 405 listing the allowed ones and an unknown one a JSON 404.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match, Mount, compile_path
from starlette.types import Scope

from stripescan import __version__
from stripescan.api import viewer_proxy
from stripescan.api.middleware.guard import BrowserGuardMiddleware
from stripescan.api.middleware.limits import add_limits
from stripescan.api.routes import (
    asw,
    calibrations,
    compare,
    config,
    frames,
    health,
    imports,
    jobs,
    parts,
    previews,
    profiler,
    recipes,
    scans,
    setpoint,
    storage,
    viewer,
)
from stripescan.api.viewer_page import ViewerPage
from stripescan.api.ws import router as ws_router
from stripescan.devices import RigFactory
from stripescan.geometry.ply import vertex_count
from stripescan.service.analysis import ImageMeasurer
from stripescan.service.catalog import PartCatalog
from stripescan.service.ends import record_kept_ends
from stripescan.service.errors import Gone, InvalidRequest, NotFound, Unavailable
from stripescan.service.events import EventBus
from stripescan.service.heavy import ExportSlots, HeightMaps
from stripescan.service.manager import CRASH_ERROR, ScanManager, Viewer
from stripescan.service.ownparts import OwnParts
from stripescan.service.work import Busy, WorkPool
from stripescan.settings import Settings
from stripescan.store import DB_ERRORS, Store, TransitionError, db_message
from stripescan.stripe import BpnnModel, read_model
from stripescan.stripe.bpnn import MODEL_FILE

log = logging.getLogger(__name__)

__all__ = ["create_app"]


VIEWER_UPDATE_S = 0.5
"""Least time between two point updates of a run in the workstation's 3D view, s: the
frames in between are coalesced into one update (each re-sends the run's last, growing
chunk of points; the browser decodes it on the page's main thread)."""


def _start_viewer(settings: Settings) -> Viewer:
    from stripescan.viewer import SceneViewer

    # Loopback only: browsers reach it through the workstation's /viewer (with the
    # token), never directly (api/viewer_proxy.py).
    viewer = SceneViewer(host="127.0.0.1", port=settings.viser_port,
                         parts_dir=settings.part_dirs, min_update_interval_s=VIEWER_UPDATE_S,
                         max_points_shown=settings.viewer_max_points,
                         max_surface_faces=settings.viewer_max_faces)
    viewer.start()
    if viewer.port != settings.viser_port:
        viewer.stop()
        raise RuntimeError(
            f"the 3D viewer bound port {viewer.port}, not viser_port {settings.viser_port} "
            "(is another program using it?): free the port or choose another with --viser-port"
        )
    return viewer


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    settings: Settings = app.state.settings
    store = Store(settings.data_dir, settings.database_url, station=settings.station,
                  shared_root=settings.shared_data_root)
    viewer: Viewer | None = None
    manager: ScanManager | None = None
    warm_stop = threading.Event()
    warmer: threading.Thread | None = None
    app.state.work.stopping.clear()  # an app started again (tests) takes slow work again
    try:
        recorded = record_kept_ends(store)
        if recorded:
            log.warning("%d run end(s) the history was away for recorded now", len(recorded))
        marked = store.mark_interrupted(CRASH_ERROR, points_in=vertex_count)
        if marked:
            log.warning("%d run(s) left by a previous server marked interrupted", len(marked))
        if settings.viewer:
            viewer = _start_viewer(settings)
        manager = ScanManager(store=store, bus=EventBus(), settings=settings, viewer=viewer,
                              rigs=app.state.rigs, model=app.state.model,
                              parts=app.state.parts)
        manager.calibrations.stopping = app.state.work.stopping
        app.state.viewer = viewer
        app.state.manager = manager
        manager.start()
        # Not left running at interpreter exit: a daemon thread still inside numpy or
        # trimesh when Python finalises can abort the process.
        warmer = threading.Thread(target=app.state.parts.warm, args=(warm_stop,),
                                  name="stripescan-parts", daemon=True)
        warmer.start()
        yield
    finally:
        app.state.work.stop()  # slow requests answer 503 now (serving.py: at SIGTERM)
        warm_stop.set()
        if warmer is not None:
            # One part at most is still loading; under a CPU-bound request (a large STL's
            # rasterisation) its first import of trimesh took up to 15 s: the shutdown
            # waits a bounded share of its grace, then goes on (a daemon thread).
            await asyncio.to_thread(warmer.join, min(WARM_JOIN_S, settings.shutdown_grace_s / 5))
            if warmer.is_alive():
                log.warning("shutdown: the part catalogue was still loading a part; not waited for")
        if manager is not None:
            await asyncio.to_thread(manager.stop)
            manager.calibrations.sweep()  # what a stopped calibration left
        if viewer is not None:
            _stop_viewer(viewer)
        store.close()


def _stop_viewer(viewer: Viewer) -> None:
    stop = getattr(viewer, "stop", None)
    if stop is not None:
        try:
            stop()
        except Exception:
            log.exception("3D viewer: stop failed")


class _UiMount(Mount):
    """The operator UI at ``/``, for every path outside ``/api`` and ``/ws``."""

    def matches(self, scope: Scope) -> tuple[Match, Scope]:
        first = str(scope.get("path", "")).lstrip("/").split("/", 1)[0]
        if first in ("api", "ws"):
            return Match.NONE, {}
        return super().matches(scope)


WARM_JOIN_S = 3.0
"""The longest a shutdown waits for the part catalogue's warming thread, s (at most a
fifth of the shutdown grace)."""
SLOW_WORKERS = 2
"""Slow requests (uploads, rasterisation, calibration, height maps) run at once: the
machine has two cores, and each may hold a few hundred MB."""
SLOW_WAITING = 64
"""Slow requests that may wait for a worker; one more is 429 (Retry-After)."""
MAX_ERRORS = 20
"""A 422 lists the first 20 invalid fields and counts the others."""
HTTP_METHODS = frozenset({"get", "put", "post", "delete", "options", "head", "patch", "trace"})


def _allowed_methods(request: Request) -> str:
    """Every method the API takes on this path, from its OpenAPI paths (Starlette's 405
    lists only the first route that matched the path)."""
    path = request.scope.get("path", "")
    methods: set[str] = set()
    for template, operations in request.app.openapi()["paths"].items():
        if compile_path(template)[0].match(path):
            methods |= {m.upper() for m in operations if m in HTTP_METHODS}
    return ", ".join(sorted(methods))


def _message(errors: list[Any]) -> str:
    """One line naming each bad field: ``band_px: must be ordered ...``."""
    parts = []
    for error in errors:
        loc = [str(p) for p in error.get("loc", ())]
        if len(loc) > 1 and loc[0] in ("body", "query", "path", "header", "cookie"):
            loc = loc[1:]
        msg = str(error.get("msg", "invalid"))
        msg = msg.removeprefix("Value error, ")
        parts.append(f"{'.'.join(loc)}: {msg}")
    return "; ".join(parts)


def _error(status_code: int, detail: str, **extra: Any) -> JSONResponse:
    return JSONResponse({"detail": detail, **extra}, status_code=status_code)


async def _history_away(_: Request, exc: Exception) -> JSONResponse:
    """A read or write of the history failed (a database server away): 503 saying so."""
    return _error(503, f"the history database is unreachable: {db_message(exc)}")


def _install_error_handlers(app: FastAPI) -> None:
    for error in DB_ERRORS:
        app.add_exception_handler(error, _history_away)
    _install_request_handlers(app)


def _install_request_handlers(app: FastAPI) -> None:
    @app.exception_handler(RequestValidationError)
    async def _invalid(_: Request, exc: RequestValidationError) -> JSONResponse:
        found = exc.errors()
        errors = [
            {"loc": list(e.get("loc", ())), "msg": e.get("msg"), "type": e.get("type")}
            for e in found[:MAX_ERRORS]
        ]
        detail = _message(errors)
        if len(found) > MAX_ERRORS:
            detail += f"; and {len(found) - MAX_ERRORS} more errors"
        return _error(422, detail, errors=errors)

    @app.exception_handler(InvalidRequest)
    async def _refused(_: Request, exc: InvalidRequest) -> JSONResponse:
        return _error(422, str(exc))

    @app.exception_handler(NotFound)
    async def _not_found(_: Request, exc: NotFound) -> JSONResponse:
        return _error(404, str(exc.args[0]) if exc.args else "not found")

    @app.exception_handler(Gone)
    async def _gone(_: Request, exc: Gone) -> JSONResponse:
        return _error(410, str(exc.args[0]) if exc.args else "gone")

    @app.exception_handler(TransitionError)
    async def _conflict(_: Request, exc: TransitionError) -> JSONResponse:
        return _error(409, str(exc))

    @app.exception_handler(Busy)
    async def _busy(_: Request, exc: Busy) -> JSONResponse:
        response = _error(429, str(exc))
        response.headers["Retry-After"] = str(exc.retry_after_s or 1)
        return response

    @app.exception_handler(Unavailable)
    async def _unavailable(_: Request, exc: Unavailable) -> JSONResponse:
        response = _error(503, str(exc))
        if exc.retry_after_s is not None:
            response.headers["Retry-After"] = str(exc.retry_after_s)
        return response

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> Response:
        if exc.status_code == 405:
            headers = {**(exc.headers or {}), "Allow": _allowed_methods(request)}
            exc = StarletteHTTPException(405, exc.detail, headers=headers)
        return await http_exception_handler(request, exc)


def _read_model(settings: Settings) -> tuple[BpnnModel | None, str]:
    """The workstation's BPNN from ``settings.models_dir``, or None and why not."""
    try:
        return read_model(settings.models_dir / MODEL_FILE), ""
    except FileNotFoundError as exc:
        log.warning("%s: /api/asw answers 503 until a model is there", exc)
        return None, str(exc)


def create_app(settings: Settings | None = None, *, rigs: RigFactory | None = None) -> FastAPI:
    """The workstation's ASGI app (run it with uvicorn; its lifespan does the rest).

    Args:
        settings: the workstation's settings (default: from the environment).
        rigs: the rig factory of its scans (default: the one ``settings.rig`` names).
    """
    settings = settings if settings is not None else Settings()
    app = FastAPI(
        title="stripescan",
        version=__version__,
        summary="Line structured light scanning workstation (BPNN stripe width, adaptive "
        "exposure)",
        lifespan=_lifespan,
    )
    app.state.settings = settings
    app.state.viewer = None
    app.state.rigs = rigs
    app.state.model, app.state.model_missing = _read_model(settings)
    # The app's state: no module of service/ or api/ keeps any (tests/test_no_globals.py).
    app.state.parts = PartCatalog(settings.part_dirs)
    app.state.own_parts = OwnParts(settings)
    app.state.measurer = ImageMeasurer()
    app.state.viewer_page = ViewerPage()
    app.state.work = WorkPool(workers=SLOW_WORKERS, waiting=SLOW_WAITING)
    app.state.heightmaps = HeightMaps()
    app.state.exports = ExportSlots()
    add_limits(app, settings)  # the token, then the body size, before any body is read
    if settings.cors_origins:  # outside the limits: their 401 and 413 carry its headers
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST", "DELETE"],
            allow_headers=["Authorization", "Content-Type", "X-Stripescan-Token"],
        )
    app.add_middleware(BrowserGuardMiddleware, settings=settings)  # outermost
    _install_error_handlers(app)
    for module in (health, config, parts, recipes, scans, previews, profiler, compare,
                   setpoint, asw, calibrations, viewer, storage, imports, frames, jobs):
        app.include_router(module.router)
    app.include_router(ws_router)
    app.include_router(viewer_proxy.router)
    ui = StaticFiles(directory=settings.frontend_dir, html=True, check_dir=False)
    app.router.routes.append(_UiMount("/", app=ui, name="ui"))  # what app.mount does
    return app
