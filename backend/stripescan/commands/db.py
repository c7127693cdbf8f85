"""``stripescan db``: the history's database.

``stripescan db upgrade`` brings a station's history (``--url``, else
``STRIPESCAN_DATABASE_URL``, else the data folder's ``stripescan.db``) to the newest
schema (Alembic), every row kept; ``stripescan db copy --to URL`` copies the data
folder's own history (or ``--from URL``) into another database, a shared PostgreSQL
(``postgresql+psycopg://user@host/db``), without loss: rows the target has already
are left, so a copy made again writes nothing. Both hold the data folder as a
server does: not while a workstation serves it (docs/deployment.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from stripescan.commands import UsageError, emit, load_settings


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    up = sub.add_parser("upgrade", help="bring the history to the newest schema (every row kept)")
    cp = sub.add_parser("copy", help="copy a station's history into another database")
    cp.add_argument("--to", dest="target", required=True,
                    help="the database copied into: postgresql+psycopg://user@host/db")
    cp.add_argument("--from", dest="source", default=None,
                    help="the database copied from (default: the data folder's stripescan.db)")
    for q in (up, cp):
        q.add_argument("--data-dir", type=Path, default=None,
                       help="the station's data folder (default: STRIPESCAN_DATA_DIR or ./data)")
        q.add_argument("--json", action="store_true", default=argparse.SUPPRESS,
                       help="print the result as JSON")
    up.add_argument("--url", default=None, help="the history's database (default: "
                    "STRIPESCAN_DATABASE_URL, else the data folder's stripescan.db)")


def _settings(data_dir: Path | None) -> Any:
    return load_settings({"data_dir": data_dir} if data_dir is not None else {})


def _upgrade(settings: Any, url: str | None) -> tuple[dict[str, Any], str]:
    from stripescan.store import Store, shown_url
    from stripescan.store.migrate import count_rows, current

    store = Store(settings.data_dir, url, station=settings.station)
    try:
        revision, rows = current(store.engine), count_rows(store.engine)
    finally:
        store.close()
    where = shown_url(store.url)
    text = f"{where}: at revision {revision}; " + ", ".join(f"{n} {t}" for t, n in rows.items())
    return {"url": where, "revision": revision, "rows": rows}, text


def _copy(settings: Any, source: str | None, target: str) -> tuple[dict[str, Any], str]:
    from stripescan.store import Store, shown_url
    from stripescan.store.engine import open_engine
    from stripescan.store.migrate import copy_history

    store = Store(settings.data_dir, source, station=settings.station)  # holds the folder
    try:
        into = open_engine(target)
        try:
            done = copy_history(store.engine, into, station=settings.station)
        finally:
            into.dispose()
    finally:
        store.close()
    lines = [f"{shown_url(store.url)} -> {shown_url(target)}"]
    lines += [f"  {c.table}: {c.copied} copied, {c.present} there already" for c in done]
    payload = {"from": shown_url(store.url), "to": shown_url(target),
               "tables": {c.table: {"copied": c.copied, "present": c.present} for c in done}}
    return payload, "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from stripescan.store import DB_ERRORS, BadDatabaseURL, StoreInUse, db_message

    settings = _settings(args.data_dir)
    try:
        if args.action == "upgrade":
            payload, text = _upgrade(settings, args.url or settings.database_url)
        else:
            payload, text = _copy(settings, args.source, args.target)
    except (BadDatabaseURL, StoreInUse) as exc:
        raise UsageError(str(exc)) from None
    except DB_ERRORS as exc:
        raise UsageError(f"the database: {db_message(exc)}") from None
    except OSError as exc:
        raise UsageError(f"--data-dir {settings.data_dir}: {exc.strerror or exc}") from None
    emit(args, payload, text)
    return 0
