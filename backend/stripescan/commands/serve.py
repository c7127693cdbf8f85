"""``stripescan serve``: the workstation (API, operator UI, 3D view).

Settings come from the environment (``STRIPESCAN_*``, see
:mod:`stripescan.settings`); the options given here win. A host other than
127.0.0.1 needs a token of at least 16 characters. Connection timeouts and limits
are in :mod:`stripescan.api.serving`. Both ports and the data directory (a writable directory
whose run database opens) are checked before anything starts; a problem ends the
command with exit code 2 and one line.

SIGTERM (``docker stop``, systemd) stops the server cleanly: a running scan is
aborted after its frame and marked, its files are written, and the command
exits 0; Ctrl-C does the same and exits 130.
"""

from __future__ import annotations

import argparse
import signal
import socket
import sys
import tempfile
from pathlib import Path
from types import FrameType
from typing import Any

from stripescan.commands import UsageError, load_settings


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", help="address to bind (default 127.0.0.1; others need --token)")
    parser.add_argument("--port", type=int, help="API and UI port (default 8000)")
    parser.add_argument("--viser-port", type=int, help="3D viewer port (default 8080)")
    parser.add_argument("--data-dir", type=Path, help="where runs are kept (default ./data)")
    parser.add_argument(
        "--parts-dir", type=Path, help="part manifests offered (default: the shipped samples)"
    )
    parser.add_argument(
        "--models-dir", type=Path, help="where bpnn.npz is read (default: the shipped model)"
    )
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
    given: dict[str, Any] = {
        key: value
        for key, value in (
            ("host", args.host),
            ("port", args.port),
            ("viser_port", args.viser_port),
            ("data_dir", args.data_dir),
            ("parts_dir", args.parts_dir),
            ("models_dir", args.models_dir),
            ("token", args.token),
        )
        if value is not None
    }
    if args.fast:
        given["realtime"] = False
    return load_settings(given)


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


def check_data_dir(data_dir: Path, url: str | None = None, station: str | None = None) -> None:
    """Raise UsageError unless ``data_dir`` is a directory this process can write, whose
    history (``url``, else the folder's own SQLite file) opens, and that no other server
    holds."""
    from stripescan.store import (
        DB_ERRORS,
        DB_NAME,
        BadDatabaseURL,
        Store,
        StoreInUse,
        db_message,
        shown_url,
    )

    where = f"--data-dir {data_dir}"
    history = f"the run database {DB_NAME}" if url is None else f"the history {shown_url(url)}"
    if data_dir.exists() and not data_dir.is_dir():
        raise UsageError(f"{where}: not a directory")
    try:
        data_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=data_dir) as probe:
            probe.write(b"stripescan")
            probe.flush()
        Store(data_dir, url, station=station).close()
    except OSError as exc:
        raise UsageError(f"{where}: cannot write there ({exc.strerror or exc})") from None
    except BadDatabaseURL as exc:
        raise UsageError(f"STRIPESCAN_DATABASE_URL: {exc}") from None
    except DB_ERRORS as exc:
        raise UsageError(f"{where}: {history} cannot be opened ({db_message(exc)})") from None
    except StoreInUse as exc:
        raise UsageError(str(exc)) from None


class _Terminated(Exception):
    """SIGTERM arrived; uvicorn re-raises it once it has shut down cleanly."""


def _terminate(signum: int, frame: FrameType | None) -> None:
    raise _Terminated


def operator_banner(settings: Any) -> str:
    """The lines ``serve`` starts with: where the operator opens the workstation."""
    host = settings.host
    shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
    url = f"http://{'[' + shown + ']' if ':' in shown else shown}:{settings.port}/"
    lines = [f"stripescan workstation: open {url} in a browser"]
    if host in ("0.0.0.0", "::"):
        lines.append(f"  (listening on every interface, {host}: use this machine's name or "
                     "address from other machines)")
    if settings.token is not None:
        lines.append("  a token is required: open the page with ?token=... or enter it when asked")
    lines.append(f"  rig {settings.rig}, data in {settings.data_dir}"
                 + ("; the 3D view is served through /viewer" if settings.viewer else ""))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:

    from stripescan.api import create_app
    from stripescan.api.serving import WorkstationServer, uvicorn_config

    settings = settings_from_args(args)
    check_port_free(settings.host, settings.port, "port")
    if settings.viewer:
        check_port_free(settings.host, settings.viser_port, "viser_port")
    check_data_dir(settings.data_dir, settings.database_url, settings.station)
    app = create_app(settings)
    server = WorkstationServer(uvicorn_config(app, settings, log_level=args.log_level))
    print(operator_banner(settings), flush=True)
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        server.run()
    except _Terminated:
        print("stripescan serve: stopped (SIGTERM)", file=sys.stderr)
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)
    return 0 if server.started else 1
