"""The slow work of requests (uploads, rasterisation, calibration, height maps, exports)
in a bounded pool of worker threads, outside every lock the run queue, health and the
websockets take (docs/architecture.md, "Locks").

One :class:`WorkPool` per app (``app.state.work``). At most ``workers`` jobs run at
once; at most ``waiting`` more wait for a worker, and one beyond is refused with
:class:`Busy` (429, Retry-After) before it costs anything. :meth:`WorkPool.stop` (the
server got SIGTERM) answers every waiting and running job's request at once with
:class:`~stripescan.service.errors.Unavailable` (503); a job's thread is a daemon that
checks :attr:`WorkPool.stopping` before it writes anything, so it either finished whole
before the stop or leaves nothing, and it never holds the process past its grace.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from collections.abc import Callable
from typing import Any, TypeVar

from stripescan.service.errors import Unavailable

log = logging.getLogger(__name__)

T = TypeVar("T")

STOPPED = "the workstation is shutting down: the request was not completed, send it again"
BUSY = "the workstation is busy with other slow requests: try again in a moment"
BUSY_RETRY_S = 2


class Busy(Unavailable):
    """Too many slow requests wait already: 429 with Retry-After."""


class WorkPool:
    """Runs blocking jobs in at most ``workers`` threads, for the event loop to await.

    Args:
        workers: jobs running at once.
        waiting: jobs that may wait for a worker; one more is :class:`Busy`.
    """

    def __init__(self, *, workers: int = 2, waiting: int = 64) -> None:
        self.workers = workers
        self.waiting = waiting
        self.stopping = threading.Event()
        """Set when the service stops: jobs check it before they write."""
        self._guard = threading.Lock()
        self._running = 0
        self._queued: list[tuple[asyncio.AbstractEventLoop, asyncio.Future[None]]] = []
        self._pending: set[tuple[asyncio.AbstractEventLoop, asyncio.Future[Any]]] = set()

    @property
    def running(self) -> int:
        return self._running

    async def run(self, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        """``fn(*args, **kwargs)`` in a worker thread, once one is free.

        Raises:
            Busy: ``waiting`` jobs wait already (429).
            Unavailable: the pool stopped before or while the job ran (503).
        """
        loop = asyncio.get_running_loop()
        await self._slot(loop)
        try:
            return await self._in_thread(loop, fn, *args, **kwargs)
        finally:
            self._release()

    async def _slot(self, loop: asyncio.AbstractEventLoop) -> None:
        with self._guard:
            if self.stopping.is_set():
                raise Unavailable(STOPPED)
            if self._running < self.workers:
                self._running += 1
                return
            if len(self._queued) >= self.waiting:
                raise Busy(BUSY, retry_after_s=BUSY_RETRY_S)
            turn: asyncio.Future[None] = loop.create_future()
            self._queued.append((loop, turn))
        try:
            await turn  # _release hands its slot over (or stop() refuses it)
        except asyncio.CancelledError:
            with self._guard:
                if (loop, turn) in self._queued:
                    self._queued.remove((loop, turn))
                    raise
            self._release()  # the slot was handed over as the request went away
            raise

    def _release(self) -> None:
        with self._guard:
            while self._queued:
                loop, turn = self._queued.pop(0)
                if not turn.done():
                    loop.call_soon_threadsafe(_settle, turn, None, None)
                    return
            self._running -= 1

    async def _in_thread(self, loop: asyncio.AbstractEventLoop, fn: Callable[..., T],
                         *args: Any, **kwargs: Any) -> T:
        done: asyncio.Future[T] = loop.create_future()
        entry = (loop, done)

        def work() -> None:
            try:
                result, error = fn(*args, **kwargs), None
            except BaseException as exc:  # handed to the request, raised there
                result, error = None, exc
            if not loop.is_closed():
                loop.call_soon_threadsafe(_settle, done, result, error)

        with self._guard:
            if self.stopping.is_set():
                raise Unavailable(STOPPED)
            self._pending.add(entry)
        try:
            threading.Thread(target=work, name="stripescan-work", daemon=True).start()
            return await done
        finally:
            with self._guard:
                self._pending.discard(entry)

    def stop(self) -> None:
        """Refuse new jobs and answer every waiting and running one 503 now."""
        with self._guard:
            self.stopping.set()
            entries = [*self._queued, *self._pending]
            self._queued.clear()
        for loop, future in entries:
            if not loop.is_closed():
                loop.call_soon_threadsafe(_settle, future, None, Unavailable(STOPPED))


def _settle(future: asyncio.Future[Any], result: Any, error: BaseException | None) -> None:
    if future.done():
        return
    if error is not None:
        future.set_exception(error)
    else:
        future.set_result(result)
