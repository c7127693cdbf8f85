"""The slow-work pool (service/work.py): at most ``workers`` jobs at once, ``waiting``
more queued, one beyond refused (429); a stop answers every waiting and running job
at once (503) and refuses new ones."""

from __future__ import annotations

import asyncio
import threading
from typing import Any

import pytest

from stripescan.service.errors import Unavailable
from stripescan.service.work import Busy, WorkPool


def test_jobs_beyond_the_workers_wait_and_beyond_the_queue_are_refused() -> None:
    release = threading.Event()
    running: list[int] = []
    most = [0]
    guard = threading.Lock()

    def job(i: int) -> int:
        with guard:
            running.append(i)
            most[0] = max(most[0], len(running))
        release.wait(10)
        with guard:
            running.remove(i)
        return i * 10

    async def main() -> tuple[list[Any], BaseException | None]:
        pool = WorkPool(workers=2, waiting=3)
        tasks = [asyncio.create_task(pool.run(job, i)) for i in range(5)]
        while pool.running < 2 or len(running) < 2:
            await asyncio.sleep(0.01)
        refused = None
        try:
            await pool.run(job, 99)
        except Busy as exc:
            refused = exc
        release.set()
        return await asyncio.gather(*tasks), refused

    results, refused = asyncio.run(main())
    assert results == [0, 10, 20, 30, 40]
    assert most[0] == 2
    assert isinstance(refused, Busy) and refused.retry_after_s == 2


def test_a_stop_answers_waiting_and_running_jobs_at_once() -> None:
    release = threading.Event()

    async def main() -> list[Any]:
        pool = WorkPool(workers=1, waiting=4)
        tasks = [asyncio.create_task(pool.run(release.wait, 30)) for _ in range(3)]
        while pool.running < 1:
            await asyncio.sleep(0.01)
        await asyncio.sleep(0.05)
        pool.stop()
        answers = await asyncio.wait_for(
            asyncio.gather(*tasks, return_exceptions=True), 2)  # not the 30 s of the job
        with pytest.raises(Unavailable):
            await pool.run(int, 1)
        assert pool.stopping.is_set()
        return answers

    answers = asyncio.run(main())
    release.set()
    assert all(isinstance(a, Unavailable) and "shutting down" in str(a) for a in answers)
