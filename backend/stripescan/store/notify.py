"""The announcements of run changes a PostgreSQL history sends (revision 0004): a
listener on a connection of its own (psycopg 3, autocommit, ``LISTEN stripescan_runs``).

The trigger of revision 0004 sends one notification per insert, update and delete of a
run row, when the writer's transaction commits, in commit order; its payload is JSON
with the run's ``id``, ``station``, ``op`` (insert, update, delete), ``status`` (the row's
now; null after a delete) and ``was`` (before; null for an insert). The store adds what
the trigger cannot see, a run's files deleted (``op`` files, :func:`announce`). SQLite
has none of this: :func:`announces` says whether a history does.
"""

from __future__ import annotations

import json
import os
import select
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import sqlalchemy as sa

from stripescan.store.engine import db_message

if TYPE_CHECKING:
    import psycopg

CHANNEL = "stripescan_runs"
"""The channel revision 0004's trigger notifies."""
CONNECT_TIMEOUT_S = 5
KEEPALIVE = (("keepalives", 1), ("keepalives_idle", 10), ("keepalives_interval", 5),
             ("keepalives_count", 3))
"""TCP keepalives of the listening connection: a server that vanished without closing
the connection (a network cut) is noticed in about 25 s, not hours later."""

Op = Literal["insert", "update", "delete", "files"]
"""What happened to a run: its row inserted, updated or deleted (the trigger), or its
heavy files deleted, its row unchanged (:func:`announce`, from the store)."""


class ListenerLost(OSError):
    """The listening connection could not be made, or the server dropped it (its
    message: the driver's words, one line)."""


@dataclass(frozen=True)
class RunChange:
    """One change of a run row, as its notification says it."""

    id: str
    station: str
    op: Op
    status: str | None
    """The row's status after the change (None: deleted)."""
    was: str | None
    """Its status before (None: inserted)."""


def parse_change(payload: str) -> RunChange | None:
    """A notification's payload as a change; None when it is not one (logged by the
    caller: an older or newer trigger, or someone else's NOTIFY on the channel)."""
    try:
        found: Any = json.loads(payload)
        op = found["op"]
        if op not in ("insert", "update", "delete", "files"):
            return None
        return RunChange(id=str(found["id"]), station=str(found["station"]), op=op,
                         status=found.get("status"), was=found.get("was"))
    except (ValueError, KeyError, TypeError):
        return None


def announces(engine: sa.Engine) -> bool:
    """Whether the history sends run changes (PostgreSQL through psycopg)."""
    return engine.dialect.name == "postgresql"


def announce(conn: sa.Connection, change: RunChange) -> None:
    """Send ``change`` on the channel, in ``conn``'s transaction (delivered when it
    commits): what the trigger cannot see, the row unchanged (PostgreSQL only)."""
    payload = json.dumps({"id": change.id, "station": change.station, "op": change.op,
                          "status": change.status, "was": change.was})
    conn.execute(sa.text("SELECT pg_notify(:channel, :payload)"),
                 {"channel": CHANNEL, "payload": payload})


class ChangeListener:
    """``LISTEN stripescan_runs`` on a connection of its own, read by one thread.

    :meth:`wait` blocks until notifications arrive (or :meth:`wake` is called from
    another thread, or ``timeout_s`` passes, then it checks the connection with a
    query); a connection the server dropped raises ``psycopg.Error`` (or OSError) there,
    and the caller connects again.

    Args:
        engine: the store's engine (its URL and credentials; not its pool).
        name: the connection's ``application_name`` (how pg_stat_activity shows it).
    """

    def __init__(self, engine: sa.Engine, *, name: str) -> None:
        self.engine = engine
        self.name = name
        self._conn: psycopg.Connection[Any] | None = None
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)

    @property
    def pid(self) -> int | None:
        """The server process of the listening connection (None: not connected)."""
        return self._conn.info.backend_pid if self._conn is not None else None

    def connect(self) -> None:
        """Connect and LISTEN (the previous connection closed first).

        Raises:
            ListenerLost: the server does not answer or refuses.
        """
        import psycopg

        self.disconnect()
        _, params = self.engine.dialect.create_connect_args(self.engine.url)
        params = {**params, "connect_timeout": CONNECT_TIMEOUT_S, **dict(KEEPALIVE),
                  "application_name": self.name}
        try:
            conn = psycopg.connect(**params, autocommit=True)
        except psycopg.Error as exc:
            raise ListenerLost(db_message(exc)) from None
        try:
            conn.execute(f"LISTEN {CHANNEL}")
        except psycopg.Error as exc:
            conn.close()
            raise ListenerLost(db_message(exc)) from None
        self._conn = conn

    def wait(self, timeout_s: float) -> list[RunChange | str]:
        """The notifications that arrived, oldest first, once some did (a payload that is
        no change: as its text); [] when woken or after ``timeout_s`` (the connection
        checked then, with a query).

        Raises:
            ListenerLost: the connection was lost (or never made).
        """
        import psycopg

        conn = self._conn
        if conn is None:
            raise ListenerLost("not connected")
        try:
            backlog = self._take(conn)  # those that came with the LISTEN or a check
            if backlog:
                return backlog
            readable, _, _ = select.select([conn.fileno(), self._wake_r], [], [], timeout_s)
            if self._wake_r in readable:
                self._drain_wake()
                return []
            if not readable:
                conn.execute("SELECT 1")  # nothing for a while: is the server still there?
            return self._take(conn)
        except (psycopg.Error, OSError) as exc:
            raise ListenerLost(db_message(exc)) from None

    @staticmethod
    def _take(conn: psycopg.Connection[Any]) -> list[RunChange | str]:
        out: list[RunChange | str] = []
        for note in conn.notifies(timeout=0):  # what is there, without waiting
            change = parse_change(note.payload)
            out.append(change if change is not None else note.payload)
        return out

    def wake(self) -> None:
        """Make :meth:`wait` return now (any thread)."""
        try:
            os.write(self._wake_w, b"x")
        except OSError:
            pass  # woken already (the pipe full), or closed

    def _drain_wake(self) -> None:
        try:
            while os.read(self._wake_r, 512):
                pass
        except BlockingIOError:
            pass

    def disconnect(self) -> None:
        """Close the listening connection (the server forgets its LISTEN)."""
        conn, self._conn = self._conn, None
        if conn is not None:
            try:
                conn.close()
            except Exception:  # a connection already broken
                pass

    def close(self) -> None:
        """Disconnect and release the wake-up pipe (the listener is not used again)."""
        self.disconnect()
        fds, (self._wake_r, self._wake_w) = (self._wake_r, self._wake_w), (-1, -1)
        for fd in fds:
            if fd >= 0:  # once: a number closed is soon another file's
                os.close(fd)
