"""The event bus: publishing never waits; frames are never lost; previews may be."""

from __future__ import annotations

import asyncio
import threading
import time

from stripescan.api.events import EventBus, Outgoing


def frames_of(batch: list[Outgoing]) -> list[int]:
    out: list[int] = []
    for item in batch:
        if item.json is None:
            continue
        if item.json["type"] == "frame":
            out.append(item.json["index"])
        elif item.json["type"] == "frames":
            out.extend(f["index"] for f in item.json["frames"])
    return out


def test_a_slow_subscriber_gets_every_frame_batched_and_only_the_last_preview() -> None:
    async def main() -> None:
        bus = EventBus()
        sub = bus.subscribe("r", asyncio.get_running_loop())

        def worker() -> None:  # the scan thread: 2000 frames, a preview with each
            for i in range(2000):
                bus.publish_frame("r", {"type": "frame", "index": i})
                bus.publish_preview("r", {"type": "preview", "index": i}, bytes([i % 256]))
            bus.publish_end("r", {"type": "end"})

        t0 = time.monotonic()
        thread = threading.Thread(target=worker)
        thread.start()
        thread.join()
        assert time.monotonic() - t0 < 2.0  # nobody read: publishing still did not wait
        batch = await sub.next()
        assert frames_of(batch) == list(range(2000))
        assert batch[0].json is not None and batch[0].json["type"] == "frames"
        previews = [b for b in batch if b.json is not None and b.json["type"] == "preview"]
        assert [p.json["index"] for p in previews if p.json] == [1999]
        assert [b.binary for b in batch if b.binary is not None] == [bytes([1999 % 256])]
        assert batch[-1].json == {"type": "end"}
        assert sub.ended

    asyncio.run(main())


def test_single_frames_go_one_by_one_to_a_quick_reader() -> None:
    async def main() -> None:
        bus = EventBus()
        sub = bus.subscribe("r", asyncio.get_running_loop())
        bus.publish_state("r", {"type": "state"})
        bus.publish_frame("r", {"type": "frame", "index": 0})
        batch = await sub.next()
        assert [b.json for b in batch] == [{"type": "state"}, {"type": "frame", "index": 0}]
        bus.publish_frame("r", {"type": "frame", "index": 1})
        assert [b.json for b in await sub.next()] == [{"type": "frame", "index": 1}]

    asyncio.run(main())


def test_a_subscriber_too_far_behind_is_cut_off_not_the_scan() -> None:
    async def main() -> None:
        bus = EventBus(max_frames=100)
        slow = bus.subscribe("r", asyncio.get_running_loop())
        quick = bus.subscribe("r", asyncio.get_running_loop())
        for i in range(150):
            bus.publish_frame("r", {"type": "frame", "index": i})
        assert slow.overflowed and slow.closed
        assert await slow.next() == []
        assert quick.overflowed  # it did not read either
        other = bus.subscribe("r", asyncio.get_running_loop())
        bus.publish_frame("r", {"type": "frame", "index": 150})
        assert frames_of(await other.next()) == [150]

    asyncio.run(main())


def test_publishing_to_a_vanished_loop_does_not_raise() -> None:
    loop = asyncio.new_event_loop()
    bus = EventBus()
    sub = bus.subscribe("r", loop)
    loop.close()
    bus.publish_frame("r", {"type": "frame", "index": 0})
    bus.publish_frame("r", {"type": "frame", "index": 1})
    assert sub.closed
    bus.unsubscribe(sub)
    assert not bus.has_subscribers("r")
