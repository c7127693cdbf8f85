"""The run publisher: what a running scan shows, and to whom.

The queue's worker hands every frame of the running scan to :class:`RunPublisher`,
which keeps the run's live trace, publishes frame, preview, state and end
messages on the :class:`EventBus` (websockets), feeds the 3D view, and saves
progress to the store every :data:`PROGRESS_SAVE_S`. Publishing never waits on a
client: a slow or vanished browser never slows the scan, and a fault of the 3D
view is logged, never passed on to the scan.
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Literal, Protocol

import cv2
import numpy as np
import numpy.typing as npt

from stripescan.control import DEFAULT_BAND_PX
from stripescan.runnames import run_name
from stripescan.scan import FrameEvent, ScanResult
from stripescan.schemas.profiler import LiveProfile
from stripescan.schemas.scans import CompactFrame, ScanPublic
from stripescan.service.events import EventBus, Subscription
from stripescan.service.last_preview import last_profile, save_last_preview
from stripescan.service.messages import EndMessage, FrameMessage, PreviewMessage, StateMessage
from stripescan.service.preview import encode_preview
from stripescan.service.runsfeed import RunsFeed
from stripescan.store import DB_ERRORS, RunRow, Store, db_message, to_jsonable
from stripescan.stripe import BpnnModel

log = logging.getLogger(__name__)

PROGRESS_SAVE_S = 0.5
"""How often a running scan's progress is written to the database, s."""


Bounds = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
"""((x_lo, x_hi), (y_lo, y_hi), (z_lo, z_hi)) of a run without a part, mm."""


class Viewer(Protocol):
    """The 3D view the publisher feeds (:class:`stripescan.viewer.SceneViewer`)."""

    def begin_run(self, run_id: str, label: str, part_name: str | None, *,
                  band_px: tuple[float, float] = ...,
                  bounds_mm: Bounds | None = ..., rotary: bool = ...) -> None: ...

    def add_points(
        self, run_id: str, points: npt.NDArray[np.float64], asw_px: npt.NDArray[np.float64]
    ) -> None: ...

    def set_surface(
        self, run_id: str, vertices: npt.NDArray[np.float64], faces: npt.NDArray[np.int64]
    ) -> None: ...

    def end_run(self, run_id: str) -> None: ...

    def remove_run(self, run_id: str) -> None: ...

    def has_run(self, run_id: str) -> bool: ...

    def show_runs(self, run_ids: list[str], layout: Literal["overlay", "side_by_side"]) -> list[str]:
        ...


@dataclass(frozen=True)
class LastFrame:
    """The latest frame of a run, kept in memory for its cross-section.

    Attributes:
        index: its frame index.
        image: (H, W) uint8 the stripe image (the rig's own array: frames are never
            written to after capture).
        asw_px: its ASW, px (None: none).
    """

    index: int
    image: npt.NDArray[np.uint8]
    asw_px: float | None


@dataclass
class LiveRun:
    """What is known of the scan in progress beyond its database row."""

    id: str
    trace: list[dict[str, Any]] = field(default_factory=list)
    progress: float = 0.0
    points: int = 0
    last_preview: float = float("-inf")
    last_saved: float = field(default_factory=time.monotonic)
    phase: Literal["acquiring", "building_surface"] = "acquiring"
    surface_progress: float | None = None
    last_frame: LastFrame | None = None
    last_event: FrameEvent | None = None
    """The last frame (its picture is kept in the run's folder when the run ends)."""


def row_name(row: RunRow) -> str:
    """The run's name, as History and the operator UI give it (``runnames.run_name``)."""
    return run_name({"label": row.label, "part": row.part, "mode": row.mode,
                     "controller": row.controller, "exposure_ms": row.exposure_ms,
                     "config": row.config})


def compact(record: dict[str, Any]) -> CompactFrame:
    """A frame record as the trace of a state message carries it."""
    return CompactFrame(**{k: record[k] for k in CompactFrame.model_fields})


class RunPublisher:
    """Publishes the running scan to websockets and the 3D view.

    Args:
        store: the run database (progress saves).
        bus: where websocket messages go.
        preview_fps: most stripe previews a second.
        viewer: the 3D view, or None.
        model: the BPNN the runs use (the live profile of a frame without points).
        feed: where every run's changes go (``/ws/runs``; None: a feed of its own).
    """

    def __init__(self, *, store: Store, bus: EventBus, preview_fps: float,
                 viewer: Viewer | None = None, model: BpnnModel | None = None,
                 feed: RunsFeed | None = None) -> None:
        self.store = store
        self.model = model
        self.bus = bus
        self.feed = feed if feed is not None else RunsFeed()
        """The runs feed: the queue's changes (queued, started, state, ended) go there
        with the messages of the run's own websocket."""
        self.viewer = viewer
        self._preview_s = 1.0 / preview_fps
        self._lock = threading.Lock()
        self._live: LiveRun | None = None
        self._ended: tuple[str, LastFrame] | None = None
        self._rows: dict[str, RunRow] = {}
        """The queue's runs that have not ended (queued, running), as the queue last
        changed them: readers take these snapshots instead of the queue's lock."""

    # -- the live run ---------------------------------------------------------------------

    def live(self, run_id: str) -> LiveRun | None:
        """The live state of ``run_id`` while it runs (a copy of its numbers), else None."""
        with self._lock:
            live = self._live
            if live is None or live.id != run_id:
                return None
            return LiveRun(id=live.id, trace=list(live.trace), progress=live.progress,
                           points=live.points, phase=live.phase,
                           surface_progress=live.surface_progress)

    def surface_started(self, run_id: str, fraction: float = 0.0) -> None:
        """Acquisition of the live run stopped: its surface is being built, ``fraction``
        (0..1) of that step done."""
        with self._lock:
            if self._live is not None and self._live.id == run_id:
                self._live.phase = "building_surface"
                self._live.surface_progress = min(max(float(fraction), 0.0), 1.0)

    def publish_state(self, run_id: str, state: StateMessage) -> None:
        """A state message of the live run (its phase or abort changed)."""
        with self._lock:
            self.bus.publish_state(run_id, state)
            self.feed.changed("state", state.scan)

    def last_frame(self, run_id: str) -> tuple[str, LastFrame] | None:
        """The latest frame of ``run_id`` in memory: ("live", frame) while it runs,
        ("last", frame) when it is the run that ended last, else None."""
        with self._lock:
            live, ended = self._live, self._ended
        if live is not None and live.id == run_id and live.last_frame is not None:
            return "live", live.last_frame
        if ended is not None and ended[0] == run_id:
            return "last", ended[1]
        return None

    def subscribe(self, run_id: str, loop: asyncio.AbstractEventLoop,
                  ) -> tuple[Subscription, RunRow | None, list[dict[str, Any]] | None]:
        """A subscription, the run's row as the queue last changed it and its trace so
        far, taken together (in memory, no I/O) so no message is missed or repeated.

        The row is None for a run the queue holds no more (ended: read it from the
        store); the trace is None unless the run is live.
        """
        with self._lock:
            live = self._live
            records = list(live.trace) if live is not None and live.id == run_id else None
            row = self._rows.get(run_id)
            sub = self.bus.subscribe(run_id, loop)
        return sub, row, records

    def row(self, run_id: str) -> RunRow | None:
        """The queued or running run as the queue last changed it (None: not one)."""
        with self._lock:
            return self._rows.get(run_id)

    def queued(self, row: RunRow, scan: ScanPublic | None = None) -> None:
        """A run was queued (its row is the snapshot readers get until it changes);
        ``scan``, its public view, goes to the runs feed."""
        with self._lock:
            self._rows[row.id] = row
            if scan is not None:
                self.feed.changed("queued", scan)

    def run_started(self, row: RunRow, state: StateMessage) -> LiveRun:
        """A run takes the rig: it becomes the live run, with its state message."""
        live = LiveRun(id=row.id)
        with self._lock:
            self._live = live
            self._rows[row.id] = row
            self.bus.publish_state(row.id, state)
            self.feed.changed("started", state.scan)
        return live

    def show_start(self, run_id: str, label: str, part: str,
                   band_px: tuple[float, float], *, rotary: bool = False) -> None:
        """A new run in the 3D view, its points coloured against the run's band
        (``rotary``: a turn, its surface growing round the axis)."""
        if self.viewer is not None:
            self._safely("begin_run", partial(self.viewer.begin_run, band_px=band_px,
                                              rotary=rotary), run_id, label, part)

    def frame(self, live: LiveRun, event: FrameEvent) -> None:
        """One frame of the running scan (called from the worker, never waits). A frame
        without pixels (``image.size == 0``: the scan process's ring overwrote them before
        they were read) is published without a picture."""
        record: dict[str, Any] = to_jsonable(event.record.to_dict())
        message = FrameMessage(**record, total_points=event.total_points,
                               progress=event.progress)
        pixels = event.image.size > 0
        last = LastFrame(index=event.record.index, image=event.image,
                         asw_px=event.record.asw_px)
        with self._lock:
            if pixels:
                live.last_frame = last
                live.last_event = event
            live.trace.append(record)
            live.progress = float(event.progress)
            live.points = int(event.total_points)
            self.bus.publish_frame(live.id, message)
        if self.viewer is not None and event.new_points.shape[0]:
            asw = np.nan if event.record.asw_px is None else event.record.asw_px
            self._safely("add_points", self.viewer.add_points, live.id, event.new_points,
                         np.full(event.new_points.shape[0], asw, dtype=np.float64))
        now = time.monotonic()
        if (pixels and now - live.last_preview >= self._preview_s
                and self.bus.has_subscribers(live.id)):
            live.last_preview = now
            self._preview(live, event)
        if now - live.last_saved >= PROGRESS_SAVE_S:
            live.last_saved = now
            try:
                self.store.update(live.id, progress=live.progress, frames=len(live.trace),
                                  points=live.points)
            except DB_ERRORS as exc:  # the history is away: the scan goes on, its end
                # carries the counts (service/queue.py records it when it is back)
                log.warning("scan %s: progress not saved, the history is unreachable: %s",
                            live.id, db_message(exc))

    def _preview(self, live: LiveRun, event: FrameEvent) -> None:
        try:
            width, height, centers, jpeg = encode_preview(event.image, event.center_cols,
                                                          event.center_rows)
        except (RuntimeError, ValueError, cv2.error):
            log.exception("scan %s: no preview of frame %d", live.id, event.record.index)
            return
        meta = PreviewMessage(index=event.record.index, width=width, height=height,
                              centers=centers, profile=self._profile(event))
        self.bus.publish_preview(live.id, meta, jpeg)

    def _profile(self, event: FrameEvent) -> LiveProfile | None:
        """The frame's live profile (None, logged, when it cannot be made)."""
        return last_profile(event, self.model)

    @staticmethod
    def save_preview(live: LiveRun, run_dir: Path) -> None:
        """The picture of the run's last frame into its folder (none without frames)."""
        if live.last_event is not None:
            save_last_preview(live.last_event, run_dir)

    def run_ended(self, run_id: str, end: EndMessage) -> None:
        """The run left the rig: it is no longer live (its last frame is kept for its
        cross-section until another run ends); its end message."""
        with self._lock:
            if self._live is not None and self._live.id == run_id:
                if self._live.last_frame is not None:
                    self._ended = (run_id, self._live.last_frame)
                self._live = None
            self._rows.pop(run_id, None)
            self.bus.publish_end(run_id, end)
            self.feed.changed("ended", end.scan)

    def show_result(self, run_id: str, result: ScanResult | None) -> None:
        """The run's surface in the 3D view, and its end there."""
        if self.viewer is None:
            return
        surface = result.surface if result is not None else None
        if surface is not None and surface.faces.shape[0]:
            self._safely("set_surface", self.viewer.set_surface, run_id, surface.vertices,
                         surface.faces)
        self._safely("end_run", self.viewer.end_run, run_id)

    def publish_end(self, run_id: str, end: EndMessage) -> None:
        """The end of a run that never took the rig (aborted or interrupted in the queue)."""
        with self._lock:
            self._rows.pop(run_id, None)
            self.bus.publish_end(run_id, end)
            self.feed.changed("ended", end.scan)

    # -- the 3D view of stored runs -------------------------------------------------------

    def show_stored(self, row: RunRow, points: npt.NDArray[np.float64],
                    asw_px: npt.NDArray[np.float64],
                    mesh: tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]] | None) -> None:
        """Put a stored run back into the 3D view."""
        if self.viewer is None:
            return
        band = tuple(row.config.get("band_px", DEFAULT_BAND_PX))
        band_px = (float(band[0]), float(band[1]))
        if row.config.get("motion") == "rotary":  # a turn: no part, its points' extent
            lo, hi = (points.min(axis=0), points.max(axis=0)) if len(points) else ([0.0] * 3,
                                                                                 [1.0] * 3)
            x, y, z = ((float(a), float(b)) for a, b in zip(lo, hi, strict=True))
            bounds: Bounds = (x, y, z)
            self.viewer.begin_run(row.id, row_name(row), None, band_px=band_px,
                                  bounds_mm=bounds, rotary=True)
        else:
            self.viewer.begin_run(row.id, row_name(row), row.part, band_px=band_px,
                                  rotary=row.config.get("stage") == "turntable")
        self.viewer.add_points(row.id, points, asw_px)
        if mesh is not None and mesh[1].shape[0]:
            self.viewer.set_surface(row.id, *mesh)
        self.viewer.end_run(row.id)

    def forget(self, run_id: str) -> None:
        """A deleted run leaves the 3D view (and its last frame the memory)."""
        with self._lock:
            if self._ended is not None and self._ended[0] == run_id:
                self._ended = None
        if self.viewer is not None:
            self._safely("remove_run", self.viewer.remove_run, run_id)

    @staticmethod
    def _safely(what: str, call: Any, *args: Any) -> None:
        """Call the 3D view; its faults are logged, never passed on to the scan."""
        try:
            call(*args)
        except Exception:
            log.exception("3D viewer: %s failed", what)
