"""Other stations' runs into the runs feed, live, from a shared PostgreSQL history.

The history announces every change of a run row (revision 0004's trigger,
store/notify.py). :class:`StationsWatch` listens on a connection of its own in a thread
of its own; for each notification of another station's run it reads the row (on a
connection of its own too, without the store's lock: never behind this station's
worker) and publishes it into the :class:`~stripescan.service.runsfeed.RunsFeed` as a
local change is published (``changed``, ``deleted``). This station's own notifications
are ignored: its queue and manager published those already, in order.

Notifications that arrive together are taken together: each run once, with its row as
it is now, in the order of its latest change. The listener never waits on the event
loop or the scan worker, and the feed's publishing never waits on a subscriber.

When the server drops the connection (a restart, ``pg_terminate_backend``) the watch
connects again (waits of 0.2 s growing to 5 s) and, LISTENing again, tells every client
of the feed to resync (:meth:`RunsFeed.resync`: a close with 1013, after which the page
reconnects for a fresh snapshot): the changes while it was away are in that snapshot,
those after it come as messages. A SQLite history announces nothing: no thread starts
(docs/architecture.md says why SQLite is left as it is).
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from stripescan.schemas.scans import ScanPublic
from stripescan.service.messages import RunEvent
from stripescan.service.runsfeed import RunsFeed
from stripescan.store import DB_ERRORS, FINAL, RunRow, RunState, Store, db_message
from stripescan.store.notify import ChangeListener, ListenerLost, RunChange, announces

log = logging.getLogger(__name__)

RETRY_S = (0.2, 0.5, 1.0, 2.0, 5.0)
"""Waits before each try to connect again, s (the last one repeats)."""
CHECK_S = 30.0
"""A listening connection silent this long is checked with a query, s."""
APPLICATION_NAME = "stripescan-runs-feed"
"""The listening connection's ``application_name`` (then the station's name)."""
ENDED = frozenset(s.value for s in FINAL)
"""The final statuses as the notifications spell them."""


@dataclass
class _Seen:
    """What the notifications of one run taken together say."""

    inserted: str | None = None
    """The status it was inserted with (None: not inserted in these)."""
    moved: bool = False
    """Its status changed."""
    files: bool = False
    """Its heavy files were deleted (its station's store says so; the row unchanged)."""
    deleted: bool = False
    """Its last change was its deletion."""


def coalesce(changes: Sequence[RunChange]) -> OrderedDict[str, _Seen]:
    """Each run of ``changes`` once, in the order of its latest change."""
    seen: OrderedDict[str, _Seen] = OrderedDict()
    for change in changes:
        one = seen.pop(change.id, None) or _Seen()
        if change.op == "insert":
            one.inserted, one.deleted = change.status, False
        elif change.op == "update":
            one.moved = one.moved or change.status != change.was
            one.deleted = False
        elif change.op == "files":
            one.files, one.deleted = True, False
        else:
            one.deleted = True
        seen[change.id] = one
    return seen


def event_of(seen: _Seen, status: RunState) -> RunEvent:
    """The feed's event of a run's changes taken together, its status now: a new run is
    ``queued`` (``imported`` when it was stored ended at once: the page counts both as a
    new run); a change of status ``started`` or ``ended``; its files deleted
    ``files_deleted``; anything else ``state`` (progress saved, a phase)."""
    if seen.inserted is not None:
        return "imported" if seen.inserted in ENDED else "queued"
    if seen.moved and status is RunState.RUNNING:
        return "started"
    if seen.moved and status in FINAL:
        return "ended"
    return "files_deleted" if seen.files else "state"


class StationsWatch:
    """Other stations' run changes into ``feed`` (PostgreSQL; on SQLite it does nothing).

    Args:
        store: the history (its engine and this station's name).
        feed: the runs feed.
        public: a stored run as the API shows it (``ScanManager.public``).
        retry_s: waits before each try to connect again, s.
        check_s: a silent connection is checked after this long, s.
    """

    def __init__(self, *, store: Store, feed: RunsFeed, public: Callable[[RunRow], ScanPublic],
                 retry_s: Sequence[float] = RETRY_S, check_s: float = CHECK_S) -> None:
        self.store = store
        self.feed = feed
        self.public = public
        self.retry_s = tuple(retry_s)
        self.check_s = check_s
        self.listener: ChangeListener | None = None
        """The listening connection, made by :meth:`start` (None: not started, or a history
        that announces nothing)."""
        self.connected = threading.Event()
        """Set while the listener LISTENs."""
        self.connections = 0
        """How many times it connected (the first, then each reconnection)."""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        """Start listening (a thread), when the history announces changes (once: a watch
        stopped stays stopped)."""
        if not announces(self.store.engine) or self._thread is not None or self._stop.is_set():
            return
        self.listener = ChangeListener(self.store.engine,
                                       name=f"{APPLICATION_NAME} {self.store.station}")
        self._thread = threading.Thread(target=self._run, name="stripescan-stations",
                                        daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 10.0) -> None:
        """Stop listening: the thread ends, its connection closed (a read of rows under
        way finishes first)."""
        self._stop.set()
        thread, listener = self._thread, self.listener
        if listener is None:
            return
        if thread is not None:
            listener.wake()
            thread.join(timeout_s)
            if thread.is_alive():
                log.warning("runs feed: the other stations' listener did not stop in %g s",
                            timeout_s)
                return
        self._thread = None
        listener.close()

    def _run(self) -> None:
        assert self.listener is not None
        tries = 0
        while not self._stop.is_set():
            try:
                self.listener.connect()
            except ListenerLost as exc:
                if tries == 0 or tries % 10 == 0:
                    log.warning("runs feed: cannot listen to the history (%s): other "
                                "stations' runs show on a refresh until it can", exc)
                self._stop.wait(self.retry_s[min(tries, len(self.retry_s) - 1)])
                tries += 1
                continue
            self._listen(reconnected=tries > 0 or self.connections > 0)
            tries = 0

    def _listen(self, *, reconnected: bool) -> None:
        """Publish what the connection announces until it is lost or the watch stops."""
        assert self.listener is not None
        self.connections += 1
        self.connected.set()
        if reconnected and self.feed.resync():
            log.info("runs feed: the history's announcements are back; clients resync")
        try:
            while not self._stop.is_set():
                got = self.listener.wait(self.check_s)
                if got:
                    self._publish_safely(got)
        except ListenerLost as exc:
            log.warning("runs feed: the history dropped the listening connection (%s); "
                        "connecting again", exc)
        except DB_ERRORS as exc:  # a row not read: the resync after reconnecting has it
            log.warning("runs feed: another station's run could not be read (%s); "
                        "connecting again", db_message(exc))
        finally:
            self.connected.clear()
            self.listener.disconnect()
        self._stop.wait(self.retry_s[0])

    def _publish_safely(self, got: list[RunChange | str]) -> None:
        """:meth:`_publish`; a fault of it logged, never the end of the thread (a row the
        history could not give raises on: the connection is made again)."""
        try:
            self._publish(got)
        except DB_ERRORS:
            raise
        except Exception:
            log.exception("runs feed: other stations' changes not published")

    def _publish(self, got: list[RunChange | str]) -> None:
        """Publish other stations' changes among ``got`` (read their rows first)."""
        changes = []
        for change in got:
            if isinstance(change, str):
                log.debug("runs feed: not a run change on the channel: %.80s", change)
            elif change.station != self.store.station:
                changes.append(change)
        if not changes or not self.feed.subscribers:
            return  # nobody to tell: a client that connects reads a snapshot
        seen = coalesce(changes)
        rows = self.store.rows_now([i for i, s in seen.items() if not s.deleted])
        for run_id, one in seen.items():
            if one.deleted:
                self.feed.deleted(run_id)
                continue
            row = rows.get(run_id)
            if row is None:
                continue  # deleted since: its notification follows
            self.feed.changed(event_of(one, row.status), self.public(row))
