"""The event bus between the scan's worker thread and the websockets.

The worker publishes without ever waiting: each subscriber has its own small
mailbox, drained by its websocket in the event loop.

- Frame messages queue up and are all delivered, in order; a client that falls
  behind gets them batched. A client so far behind that ``max_frames`` pile up
  is cut off (``overflowed``): it reconnects and gets the whole trace in its
  ``state`` message.
- A preview replaces the one not yet sent: slow clients see fewer pictures.
- ``state`` and ``end`` messages are kept and sent in order around the frames.
"""

from __future__ import annotations

import asyncio
import threading
from dataclasses import dataclass
from typing import Any

Json = dict[str, Any]

DEFAULT_MAX_FRAMES = 50_000
"""Pending frame messages a subscriber may hold before it is cut off."""


@dataclass(frozen=True)
class Outgoing:
    """One websocket message: JSON text or binary bytes."""

    json: Json | None = None
    binary: bytes | None = None


class Subscription:
    """One websocket's mailbox for one run. Written from any thread, read in its loop."""

    def __init__(
        self, run_id: str, loop: asyncio.AbstractEventLoop, *, max_frames: int = DEFAULT_MAX_FRAMES
    ) -> None:
        self.run_id = run_id
        self._loop = loop
        self._max_frames = max_frames
        self._wake = asyncio.Event()
        self._lock = threading.Lock()
        self._states: list[Json] = []
        self._frames: list[Json] = []
        self._preview: tuple[Json, bytes] | None = None
        self._end: Json | None = None
        self._signaled = False
        self.closed = False
        self.overflowed = False
        self.ended = False

    def _notify(self) -> None:
        """Wake the reader (the caller holds the lock)."""
        if self._signaled or self.closed:
            return
        self._signaled = True
        try:
            self._loop.call_soon_threadsafe(self._wake.set)
        except RuntimeError:  # the loop is gone: the client vanished with it
            self.closed = True

    def put_state(self, message: Json) -> None:
        with self._lock:
            self._states.append(message)
            self._notify()

    def put_frame(self, message: Json) -> None:
        with self._lock:
            if self.closed:
                return
            if len(self._frames) >= self._max_frames:
                self.overflowed = True
                self._frames.clear()
                self._preview = None
                self._notify()
                self.closed = True
                return
            self._frames.append(message)
            self._notify()

    def put_preview(self, message: Json, jpeg: bytes) -> None:
        with self._lock:
            self._preview = (message, jpeg)
            self._notify()

    def put_end(self, message: Json) -> None:
        with self._lock:
            self._end = message
            self._notify()

    def close(self) -> None:
        """Stop the reader: :meth:`next` returns what is left, then nothing."""
        with self._lock:
            self._notify()
            self.closed = True

    def drain(self) -> list[Outgoing]:
        """Everything pending, in sending order: states, frames, the preview, the end."""
        with self._lock:
            self._wake.clear()
            self._signaled = False
            out = [Outgoing(json=m) for m in self._states]
            self._states = []
            if len(self._frames) == 1:
                out.append(Outgoing(json=self._frames[0]))
            elif self._frames:
                out.append(Outgoing(json={"type": "frames", "frames": self._frames}))
            self._frames = []
            if self._preview is not None:
                meta, jpeg = self._preview
                out += [Outgoing(json=meta), Outgoing(binary=jpeg)]
                self._preview = None
            if self._end is not None:
                out.append(Outgoing(json=self._end))
                self._end = None
                self.ended = True
            return out

    async def next(self) -> list[Outgoing]:
        """Wait for messages and take them all; [] once the subscription is closed."""
        while True:
            if self.closed or self.ended:
                return self.drain() if not self.overflowed else []
            await self._wake.wait()
            out = self.drain()
            if out:
                return out


class EventBus:
    """Subscriptions per run; publishing never blocks on a subscriber."""

    def __init__(self, *, max_frames: int = DEFAULT_MAX_FRAMES) -> None:
        self._lock = threading.Lock()
        self._subs: dict[str, set[Subscription]] = {}
        self._max_frames = max_frames

    def subscribe(self, run_id: str, loop: asyncio.AbstractEventLoop) -> Subscription:
        sub = Subscription(run_id, loop, max_frames=self._max_frames)
        with self._lock:
            self._subs.setdefault(run_id, set()).add(sub)
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        sub.close()
        with self._lock:
            subs = self._subs.get(sub.run_id)
            if subs is not None:
                subs.discard(sub)
                if not subs:
                    del self._subs[sub.run_id]

    def _of(self, run_id: str) -> list[Subscription]:
        with self._lock:
            return list(self._subs.get(run_id, ()))

    def has_subscribers(self, run_id: str) -> bool:
        with self._lock:
            return bool(self._subs.get(run_id))

    def publish_state(self, run_id: str, message: Json) -> None:
        for sub in self._of(run_id):
            sub.put_state(message)

    def publish_frame(self, run_id: str, message: Json) -> None:
        for sub in self._of(run_id):
            sub.put_frame(message)

    def publish_preview(self, run_id: str, message: Json, jpeg: bytes) -> None:
        for sub in self._of(run_id):
            sub.put_preview(message, jpeg)

    def publish_end(self, run_id: str, message: Json) -> None:
        for sub in self._of(run_id):
            sub.put_end(message)

    def close_all(self) -> None:
        with self._lock:
            subs = [s for group in self._subs.values() for s in group]
        for sub in subs:
            sub.close()
