"""The event bus: publishing never waits; frames are never lost; previews may be."""

from __future__ import annotations

import asyncio
import json
import threading
import time
from datetime import UTC, datetime

from stripescan.schemas.scans import ScanPublic
from stripescan.service.events import EventBus, Outgoing
from stripescan.service.messages import (
    EndMessage,
    FrameMessage,
    FramesMessage,
    PreviewMessage,
    StateMessage,
    parse_message,
)
from stripescan.store import RunState

SCAN = ScanPublic(
    id="0" * 32, part="sphere", mode="adaptive", controller="linear", exposure_ms=2.0,
    label=None, status=RunState.RUNNING, progress=0.0, frames=0, points=0,
    created_at=datetime(2024, 1, 1, tzinfo=UTC), started_at=None, ended_at=None, error=None,
    metrics={}, files=[], comparison_id=None, config={},
)
STATE = StateMessage(scan=SCAN, trace=[])
END = EndMessage(scan=SCAN.model_copy(update={"status": RunState.FINISHED}))


def frame(i: int) -> FrameMessage:
    return FrameMessage(
        index=i, time_s=0.1 * i, stage_mm=0.5 * i, exposure_ms=2.0, asw_px=None if i % 3 else 9.5,
        valid=i % 2 == 0, effective_columns=i, points=i, next_exposure_ms=2.5, in_band=i % 2 == 0,
        used=i % 3 == 0,
        total_points=i * (i + 1) // 2, progress=i / 2000,
    )


def preview(i: int) -> PreviewMessage:
    return PreviewMessage(index=i, width=640, height=480, centers=[(1.0, 2.0)])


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
                bus.publish_frame("r", frame(i))
                bus.publish_preview("r", preview(i), bytes([i % 256]))
            bus.publish_end("r", END)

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
        assert batch[-1].json == END.model_dump(mode="json")
        assert sub.ended

    asyncio.run(main())


def test_single_frames_go_one_by_one_to_a_quick_reader() -> None:
    async def main() -> None:
        bus = EventBus()
        sub = bus.subscribe("r", asyncio.get_running_loop())
        bus.publish_state("r", STATE)
        bus.publish_frame("r", frame(0))
        batch = await sub.next()
        assert [b.json for b in batch] == [STATE.model_dump(mode="json"),
                                           frame(0).model_dump(mode="json")]
        bus.publish_frame("r", frame(1))
        assert [b.json for b in await sub.next()] == [frame(1).model_dump(mode="json")]

    asyncio.run(main())


def test_a_subscriber_too_far_behind_is_cut_off_not_the_scan() -> None:
    async def main() -> None:
        bus = EventBus(max_frames=100)
        slow = bus.subscribe("r", asyncio.get_running_loop())
        quick = bus.subscribe("r", asyncio.get_running_loop())
        for i in range(150):
            bus.publish_frame("r", frame(i))
        assert slow.overflowed and slow.closed
        assert await slow.next() == []
        assert quick.overflowed  # it did not read either
        other = bus.subscribe("r", asyncio.get_running_loop())
        bus.publish_frame("r", frame(150))
        assert frames_of(await other.next()) == [150]

    asyncio.run(main())


def test_publishing_to_a_vanished_loop_does_not_raise() -> None:
    loop = asyncio.new_event_loop()
    bus = EventBus()
    sub = bus.subscribe("r", loop)
    loop.close()
    bus.publish_frame("r", frame(0))
    bus.publish_frame("r", frame(1))
    assert sub.closed
    bus.unsubscribe(sub)
    assert not bus.has_subscribers("r")


def test_every_text_sent_is_the_json_of_its_message_and_a_batch_is_a_frames_message() -> None:
    """The texts the bus writes (a batch's by concatenation) parse back, as the schemas of
    messages.py, into the very messages published."""

    async def main() -> None:
        bus = EventBus()
        sub = bus.subscribe("r", asyncio.get_running_loop())
        bus.publish_state("r", STATE)
        for i in range(3):
            bus.publish_frame("r", frame(i))
        bus.publish_preview("r", preview(2), b"jpeg")
        bus.publish_end("r", END)
        batch = await sub.next()
        texts = [b.text for b in batch if b.text is not None]
        parsed = [parse_message(t) for t in texts]
        assert parsed == [STATE, FramesMessage(frames=[frame(0), frame(1), frame(2)]),
                          preview(2), END]
        assert [json.loads(t) for t in texts] == [b.json for b in batch if b.json is not None]
        assert texts[1] == FramesMessage(frames=[frame(i) for i in range(3)]).model_dump_json()

    asyncio.run(main())


def test_frames_that_come_faster_than_the_batch_interval_go_out_together() -> None:
    """A quick reader of a scan at 200 fps (5 ms a frame) gets at most one send per
    50 ms batch interval: 40 frames in 0.2 s arrive in about 4-6 sends, in order."""
    async def main() -> None:
        bus = EventBus(batch_s=0.05)
        sub = bus.subscribe("r", asyncio.get_running_loop())

        def worker() -> None:
            for i in range(40):
                bus.publish_frame("r", frame(i))
                time.sleep(0.005)
            bus.publish_end("r", END)

        thread = threading.Thread(target=worker)
        thread.start()
        sends: list[list[Outgoing]] = []
        t_sends: list[float] = []
        while not sub.ended:
            sends.append(await sub.next())
            t_sends.append(time.monotonic())
        thread.join()
        assert [i for batch in sends for i in frames_of(batch)] == list(range(40))
        assert 2 <= len(sends) <= 8, [frames_of(b) for b in sends]
        gaps = [b - a for a, b in zip(t_sends, t_sends[1:-1], strict=False)]
        assert all(g >= 0.045 for g in gaps), gaps  # the end itself is not held back

    asyncio.run(main())
