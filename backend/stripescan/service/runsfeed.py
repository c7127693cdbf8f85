"""The runs feed: every change of any run, for the page's one run store (issue 24).

``/ws/runs`` sends a snapshot of the newest runs, then one message per change of a run:
queued, started, its state (phase, abort taken), ended (finished, aborted, failed,
interrupted), files deleted, imported, deleted. Whoever changes a run publishes here,
in the thread that changed it (the queue's worker, a request's thread), and never waits:

- each subscriber has a mailbox that keeps, per run, only the latest message not yet
  sent (a ``run`` message replaces the run's pending one, ``run_deleted`` replaces both),
  so a slow client gets the latest state of every run, never a backlog; the mailbox
  holds at most one message per run;
- the mailbox's lock is held for a dict update only (in memory, never across I/O), and
  the reader is woken with ``call_soon_threadsafe``;
- a message's JSON is encoded once however many subscribers send it, by the first
  reader that needs it, in the event loop (:class:`~stripescan.service.events.Message`).

Publishers call it in the order the runs changed: the queue publishes under its lock
(where the status change happened), so the latest message of a run in a mailbox is
never older than what the store held when the subscriber's snapshot was read after it
subscribed (:meth:`RunsFeed.subscribe` first, the snapshot next).
"""

from __future__ import annotations

import asyncio
import threading
from collections import OrderedDict

from stripescan.schemas.scans import ScanPublic
from stripescan.service.events import Mailbox, Message, Outgoing
from stripescan.service.messages import RunDeletedMessage, RunEvent, RunMessage


class FeedSubscription(Mailbox):
    """One websocket's mailbox of run changes. Written from any thread, read in its loop."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        super().__init__(loop)
        self._pending: OrderedDict[str, Message] = OrderedDict()
        self.resync = False
        """Closed by :meth:`RunsFeed.resync`: the client reconnects for a fresh snapshot."""

    def put(self, run_id: str, message: Message) -> None:
        """The run's latest change: replaces its pending one, sent after the others."""
        with self._lock:
            if self.closed:
                return
            self._pending.pop(run_id, None)
            self._pending[run_id] = message
            self._notify()

    def close(self, *, resync: bool = False) -> None:
        """Stop the reader: :meth:`next` returns what is left, then nothing (``resync``:
        the client is told to reconnect, unless it was closed already)."""
        with self._lock:
            if resync and not self.closed:
                self.resync = True
            self._notify()
            self.closed = True

    @property
    def pending(self) -> int:
        """Runs with a change not yet taken."""
        with self._lock:
            return len(self._pending)

    def drain(self) -> list[Outgoing]:
        """The pending changes, one per run, in the order of their latest change."""
        with self._lock:
            self._wake.clear()
            self._signaled = False
            pending, self._pending = self._pending, OrderedDict()
        return [Outgoing.of(m) for m in pending.values()]  # encoded outside the lock

    async def next(self) -> list[Outgoing]:
        """Wait for changes and take them all; [] once the subscription is closed."""
        while True:
            if self.closed:
                return self.drain()
            await self._wake.wait()
            out = self.drain()
            if out:
                return out


class RunsFeed:
    """The subscribers of ``/ws/runs``; publishing never blocks on one of them."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._subs: set[FeedSubscription] = set()

    def subscribe(self, loop: asyncio.AbstractEventLoop) -> FeedSubscription:
        sub = FeedSubscription(loop)
        with self._lock:
            self._subs.add(sub)
        return sub

    def unsubscribe(self, sub: FeedSubscription) -> None:
        sub.close()
        with self._lock:
            self._subs.discard(sub)

    def _all(self) -> list[FeedSubscription]:
        with self._lock:
            return list(self._subs)

    @property
    def subscribers(self) -> int:
        with self._lock:
            return len(self._subs)

    def changed(self, event: RunEvent, scan: ScanPublic) -> None:
        """A run changed: ``scan`` is it now (as GET /api/scans/{id} gives it)."""
        subs = self._all()
        if not subs:
            return
        shared = Message(RunMessage(event=event, scan=scan))
        for sub in subs:
            sub.put(scan.id, shared)

    def deleted(self, run_id: str) -> None:
        """A run was deleted with its files."""
        subs = self._all()
        if not subs:
            return
        shared = Message(RunDeletedMessage(id=run_id))
        for sub in subs:
            sub.put(run_id, shared)

    def close_all(self) -> None:
        for sub in self._all():
            sub.close()

    def resync(self) -> int:
        """Close every subscription, its client told to reconnect for a fresh snapshot
        (changes this feed may have missed: another station's, while the history's
        announcements were away, service/stations.py). How many were closed."""
        subs = self._all()
        for sub in subs:
            sub.close(resync=True)
        return len(subs)
