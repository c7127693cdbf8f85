"""The event bus between the scan's worker thread and the websockets.

The worker publishes without ever waiting: each subscriber has its own small
mailbox, drained by its websocket in the event loop.

- Frame messages queue up and are all delivered, in order; a client that falls
  behind gets them batched. A client so far behind that ``max_frames`` pile up
  is cut off (``overflowed``): it reconnects and gets the whole trace in its
  ``state`` message.
- A preview replaces the one not yet sent: slow clients see fewer pictures.
- ``state`` and ``end`` messages are kept and sent in order around the frames.

Messages are the models of :mod:`stripescan.service.messages`. Each is encoded to
JSON text once, however many subscribers send it (twenty viewers of one scan
cost one encoding per message, not twenty), and outside the mailbox lock, so
the worker never waits on an encoding; a batch of frames is written around the
frames' own texts.
"""

from __future__ import annotations

import asyncio
import threading
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel

from stripescan.service.messages import (
    EndMessage,
    FrameMessage,
    FramesMessage,
    PreviewMessage,
    StateMessage,
)

Json = dict[str, Any]

DEFAULT_MAX_FRAMES = 50_000
"""Pending frame messages a subscriber may hold before it is cut off."""
DEFAULT_BATCH_S = 0.1
"""Least time between two sends to one subscriber: frames that come meanwhile go out
as one ``frames`` batch (at the camera's 54 fps, 2-3 frames per send instead of one
send each; with 50 viewers that is 50 wake-ups and sends per batch, not per frame)."""


def _frames_envelope() -> tuple[str, str]:
    """The text of a FramesMessage before and after its frames' texts."""
    head, tail = FramesMessage(frames=[]).model_dump_json().split("[]")
    return head + "[", "]" + tail


_FRAMES_HEAD, _FRAMES_TAIL = _frames_envelope()


class Message:
    """One published message, shared by every subscriber; its text is encoded once,
    by the first reader that needs it (all readers run in the one event loop)."""

    __slots__ = ("model", "_text")

    def __init__(self, model: BaseModel) -> None:
        self.model = model
        self._text: str | None = None

    @property
    def text(self) -> str:
        if self._text is None:
            self._text = self.model.model_dump_json()
        return self._text


@dataclass(frozen=True)
class Outgoing:
    """One websocket message: a model (``message``, and ``text`` its JSON) or binary bytes."""

    message: BaseModel | None = None
    text: str | None = None
    binary: bytes | None = None

    @property
    def json(self) -> Json | None:
        """The message as JSON data (None for binary)."""
        return None if self.message is None else self.message.model_dump(mode="json")

    @classmethod
    def of(cls, message: Message) -> Outgoing:
        return cls(message=message.model, text=message.text)

    @classmethod
    def batch(cls, frames: list[Message]) -> Outgoing:
        """Frames that queued up, as one FramesMessage; its text is the frames' texts in
        the message's envelope (what ``model_dump_json`` of it writes, without encoding
        each frame again)."""
        text = _FRAMES_HEAD + ",".join(m.text for m in frames) + _FRAMES_TAIL
        batch = FramesMessage.model_construct(frames=[m.model for m in frames])
        return cls(message=batch, text=text)


class Mailbox:
    """What every websocket's mailbox shares: written from any thread under ``_lock``
    (held for in-memory updates only), its reader woken in its loop, at most once per
    drain (``_signaled``), through ``call_soon_threadsafe``."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self._wake = asyncio.Event()
        self._lock = threading.Lock()
        self._signaled = False
        self.closed = False

    def _notify(self) -> None:
        """Wake the reader (the caller holds the lock)."""
        if self._signaled or self.closed:
            return
        self._signaled = True
        try:
            self._loop.call_soon_threadsafe(self._wake.set)
        except RuntimeError:  # the loop is gone: the client vanished with it
            self.closed = True


class Subscription(Mailbox):
    """One websocket's mailbox for one run. Written from any thread, read in its loop."""

    def __init__(
        self, run_id: str, loop: asyncio.AbstractEventLoop, *, max_frames: int = DEFAULT_MAX_FRAMES,
        batch_s: float = DEFAULT_BATCH_S,
    ) -> None:
        super().__init__(loop)
        self.run_id = run_id
        self._max_frames = max_frames
        self._batch_s = batch_s
        self._last_drain = -float("inf")
        self._states: list[Message] = []
        self._frames: list[Message] = []
        self._preview: tuple[Message, bytes] | None = None
        self._end: Message | None = None
        self.overflowed = False
        self.ended = False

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
            wait_s = self._last_drain + self._batch_s - self._loop.time()
            if wait_s > 0 and not (self.closed or self._end is not None):
                await asyncio.sleep(wait_s)  # let the frames of this interval gather
            self._last_drain = self._loop.time()
            out = self.drain()
            if out:
                return out


class EventBus:
    """Subscriptions per run; publishing never blocks on a subscriber."""

    def __init__(self, *, max_frames: int = DEFAULT_MAX_FRAMES,
                 batch_s: float = DEFAULT_BATCH_S) -> None:
        self._lock = threading.Lock()
        self._subs: dict[str, set[Subscription]] = {}
        self._max_frames = max_frames
        self._batch_s = batch_s

    def subscribe(self, run_id: str, loop: asyncio.AbstractEventLoop) -> Subscription:
        sub = Subscription(run_id, loop, max_frames=self._max_frames, batch_s=self._batch_s)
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

    def publish_state(self, run_id: str, message: StateMessage) -> None:
        shared = Message(message)
        for sub in self._of(run_id):
            sub.put_state(shared)

    def publish_frame(self, run_id: str, message: FrameMessage) -> None:
        shared = Message(message)
        for sub in self._of(run_id):
            sub.put_frame(shared)

    def publish_preview(self, run_id: str, message: PreviewMessage, jpeg: bytes) -> None:
        shared = Message(message)
        for sub in self._of(run_id):
            sub.put_preview(shared, jpeg)

    def publish_end(self, run_id: str, message: EndMessage) -> None:
        shared = Message(message)
        for sub in self._of(run_id):
            sub.put_end(shared)

    def close_all(self) -> None:
        with self._lock:
            subs = [s for group in self._subs.values() for s in group]
        for sub in subs:
            sub.close()
