"""The event bus between the scan's worker thread and the websockets.

The worker publishes without ever waiting: each subscriber has its own small
mailbox, drained by its websocket in the event loop.

- Frame messages queue up and are all delivered, in order; a client that falls
  behind gets them batched. A client so far behind that ``max_frames`` pile up
  is cut off (``overflowed``): it reconnects and gets the whole trace in its
  ``state`` message.
- A preview replaces the one not yet sent: slow clients see fewer pictures.
- ``state`` and ``end`` messages are kept and sent in order around the frames.

Each message is encoded to JSON text once, however many subscribers send it
(twenty viewers of one scan cost one encoding per message, not twenty), and
outside the mailbox lock, so the worker never waits on an encoding.
"""

from __future__ import annotations

import asyncio
import json
import threading
from dataclasses import dataclass
from typing import Any

Json = dict[str, Any]

DEFAULT_MAX_FRAMES = 50_000
"""Pending frame messages a subscriber may hold before it is cut off."""


def encode(message: Json) -> str:
    """JSON text of a message, as compact as Starlette's ``send_json`` writes it."""
    return json.dumps(message, separators=(",", ":"), ensure_ascii=False)


class Message:
    """One published message, shared by every subscriber; its text is encoded once,
    by the first reader that needs it (all readers run in the one event loop)."""

    __slots__ = ("data", "_text")

    def __init__(self, data: Json) -> None:
        self.data = data
        self._text: str | None = None

    @property
    def text(self) -> str:
        if self._text is None:
            self._text = encode(self.data)
        return self._text


@dataclass(frozen=True)
class Outgoing:
    """One websocket message: JSON (``json``, and ``text`` its encoding) or binary bytes."""

    json: Json | None = None
    text: str | None = None
    binary: bytes | None = None

    @classmethod
    def of(cls, message: Message) -> Outgoing:
        return cls(json=message.data, text=message.text)

    @classmethod
    def batch(cls, frames: list[Message]) -> Outgoing:
        """Frames that queued up, as one ``frames`` message."""
        text = '{"type":"frames","frames":[' + ",".join(m.text for m in frames) + "]}"
        return cls(json={"type": "frames", "frames": [m.data for m in frames]}, text=text)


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
        self._states: list[Message] = []
        self._frames: list[Message] = []
        self._preview: tuple[Message, bytes] | None = None
        self._end: Message | None = None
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

    def put_state(self, message: Message) -> None:
        with self._lock:
            self._states.append(message)
            self._notify()

    def put_frame(self, message: Message) -> None:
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

    def put_preview(self, message: Message, jpeg: bytes) -> None:
        with self._lock:
            self._preview = (message, jpeg)
            self._notify()

    def put_end(self, message: Message) -> None:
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
            states, self._states = self._states, []
            frames, self._frames = self._frames, []
            preview, self._preview = self._preview, None
            end, self._end = self._end, None
            if end is not None:
                self.ended = True
        # Encoding happens here, outside the lock: the worker never waits for it.
        out = [Outgoing.of(m) for m in states]
        if len(frames) == 1:
            out.append(Outgoing.of(frames[0]))
        elif frames:
            out.append(Outgoing.batch(frames))
        if preview is not None:
            meta, jpeg = preview
            out += [Outgoing.of(meta), Outgoing(binary=jpeg)]
        if end is not None:
            out.append(Outgoing.of(end))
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
        shared = Message(message)
        for sub in self._of(run_id):
            sub.put_state(shared)

    def publish_frame(self, run_id: str, message: Json) -> None:
        shared = Message(message)
        for sub in self._of(run_id):
            sub.put_frame(shared)

    def publish_preview(self, run_id: str, message: Json, jpeg: bytes) -> None:
        shared = Message(message)
        for sub in self._of(run_id):
            sub.put_preview(shared, jpeg)

    def publish_end(self, run_id: str, message: Json) -> None:
        shared = Message(message)
        for sub in self._of(run_id):
            sub.put_end(shared)

    def close_all(self) -> None:
        with self._lock:
            subs = [s for group in self._subs.values() for s in group]
        for sub in subs:
            sub.close()
