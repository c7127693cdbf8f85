"""The database a store keeps its history in: its URL, its engine, its errors.

SQLite (``<data_dir>/stripescan.db``) is the default: no set-up, WAL so readers never
wait for the scan's writes. ``STRIPESCAN_DATABASE_URL`` (``postgresql+psycopg://...``,
psycopg 3) puts the history on a PostgreSQL server that several stations share.
"""

from __future__ import annotations

import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import sqlalchemy as sa
from sqlalchemy import event
from sqlalchemy.exc import ArgumentError, DBAPIError, SQLAlchemyError

DB_NAME = "stripescan.db"

DB_ERRORS: tuple[type[Exception], ...] = (sqlite3.Error, SQLAlchemyError)
"""What a failed read or write of the history raises (SQLAlchemy's errors, and the
driver's own where a caller meets them unwrapped)."""


class BadDatabaseURL(ValueError):
    """A database URL that names no database this store can use."""


def sqlite_url(data_dir: Path) -> str:
    """The URL of a data folder's own history (``<data_dir>/stripescan.db``)."""
    return f"sqlite:///{Path(data_dir) / DB_NAME}"


def shown_url(url: str) -> str:
    """``url`` with its password hidden, for messages and logs."""
    try:
        return sa.engine.make_url(url).render_as_string(hide_password=True)
    except ArgumentError:
        return "<not a database URL>"


def db_message(exc: BaseException) -> str:
    """Why a database call failed, in the driver's words (one line, no SQL)."""
    if isinstance(exc, DBAPIError) and exc.orig is not None:
        exc = exc.orig
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _sqlite_connect(dbapi_connection: Any, _record: Any) -> None:
    # Transactions are ours (BEGIN in _sqlite_begin), not pysqlite's implicit ones.
    dbapi_connection.isolation_level = None
    cursor = dbapi_connection.cursor()
    try:
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute("PRAGMA synchronous=NORMAL")
    finally:
        cursor.close()


READ = {"stripescan_read": True}
"""The execution option of a connection that only reads (:meth:`Database.read`)."""


def _sqlite_begin(connection: sa.Connection) -> None:
    # A reader's transaction is deferred: it never takes the write lock, so in WAL mode
    # it waits for no writer; a writer's takes the lock when it begins.
    reads = connection.get_execution_options().get("stripescan_read", False)
    connection.exec_driver_sql("BEGIN" if reads else "BEGIN IMMEDIATE")


def open_engine(url: str) -> sa.Engine:
    """An engine on ``url``: SQLite in WAL mode with transactions that take the write lock
    when they begin; PostgreSQL through psycopg 3 with connections checked before use (a
    server that restarted is reconnected to).

    Raises:
        BadDatabaseURL: ``url`` is not a URL of SQLite or PostgreSQL through psycopg.
    """
    try:
        parsed = sa.engine.make_url(url)
    except ArgumentError:
        raise BadDatabaseURL(f"not a database URL: {url!r}") from None
    if parsed.get_backend_name() == "sqlite":
        engine = sa.create_engine(parsed, connect_args={"timeout": 10.0,
                                                        "check_same_thread": False})
        event.listen(engine, "connect", _sqlite_connect)
        event.listen(engine, "begin", _sqlite_begin)
        return engine
    if parsed.drivername != "postgresql+psycopg":
        raise BadDatabaseURL(
            f"{shown_url(url)}: not an SQLite or postgresql+psycopg:// URL")
    try:
        return sa.create_engine(parsed, pool_pre_ping=True, pool_size=4,
                                connect_args={"connect_timeout": 5})
    except (ArgumentError, ImportError) as exc:
        raise BadDatabaseURL(f"{shown_url(url)}: {exc}") from None


class Database:
    """One engine and the lock every call of a store holds around its statements (the
    scan's worker thread, the event loop and its thread pool share a store)."""

    def __init__(self, engine: sa.Engine, lock: threading.RLock) -> None:
        self.engine = engine
        self.lock = lock
        self.dialect = engine.dialect.name

    @contextmanager
    def begin(self) -> Iterator[sa.Connection]:
        """A transaction under the store's lock: committed when the block ends, rolled
        back when it raises."""
        with self.lock, self.engine.begin() as conn:
            yield conn

    @contextmanager
    def read(self) -> Iterator[sa.Connection]:
        """A read under the store's lock (on SQLite a deferred transaction: it takes no
        write lock, and no writer blocks it)."""
        with self.lock, self.engine.connect().execution_options(**READ) as conn:
            yield conn

    def insert(self, table: sa.Table) -> Any:
        """An INSERT of this database's dialect (it has ``on_conflict_do_*``)."""
        if self.dialect == "postgresql":
            from sqlalchemy.dialects.postgresql import insert as pg_insert

            return pg_insert(table)
        from sqlalchemy.dialects.sqlite import insert as sqlite_insert

        return sqlite_insert(table)
