"""The run queue: one rig, a FIFO of runs, one worker thread, abort.

Every status change goes through :meth:`stripescan.store.Store.transition`, the one
transition check. The worker runs :func:`stripescan.scan.run_scan` on a rig from
the workstation's rig factory and hands every frame to the
:class:`~stripescan.service.publisher.RunPublisher`. What else needs the rig (Ta and
Tb of a comparison, a set point, a calibration capture) is a job of the same worker
(:meth:`RunQueue.run_job`), so only one rig is ever open; an abort reaches the
running scan's rig (:meth:`~stripescan.devices.Rig.abort`: a stage move stops).

Storage that cannot be written (a full disk, a broken database) is reported, not
crashed on: a request that must write answers 503, a scan that cannot write its
files or progress ends failed with the reason, and the worker goes on. An end
the database refuses is kept in memory, shown, and written when it can be.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from datetime import datetime
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

from stripescan.control import DEFAULT_BAND_PX
from stripescan.devices import DeviceError, Faults, Rig, RigDescription, RigFactory
from stripescan.parts import Part
from stripescan.recording.records import scan_config_from_dict
from stripescan.scan import ScanConfig, ScanResult, run_scan
from stripescan.scan.reprocess import ReplayError, reprocess_run
from stripescan.schemas.scans import ScanPublic
from stripescan.service.catalog import PartCatalog
from stripescan.service.ends import RETRY_S, End, UnrecordedEnds
from stripescan.service.errors import STORAGE_ERRORS, Unavailable, storage_error, writing
from stripescan.service.messages import EndMessage, StateMessage
from stripescan.service.publisher import LiveRun, RunPublisher, row_name
from stripescan.service.runview import RunViews
from stripescan.service.scanhost import ScanHost
from stripescan.store import (
    RunRow,
    RunState,
    Store,
    TransitionError,
    to_jsonable,
    utc_now,
)
from stripescan.stripe import BpnnModel

TOO_LATE = ("too late: acquisition had finished; the run's surface is being built and the "
            "run ends finished")
"""Why an abort is refused (409) once acquisition has stopped."""


class AbortTooLate(TransitionError):
    """An abort arrived after acquisition had finished (the API answers 409)."""


class _StartRefused(Exception):
    """The history refused a queued run's start: it stays queued, tried again."""


log = logging.getLogger(__name__)

SHUTDOWN_ERROR = "aborted: the server shut down during the run"
NOT_STARTED_ERROR = "the server stopped before the run started"
CRASH_ERROR = "the server stopped before the run ended"


def config_from_json(data: dict[str, Any]) -> ScanConfig:
    """The ScanConfig of a stored run (unknown keys, e.g. ``faults``, left out)."""
    return scan_config_from_dict(data)


@dataclass
class _Active:
    """The run the worker is scanning."""

    id: str
    abort: threading.Event = field(default_factory=threading.Event)
    shutdown: bool = False
    rig: Rig | None = None
    """The run's rig once the factory has opened it (an abort stops its stage)."""


T = TypeVar("T")
_WAKE = ""
"""Put on the queue for a job (no run has an empty id): the worker looks at its jobs."""
SHUTTING_DOWN = "the workstation is shutting down"


@dataclass
class _Job:
    """Work on the rig between runs (:meth:`RunQueue.run_job`), and how it ended."""

    work: Callable[[], Any]
    done: threading.Event = field(default_factory=threading.Event)
    result: Any = None
    error: Exception | None = None


class RunQueue:
    """Runs scans one at a time on one rig, in the order they were asked for.

    Args:
        store: the run database.
        publisher: shows the running scan.
        rig_factory: makes the rig of each run.
        realtime: pace frames at the camera's rate.
        views: stored runs as the API shows them (for the state and end messages).
        model: the BPNN of the scans, loaded once (None: the shipped weights).
        parts: the workstation's part catalogue (None: the shipped sample parts).
        rigs_for: the rig factory of a run by its config's ``calibration`` (None: always
            ``rig_factory``).
        host: the scan process (``Settings.scan_process``; None: scans in the worker).

    ``end_listeners`` are called in the worker after each run has ended and been shown
    (the manager's retention): the queue knows nothing else of who made it.

    ``lock`` orders the status changes (store.transition) of the worker and of the
    requests that change runs. Readers never take it: every change is published to the
    publisher with its message (the run's row, :meth:`RunPublisher.queued`,
    ``run_started``, ``run_ended``, ``publish_end``), where a reader gets a snapshot of
    the row, the live trace and a subscription together, under the publisher's lock
    alone (in memory: it is never held across I/O).
    """

    def __init__(self, *, store: Store, publisher: RunPublisher, rig_factory: RigFactory,
                 realtime: bool, views: RunViews,
                 model: BpnnModel | None = None, parts: PartCatalog | None = None,
                 rigs_for: Callable[[str | None], RigFactory] | None = None,
                 host: ScanHost | None = None) -> None:
        self.store = store
        self.host = host
        """Runs the scans in a process of its own (None: in the worker thread)."""
        self.publisher = publisher
        self.rig_factory = rig_factory
        self.realtime = realtime
        self._views = views
        self._model = model
        self._parts = parts if parts is not None else PartCatalog()
        self._rigs_for = rigs_for or (lambda _: self.rig_factory)
        self.end_listeners: list[Callable[[str], None]] = []
        """Called in the worker after each run has ended and been shown (retention)."""
        self.lock = threading.RLock()
        self._queue: queue.Queue[str | None] = queue.Queue()
        self._active: _Active | None = None
        self._stopping = False
        self._thread: threading.Thread | None = None
        self._unrecorded = UnrecordedEnds(store)
        self._abort_times: dict[str, datetime] = {}
        self._jobs: deque[_Job] = deque()
        self.last_rig: RigDescription | None = None
        """What the last rig a run opened said of itself (service/limits.py)."""

    # -- life -----------------------------------------------------------------------------

    def start(self) -> None:
        """Start the worker; queued runs in the store (none after recovery) are queued again."""
        for run_id in self.store.ids_in(frozenset({RunState.QUEUED})):
            row = self.store.get(run_id)
            if row is not None:
                self.publisher.queued(row)
            self._queue.put(run_id)
        self._thread = threading.Thread(target=self._work, name="stripescan-scan", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float) -> None:
        """Abort the running scan (it ends as aborted), drop the queue, join the worker."""
        with self.lock:
            self._stopping = True
            if self._active is not None:
                self._active.shutdown = True
                self._active.abort.set()
            for run_id in self.store.ids_in(frozenset({RunState.QUEUED})):
                try:
                    row = self.store.transition(run_id, RunState.INTERRUPTED, ended_at=utc_now(),
                                                error=NOT_STARTED_ERROR)
                except (KeyError, TransitionError):
                    continue
                self.publisher.publish_end(run_id, self._end_message(row))
        self._queue.put(None)
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                log.error("the scan worker did not stop within %.0f s", timeout_s)
        if self.host is not None:
            self.host.stop()
        self.record_ends()

    @property
    def stopping(self) -> bool:
        with self.lock:
            return self._stopping

    @property
    def active_id(self) -> str | None:
        with self.lock:
            return self._active.id if self._active is not None else None

    @property
    def active_id_now(self) -> str | None:
        """:attr:`active_id` without the lock (one reference read): for /api/health."""
        active = self._active
        return active.id if active is not None else None

    # -- ends the database has not taken yet ----------------------------------------------

    def with_end(self, row: RunRow) -> RunRow:
        """The stored run, with its end if the database could not record it yet."""
        end = self._unrecorded.get(row.id)
        return row if end is None else replace(row, status=end.status, **end.fields)

    def record_ends(self) -> None:
        """Write the ends the database refused (a disk that has room again, a database
        server back): service/ends.py."""
        with self.lock:
            self._unrecorded.record()

    @property
    def unrecorded(self) -> int:
        """Ended runs whose end the history has not taken yet."""
        return len(self._unrecorded)

    # -- acting ---------------------------------------------------------------------------

    def enqueue(self, create: Callable[[], RunRow]) -> RunRow:
        """Store a new run with ``create()`` and queue it (503 while shutting down)."""
        with self.lock:
            if self._stopping:
                raise Unavailable("the workstation is shutting down")
            with writing():
                row = create()
            self.publisher.queued(row, self.public(row))  # the runs feed's "queued"
            self._queue.put(row.id)
        return row

    def abort(self, run_id: str, row: RunRow) -> RunRow:
        """Abort a queued run now, or ask the running one to stop after its frame.

        Raises:
            TransitionError: the run has already ended.
        """
        with self.lock:
            self.store.check_own(row)  # another station's run: 409 naming it
            active = self._active if self._active is not None and self._active.id == run_id \
                else None
            if active is not None and row.status is RunState.QUEUED:
                # Taken by the worker, its live view not told yet (the caller's row is the
                # live view's): the store says running, and the run must be stopped.
                row = self.store.get(run_id) or row
            if row.status is RunState.QUEUED:
                with writing():
                    row = self.store.transition(run_id, RunState.ABORTED, ended_at=utc_now())
                self.publisher.publish_end(run_id, self._end_message(row))
            elif row.status is RunState.RUNNING and active is not None:
                live = self.publisher.live(run_id)
                if live is not None and live.phase == "building_surface":
                    raise AbortTooLate(f"scan {run_id}: {TOO_LATE}")
                if not active.abort.is_set():
                    self._abort_times[run_id] = utc_now()
                    active.abort.set()
                    self._stop_stage(active)
                    self.publisher.publish_state(run_id, self._state_message(row))
            else:
                raise TransitionError(f"scan {run_id} is {row.status.value}: only queued or "
                                      "running scans can be aborted")
            return row

    def public(self, row: RunRow) -> ScanPublic:
        """The API's view of a stored run: its end if the database could not record it
        yet, the live numbers of the running one, when an abort of it was taken."""
        return self._views.public(self.with_end(row), abort_time=self.abort_time(row.id))

    def abort_time(self, run_id: str) -> datetime | None:
        """When the server took an abort of the run (None: never; not kept over restarts).
        One dict read, without the lock (writers hold it): readers never wait on it."""
        return self._abort_times.get(run_id)

    def delete(self, run_id: str) -> Path | None:
        """Delete an ended run (KeyError: no such run); its folder, moved to the trash,
        for the caller to remove once it holds no lock (:meth:`Store.discard`)."""
        with self.lock:
            self.record_ends()
            with writing():
                moved = self.store.discard(run_id)
            return moved

    # -- the worker -----------------------------------------------------------------------

    def run_job(self, work: Callable[[], T]) -> T:
        """Run ``work`` on the worker, where the scans run, as soon as the rig is free
        (after the running scan, before the queued ones), and wait for its answer. A rig
        it opens through the factory is the only one open meanwhile; it closes it.

        Raises:
            Unavailable: the workstation is shutting down, or its worker is not running.
            Exception: whatever ``work`` raises.
        """
        job = _Job(work)
        with self.lock:
            if self._stopping or self._thread is None:
                raise Unavailable(SHUTTING_DOWN if self._stopping
                                  else "the scan worker is not running")
            self._jobs.append(job)
        self._queue.put(_WAKE)
        job.done.wait()
        if job.error is not None:
            raise job.error
        return job.result  # type: ignore[no-any-return]

    def jobs_waiting(self) -> int:
        """Jobs asked for that have not started yet."""
        with self.lock:
            return len(self._jobs)

    def _run_jobs(self) -> None:
        """Run the waiting jobs, in order (refused when shutting down)."""
        while True:
            with self.lock:
                if not self._jobs:
                    return
                job, stopping = self._jobs.popleft(), self._stopping
            try:
                if stopping:
                    raise Unavailable(SHUTTING_DOWN)
                job.result = job.work()
            except Exception as exc:  # the caller gets it
                job.error = exc
            finally:
                job.done.set()

    @staticmethod
    def _stop_stage(active: _Active) -> None:
        """Stop the running run's stage move (a long GRBL jog), if its rig is open."""
        if active.rig is None:
            return
        try:
            active.rig.abort()
        except DeviceError as exc:  # e.g. the rig closed meanwhile: the frame loop stops
            log.warning("scan %s: the stage could not be stopped: %s", active.id, exc)

    def _work(self) -> None:
        due: deque[str] = deque()  # taken from the queue, not started yet, in order
        retry_at = 0.0  # the history refused the first one's start: not before then
        while True:
            wait = (max(0.0, retry_at - time.monotonic()) if due
                    else RETRY_S if self._unrecorded.retrying else None)
            try:  # an end or a start waits for the history: tried again every RETRY_S
                item = self._queue.get(timeout=wait)
            except queue.Empty:
                self.record_ends()
                item = _WAKE
            self._run_jobs()
            if item is None:
                return
            if item != _WAKE:
                due.append(item)
            if not due or time.monotonic() < retry_at:
                continue
            run_id = due.popleft()
            try:
                self._run_one(run_id)
            except _StartRefused:  # it stays queued in the history, and first in line
                due.appendleft(run_id)
                retry_at = time.monotonic() + RETRY_S
            except Exception:  # keep the worker alive whatever one run does
                log.exception("scan %s: unexpected failure of the worker", run_id)

    def _take(self, run_id: str) -> tuple[RunRow, _Active] | None:
        """Mark a queued run running (None: it was aborted or deleted while it waited).

        Raises:
            _StartRefused: the history could not be written; the run stays queued.
        """
        with self.lock:
            if self._stopping:
                return None
            self.record_ends()
            try:
                row = self.store.transition(run_id, RunState.RUNNING, started_at=utc_now())
            except (KeyError, TransitionError):
                return None
            except STORAGE_ERRORS as exc:  # it stays queued in the history
                log.error("scan %s not started: %s", run_id, storage_error(exc))
                raise _StartRefused(run_id) from exc
            self._active = _Active(id=run_id)
            return row, self._active

    def _run_one(self, run_id: str) -> None:
        taken = self._take(run_id)
        if taken is None:
            return
        row, active = taken
        label = row_name(row)
        with self.lock:
            live = self.publisher.run_started(row, self._state_message(row))
        band = row.config.get("band_px", DEFAULT_BAND_PX)
        self.publisher.show_start(run_id, label, row.part, (float(band[0]), float(band[1])),
                                  rotary=row.config.get("stage") == "turntable")
        result, end = self._scan(row, active, live)
        self.publisher.save_preview(live, self.store.run_dir(run_id))
        with self.lock:
            try:
                row = self.store.transition(run_id, end.status, **end.fields)
            except STORAGE_ERRORS as exc:
                # Shown as ended now; written before the next run or at shutdown. If the
                # database never takes it, the next start marks the run interrupted.
                log.error("scan %s ended %s, but it could not be recorded: %s", run_id,
                          end.status.value, storage_error(exc))
                self._unrecorded.add(run_id, end)
            finally:
                self._active = None
            self.publisher.run_ended(run_id, self._end_message(row))
        self.publisher.show_result(run_id, result)
        for listener in self.end_listeners:
            listener(run_id)

    def _end_message(self, row: RunRow) -> EndMessage:
        return EndMessage(scan=self.public(row))

    def _state_message(self, row: RunRow) -> StateMessage:
        return StateMessage(scan=self.public(row), trace=[])


    def _execute(self, row: RunRow, active: _Active, live: LiveRun) -> ScanResult:
        """Scan ``row`` on a rig of the factory, or, for a run that reprocesses another
        (``config["reprocess"]``), replay that run's kept frames with its settings."""
        config = config_from_json(row.config)
        part = self._parts.load(config.part)
        on_frame = partial(self.publisher.frame, live)
        on_surface = partial(self._surface_started, row)
        source = row.config.get("reprocess")
        if source:
            return reprocess_run(
                self.store.run_dir(source["source_id"]), asw_method=config.asw_method,
                centres=config.centres, out_dir=self.store.run_dir(row.id), part=part,
                label=config.label, model=self._model, on_frame=on_frame,
                should_abort=active.abort.is_set)
        if self.host is not None:  # the rig and the loop in the scan process
            return self.host.scan(
                self.host.job(row.id, row.config, out_dir=self.store.run_dir(row.id),
                              realtime=self.realtime, abort_reason=SHUTDOWN_ERROR),
                abort=active.abort, shutdown=lambda: active.shutdown, on_frame=on_frame,
                on_rig=partial(setattr, self, "last_rig"), on_surface=on_surface)
        faults = Faults(**row.config["faults"]) if row.config.get("faults") else None
        rigs = self._rigs_for(config.calibration)

        def open_rig(p: Part, seed: int, _: Faults | None) -> Rig:
            active.rig = rigs(p, seed, faults)  # run_scan closes it
            self.last_rig = active.rig.describe()
            return active.rig

        return run_scan(
            config, part=part, model=self._model, rig_factory=open_rig,
            on_frame=on_frame, should_abort=active.abort.is_set,
            out_dir=self.store.run_dir(row.id), realtime=self.realtime,
            abort_reason=lambda: SHUTDOWN_ERROR if active.shutdown else None,
            on_surface=on_surface)

    def _surface_started(self, row: RunRow, fraction: float) -> None:
        """Acquisition stopped: the run's phase becomes building_surface, with the fraction
        of its surface step done (a state message each time)."""
        with self.lock:
            self.publisher.surface_started(row.id, fraction)
            self.publisher.publish_state(row.id, self._state_message(row))

    def _scan(self, row: RunRow, active: _Active,
              live: LiveRun) -> tuple[ScanResult | None, End]:
        """Run the scan of ``row``; its result and how it ended."""
        result: ScanResult | None = None
        try:
            result = self._execute(row, active, live)
            status, error = RunState(result.status), result.error
            metrics = to_jsonable(result.metrics)
            frames, points = len(result.records), int(result.points.shape[0])
        except STORAGE_ERRORS as exc:
            log.error("scan %s failed: %s", row.id, storage_error(exc))
            status, error, metrics = RunState.FAILED, storage_error(exc), {}
            frames, points = len(live.trace), live.points
        except ReplayError as exc:  # the frames a reprocessing run replays are gone or broken
            status, error, metrics = RunState.FAILED, str(exc), {}
            frames, points = len(live.trace), live.points
        except Exception as exc:
            log.exception("scan %s failed", row.id)
            status, error, metrics = RunState.FAILED, f"{type(exc).__name__}: {exc}", {}
            frames, points = len(live.trace), live.points
        if status is RunState.ABORTED and active.shutdown:
            error = error or SHUTDOWN_ERROR
        progress = 1.0 if status is RunState.FINISHED else live.progress
        return result, End(status, {"ended_at": utc_now(), "progress": progress,
                                     "frames": frames, "points": points, "metrics": metrics,
                                     "error": error})
