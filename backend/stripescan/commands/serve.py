"""``stripescan serve``: the workstation (API, operator UI, 3D view).

Settings come from the environment (``STRIPESCAN_*``, see
:mod:`stripescan.settings`); the options given here win. A host other than
127.0.0.1 needs a token. Both ports are checked before anything starts.
"""

from __future__ import annotations

import argparse
import socket
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from stripescan.commands import UsageError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", help="address to bind (default 127.0.0.1; others need --token)")
    parser.add_argument("--port", type=int, help="API and UI port (default 8000)")
    parser.add_argument("--viser-port", type=int, help="3D viewer port (default 8080)")
    parser.add_argument("--data-dir", type=Path, help="where runs are kept (default ./data)")
    parser.add_argument(
        "--token", help="secret that mutating requests and websockets must carry"
    )
    parser.add_argument(
        "--fast", action="store_true", help="run scans as fast as possible, not at the frame rate"
    )
    parser.add_argument(
        "--log-level", default="info", choices=("debug", "info", "warning", "error"),
        help="uvicorn log level (default info)",
    )


def settings_from_args(args: argparse.Namespace) -> Any:
    """Settings from the environment with the given options on top (UsageError if unsafe)."""
    from stripescan.settings import Settings

    given: dict[str, Any] = {
        key: value
        for key, value in (
            ("host", args.host),
            ("port", args.port),
            ("viser_port", args.viser_port),
            ("data_dir", args.data_dir),
            ("token", args.token),
        )
        if value is not None
    }
    if args.fast:
        given["realtime"] = False
    try:
        return Settings(**given)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first.get("loc", ()))
        msg = str(first.get("msg", "invalid")).removeprefix("Value error, ")
        raise UsageError(f"{where}: {msg}" if where else msg) from None


def check_port_free(host: str, port: int, what: str) -> None:
    """Raise UsageError unless ``port`` can be bound on ``host`` now."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError as exc:
            raise UsageError(
                f"{what} {port} on {host} is not free ({exc.strerror or exc}): "
                f"choose another with --{what.replace('_', '-')}"
            ) from None


def run(args: argparse.Namespace) -> int:
    import uvicorn

    from stripescan.api import create_app
    from stripescan.store import Store, StoreInUse

    settings = settings_from_args(args)
    check_port_free(settings.host, settings.port, "port")
    if settings.viewer:
        check_port_free(settings.host, settings.viser_port, "viser_port")
    try:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        Store(settings.data_dir).close()  # refuse a data directory another server holds
    except OSError as exc:
        raise UsageError(f"--data-dir {settings.data_dir}: {exc.strerror or exc}") from None
    except StoreInUse as exc:
        raise UsageError(str(exc)) from None
    app = create_app(settings)
    config = uvicorn.Config(
        app, host=settings.host, port=settings.port, log_level=args.log_level,
        timeout_graceful_shutdown=10,
    )
    server = uvicorn.Server(config)
    server.run()
    return 0 if server.started else 1
