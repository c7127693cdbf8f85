"""The ScanManager: what the routes ask of the workstation's runs.

It validates what a request asks for and puts it together from three parts: the
:class:`~stripescan.service.queue.RunQueue` (one rig, FIFO, states, abort), the
:class:`~stripescan.service.publisher.RunPublisher` (event bus, previews, 3D view,
progress saves) and the store. Ta/Tb and the set point are measured by
:mod:`stripescan.scan` as jobs of the queue (:mod:`stripescan.service.rigjobs`): on
the queue's worker, with a rig from the same factory as the scans, never beside one.
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from dataclasses import asdict, replace
from functools import partial
from pathlib import Path
from typing import Any

from stripescan.devices import RigFactory, device_config, rig_factory
from stripescan.geometry.sensorprofile import DEFAULT_PROFILE
from stripescan.parts import Part, PartError, list_parts
from stripescan.recording.replay import has_frames
from stripescan.runnames import RUN_PALETTE, distinct_run_id
from stripescan.scan import ScanConfig, read_frames_csv
from stripescan.scan.setpoint import default_stages_mm
from stripescan.scan.turntable import is_rotary
from stripescan.schemas.common import MAX_LABEL_CHARS
from stripescan.schemas.compare import (
    CompareCreate,
    ComparePublic,
    CompareRun,
    ComparisonPublic,
    FixedSweepPublic,
    VerdictPublic,
)
from stripescan.schemas.scans import (
    FramePublic,
    ReprocessCreate,
    ScanCreate,
    ScanPublic,
    ScansPublic,
)
from stripescan.schemas.setpoint import SetPointCreate, SetPointPublic
from stripescan.service import rigjobs
from stripescan.service.calibrations import RIG, CalibrationStore
from stripescan.service.catalog import PartCatalog
from stripescan.service.errors import (
    InvalidRequest,
    NotFound,
    Unavailable,
    storage_error,
    writing,
)
from stripescan.service.events import EventBus, Subscription
from stripescan.service.imports import reprocess_rotary
from stripescan.service.jobs import JobService
from stripescan.service.limits import RunLimits, check_request, run_limits, set_point_of
from stripescan.service.messages import EndMessage, StateMessage
from stripescan.service.placement import check_placement
from stripescan.service.publisher import RunPublisher, Viewer, compact
from stripescan.service.queue import (
    CRASH_ERROR,
    NOT_STARTED_ERROR,
    SHUTDOWN_ERROR,
    RunQueue,
    config_from_json,
)
from stripescan.service.runsfeed import RunsFeed
from stripescan.service.runview import RigChooser, RunViews
from stripescan.service.scanhost import ScanHost
from stripescan.service.stations import StationsWatch
from stripescan.service.storage import StorageKeeper, calibration_users, refuse_replayed
from stripescan.service.verdicts import MatchedRuns, verdict_runs, view_verdict
from stripescan.settings import Settings
from stripescan.store import (
    DB_ERRORS,
    FINAL,
    RunRow,
    RunState,
    Store,
    TransitionError,
    db_message,
    new_run_id,
)
from stripescan.stripe import BpnnModel

__all__ = ["CRASH_ERROR", "NOT_STARTED_ERROR", "SHUTDOWN_ERROR", "ScanManager", "Viewer",
           "storage_error"]

log = logging.getLogger(__name__)

SWEEP_BUSY = "a set-point measurement is running: try again when it has ended (a few seconds)"
FAULTS_REFUSED = "fault injection is off on this workstation (allow_fault_injection)"


class ScanManager:
    """Runs scans one at a time, in the order they were asked for, and shows them.

    Args:
        store: the run database.
        bus: where websocket updates go.
        settings: the workstation settings (``realtime``, ``preview_fps``, ``rig``).
        viewer: the 3D view, or None.
        rigs: the rig factory (default: the one ``settings.rig`` names).
        model: the BPNN, loaded once at start-up (None: the shipped weights).
        parts: the workstation's part catalogue (default: one of ``settings.part_dirs``).
    """

    def __init__(self, *, store: Store, bus: EventBus, settings: Settings,
                 viewer: Viewer | None = None, rigs: RigFactory | None = None,
                 model: BpnnModel | None = None, parts: PartCatalog | None = None) -> None:
        self.store = store
        self.bus = bus
        self.settings = settings
        self.viewer = viewer
        self.rigs = rigs if rigs is not None else rig_factory(
            settings.rig, device_config(settings))
        self.model = model
        self.parts = parts if parts is not None else PartCatalog(settings.part_dirs)
        self.calibrations = CalibrationStore(settings.data_dir, store.calibrations)
        self.calibrations.share()  # those made before the history kept calibrations
        self.feed = RunsFeed()
        """Every run's changes, for ``/ws/runs`` (the queue's go through the publisher)."""
        self.publisher = RunPublisher(store=store, bus=bus, preview_fps=settings.preview_fps,
                                      viewer=viewer, model=model, feed=self.feed)
        self.storage = StorageKeeper(store=store, settings=settings)
        self.matched = MatchedRuns()  # the compare view's verdicts, a cloud read once
        self.rigs_for = RigChooser(self.rigs, self.calibrations)
        """The rig factory of a run by its calibration (None or "rig": the rig's own)."""
        self.queue = RunQueue(store=store, publisher=self.publisher, rig_factory=self.rigs,
                              realtime=settings.realtime, host=ScanHost(
                                  settings, self.calibrations) if settings.scan_process else None,
                              views=RunViews(store=store, publisher=self.publisher,
                                             storage=self.storage),
                              model=model, parts=self.parts, rigs_for=self.rigs_for)
        self.queue.end_listeners.append(self._after_run)
        self.importing = threading.Lock()
        """Held while a recording is imported or a turn reprocessed: one at a time (503)."""
        self._sweeping = threading.Lock()
        """Held while a set-point sweep runs: one at a time, the others are 503."""
        self.jobs = JobService(store, queue_scan=self.create, check_part=self._part)
        """Inspection jobs: their runs go through this queue, measured when they end."""
        self.stations = StationsWatch(store=store, feed=self.feed, public=self.public)
        """Other stations' run changes into the feed (a shared PostgreSQL history)."""

    # -- life -----------------------------------------------------------------------------

    def start(self) -> None:
        """Start the worker (queued runs are queued again) and the other stations' watch."""
        self.queue.start()
        self.stations.start()

    def stop(self, timeout_s: float | None = None) -> None:
        """Abort the running scan (it ends as aborted), drop the queue, join the worker,
        then retention's removals (StorageKeeper.stop): ``timeout_s`` in all, default the
        settings' ``worker_stop_s``."""
        until = time.monotonic() + (self.settings.worker_stop_s if timeout_s is None
                                    else timeout_s)
        self.queue.stop(until - time.monotonic())
        self.storage.stop(until - time.monotonic())
        self.stations.stop()
        self.bus.close_all()
        self.feed.close_all()

    @property
    def active_id(self) -> str | None:
        return self.queue.active_id

    def queued_count(self) -> int:
        return self.store.count(RunState.QUEUED)

    def health(self) -> tuple[str | None, int, str | None]:
        """(the running run, how many are queued, why the history is unreachable or
        None), taking no lock: /api/health."""
        try:
            return self.queue.active_id_now, self.store.count_now(RunState.QUEUED), None
        except DB_ERRORS as exc:
            return self.queue.active_id_now, 0, db_message(exc)

    # -- reading --------------------------------------------------------------------------

    def _row(self, run_id: str) -> RunRow:
        """The run: a queued or running one as the queue last changed it (no store read,
        so no wait on a write of the worker), else from the store."""
        row = self.publisher.row(run_id) or self.store.get(run_id)
        if row is None:
            raise NotFound(f"scan {run_id!r} not found")
        return self.queue.with_end(row)

    def public(self, row: RunRow) -> ScanPublic:
        """The API's view of a stored run, with the live numbers of the running one."""
        return self.queue.public(row)

    def _after_run(self, run_id: str) -> None:
        """A run ended: measure it if a job asked for it, then apply the retention
        setting (their faults logged, never raised)."""
        try:
            self.jobs.after_run(run_id)
        except Exception:
            log.exception("measuring run %s for its job failed", run_id)
        try:
            self.apply_retention(later=True)  # the next run waits for no folder's removal
        except Exception:
            log.exception("retention after run %s failed", run_id)

    def apply_retention(self, *, later: bool = False) -> list[str]:
        """Delete what retention does not keep (StorageKeeper.victims; ``later``: as delete)."""
        deleted = []
        for run_id in self.storage.victims():
            try:
                self.delete(run_id, later=later)
            except (NotFound, TransitionError):
                continue  # gone already, or needed meanwhile
            deleted.append(run_id)
        if deleted:
            log.info("retention %s deleted %d run(s)", self.storage.retention.model_dump(),
                     len(deleted))
        return deleted

    def read(self, run_id: str) -> ScanPublic:
        return self.public(self._row(run_id))

    def list_scans(self, *, part: str | None = None, status: RunState | None = None,
                   mode: str | None = None, comparison_id: str | None = None,
                   station: str | None = None, limit: int = 100, offset: int = 0,
                   now: bool = False) -> ScansPublic:
        rows, count = self.store.list_runs(part=part, status=status, mode=mode,
                                           comparison_id=comparison_id, station=station,
                                           limit=limit, offset=offset, now=now)
        return ScansPublic(data=[self.public(r) for r in rows], count=count)

    def _stored_records(self, run_id: str) -> list[dict[str, Any]]:
        path = self.store.file_path(run_id, "frames.csv")
        return read_frames_csv(path.read_bytes()) if path is not None else []

    def _records(self, run_id: str) -> list[dict[str, Any]]:
        """Frame records so far: live for the running scan, else from frames.csv."""
        live = self.publisher.live(run_id)
        return live.trace if live is not None else self._stored_records(run_id)

    def trace(self, run_id: str) -> list[FramePublic]:
        self._row(run_id)
        return [FramePublic(**r) for r in self._records(run_id)]

    def compare_runs(self, ids: list[str]) -> ComparePublic:
        runs, judged = [], []
        for run_id in ids:
            public = self.read(run_id)
            records = self._records(run_id)
            runs.append(CompareRun(**public.model_dump(), trace=[compact(r) for r in records]))
            judged.append((public, records))
        if not all(r.status in FINAL for r in runs):
            return ComparePublic(runs=runs)
        return ComparePublic(runs=runs, verdict=VerdictPublic.model_validate(
            view_verdict(verdict_runs(judged, part_of=self._part_or_none,
                                      cloud_of=lambda i: self.store.file_path(i, "cloud.ply")),
                         matched_of=self.matched.get)))

    def _part_or_none(self, name: str) -> Part | None:
        try:
            return self._part(name)
        except (NotFound, InvalidRequest):
            return None  # deleted, or an imported run's: no truth

    def file(self, run_id: str, name: str) -> tuple[RunRow, Path]:
        """The run and the path of one of its files (404 when missing)."""
        row = self._row(run_id)
        path = self.store.path_of(row, name)
        if path is None:
            raise self.storage.missing(row, name)
        return row, path

    def subscribe(self, run_id: str, loop: asyncio.AbstractEventLoop,
                  ) -> tuple[Subscription, StateMessage, EndMessage | None]:
        """A websocket's subscription and first message, taken together so no frame is
        missed or repeated (the publisher's snapshot, not the queue's lock); and the end
        message when the run has already ended. It reads files: call it off the loop."""
        sub, row, records = self.publisher.subscribe(run_id, loop)
        try:
            row = row or self._row(run_id)  # not queued or running: as stored
            if records is None:
                records = [] if row.status is RunState.QUEUED else self._stored_records(run_id)
            public = self.public(row)
        except BaseException:
            self.bus.unsubscribe(sub)
            raise
        end = EndMessage(scan=public) if row.status in FINAL else None
        return sub, StateMessage(scan=public, trace=[compact(r) for r in records]), end

    def unsubscribe(self, sub: Subscription) -> None:
        self.bus.unsubscribe(sub)

    # -- calibrations ---------------------------------------------------------------------

    def resolve_calibration(self, name: str | None, motion: str | None = None) -> str:
        """The calibration a new run uses (:meth:`CalibrationStore.resolve`)."""
        return self.calibrations.resolve(name, motion)

    def run_limits(self, calibration: str | None = None) -> RunLimits:
        """What a run on ``calibration`` (a resolved name; None: the active) is held to:
        its sensor profile's theta_w, the exposure range of the queue's last rig (else
        the profile's). The rig's own calibration: the last rig's profile, else the
        default (service/limits.py)."""
        name = self.calibrations.active_id if calibration is None else calibration
        rig = self.queue.last_rig
        if name is not None and name != RIG:
            profile, source = self.calibrations.profile_of(name)
        elif rig is not None and rig.calibration.sensor_profile is not None:
            profile, source = rig.calibration.sensor_profile, f"rig {rig.kind}"
        else:
            profile, source = DEFAULT_PROFILE, "default"
        return run_limits(profile, source, rig)

    def delete_calibration(self, cal_id: str) -> None:
        """Delete a calibration (409: the active one, or one a queued or running run uses)."""
        with self.queue.lock:  # no scan of it is queued meanwhile
            users = calibration_users(self.store, cal_id)
            moved = self.calibrations.delete(cal_id, in_use=users)
        self.calibrations.discard(moved)  # its files: outside the queue's lock

    # -- acting ---------------------------------------------------------------------------

    def _part(self, name: str) -> Part:
        known = list_parts(parts_dir=self.settings.part_dirs)
        if name not in known:
            raise NotFound(f"unknown part {name!r} (known: {', '.join(known)})")
        try:
            return self.parts.load(name)
        except (FileNotFoundError, PartError) as exc:
            if name not in list_parts(parts_dir=self.settings.part_dirs):  # deleted meanwhile
                raise NotFound(f"unknown part {name!r} (deleted)") from None
            raise InvalidRequest("part", str(exc)) from None

    def create(self, body: ScanCreate, *, comparison_id: str | None = None) -> ScanPublic:
        """Queue a run; the worker starts it when the rig is free (FIFO)."""
        if body.faults is not None and not self.settings.allow_fault_injection:
            raise InvalidRequest("faults", FAULTS_REFUSED)
        part = self._part(body.part)
        config = check_placement(part, ScanConfig(**body.model_dump(
            exclude={"faults", "band_px", "target_px"})),
                                 kind=self.settings.rig, stage_kind=self.settings.stage_kind)
        calibration = self.resolve_calibration(body.calibration, _motion(config.stage))
        limits = self.run_limits(calibration)
        band, target = set_point_of(limits, body.band_px, body.target_px)
        check_request(limits, band_px=band, exposure_ms=body.exposure_ms)
        config = replace(config, band_px=band, target_px=target, calibration=calibration)
        return self._enqueue(config, body.faults.model_dump() if body.faults else None,
                             comparison_id)

    def _enqueue(self, config: ScanConfig, faults: dict[str, Any] | None,
                 comparison_id: str | None,
                 reprocess: dict[str, Any] | None = None) -> ScanPublic:
        stored = asdict(config)
        if faults is not None:
            stored["faults"] = faults
        if reprocess is not None:  # the run replays this one's frames (RunQueue)
            stored["reprocess"] = reprocess

        def create() -> RunRow:  # under the queue's lock, as a part DELETE checks its scans
            if config.part not in list_parts(parts_dir=self.settings.part_dirs):
                raise NotFound(f"unknown part {config.part!r} (deleted)")
            return self.store.create(
                part=config.part, mode=config.mode, controller=config.controller,
                exposure_ms=config.exposure_ms, label=config.label, config=stored,
                comparison_id=comparison_id, run_id=self._fresh_id())

        return self.public(self.queue.enqueue(create))

    def _fresh_id(self) -> str:
        """A new run's id, its colour unlike those of the runs created just before."""
        recent, _ = self.store.list_runs(limit=len(RUN_PALETTE) - 1)
        return distinct_run_id([r.id for r in recent], new_run_id)

    def reprocess(self, run_id: str, body: ReprocessCreate) -> ScanPublic:
        """Queue a run that replays an ended run's kept frames with other settings.

        Raises:
            NotFound: no such run.
            TransitionError: the run has not ended, or kept no frames (409).
        """
        row = self._row(run_id)
        if row.status not in FINAL:
            raise TransitionError(f"scan {run_id} is {row.status.value}: only ended scans can "
                                  "be reprocessed")
        if not has_frames(self.store.run_dir(run_id)):
            raise TransitionError(f"scan {run_id} kept no frames: only scans started with "
                                  "keep_frames can be reprocessed")
        if is_rotary(self.store.run_dir(run_id)):  # a turn (an import): done at once
            return self.imported(reprocess_rotary(self.store, row, busy=self.importing,
                                                  asw_method=body.asw_method,
                                                  centres=body.centres))
        source = config_from_json(row.config)
        asw = body.asw_method or source.asw_method
        centres = body.centres or source.centres
        label = f"reprocess {run_id[:8]} · {asw} · {centres}"
        config = replace(source, asw_method=asw, centres=centres, keep_frames=False,
                         label=label[:MAX_LABEL_CHARS])
        return self._enqueue(config, None, None, reprocess={"source_id": run_id, "source_label": row.label})

    def compare(self, body: CompareCreate) -> ComparisonPublic:
        """Find Ta and Tb of the part, then queue Ta-fixed, Tb-fixed and adaptive runs."""
        part = self._part(body.part)
        body = rigjobs.placed_compare(part, body, kind=self.settings.rig,
                                      stage_kind=self.settings.stage_kind)
        calibration = self.resolve_calibration(None, _motion(body.stage))
        check_request(self.run_limits(calibration), band_px=body.band_px)
        try:
            settled = self.queue.run_job(partial(rigjobs.settle, part, body,
                                                 self.rigs_for(calibration), self.model))
        except Unavailable:
            raise
        except RuntimeError as exc:
            raise InvalidRequest("part", str(exc)) from None
        except ValueError as exc:  # the models check band and set point first; a safety net
            raise InvalidRequest("band_px", str(exc)) from None
        ta, tb, sweep = settled.ta_ms, settled.tb_ms, settled.sweep
        runs = rigjobs.comparison_configs(body, settled, calibration)
        comparison_id = new_run_id()
        scans = [self._enqueue(cfg, None, comparison_id) for _, cfg in runs]
        return ComparisonPublic(comparison_id=comparison_id, ta_ms=ta, tb_ms=tb, scans=scans,
                                labels=[label for label, _ in runs],
                                best_fixed_sweep=None if sweep is None
                                else FixedSweepPublic.model_validate(asdict(sweep)))

    def set_point(self, body: SetPointCreate) -> SetPointPublic:
        """Measure the sensor's favourite stripe width on a part (about 4 to 8 s).

        Like Ta and Tb for a comparison, it is a job of the queue: it waits for the
        running scan and runs on the queue's rig (one set point at a time, 503).
        """
        part = self._part(body.part)
        stages = body.stages_mm or default_stages_mm(part.scan_range_mm)
        for i, stage in enumerate(stages):
            if not 0.0 <= stage <= part.size_mm[1]:
                raise InvalidRequest(f"stages_mm.{i}", f"{stage:g} mm is not on the part "
                                     f"({part.name}: 0..{part.size_mm[1]:g} mm)")
        if not self._sweeping.acquire(blocking=False):
            raise Unavailable(SWEEP_BUSY)
        try:
            rigs = self.rigs_for(self.resolve_calibration(None))
            study = self.queue.run_job(partial(rigjobs.set_point, part, body, stages, rigs,
                                               self.model))
        except ValueError as exc:
            raise InvalidRequest("part", f"{part.name}: {exc}") from None
        finally:
            self._sweeping.release()
        return SetPointPublic.model_validate({"part": part.name, **asdict(study)})

    def abort(self, run_id: str) -> ScanPublic:
        """Abort a queued run now, or ask the running one to stop after its frame.

        Raises:
            NotFound: no such run.
            TransitionError: the run has already ended.
        """
        with self.queue.lock:
            return self.public(self.queue.abort(run_id, self._row(run_id)))

    def delete_files(self, run_id: str) -> ScanPublic:
        """Delete an ended run's heavy files (clouds, meshes, frames); keep its metrics
        (409: a reprocess replays it)."""
        with self.queue.lock, writing():
            row = self._row(run_id)
            refuse_replayed(self.store, run_id, "delete its files")
            _, moved = self.storage.delete_files(row)
            public = self.read(run_id)  # under the lock: no delete comes between
            self.feed.changed("files_deleted", public)
        self.publisher.forget(run_id)
        self.storage.remove_files(run_id, moved)  # measured, removed: outside every lock
        return public

    def imported(self, row: RunRow) -> ScanPublic:
        """A run stored finished at once (an import, a turn reprocessed): to the feed."""
        public = self.public(row)
        self.feed.changed("imported", public)
        return public

    def delete(self, run_id: str, *, later: bool = False) -> None:
        """Delete an ended run with its files (409: a reprocess replays it); the folder is
        removed outside every lock, now or (``later``) in a thread (StorageKeeper.remove)."""
        try:
            with self.queue.lock:
                refuse_replayed(self.store, run_id, "delete it")
                moved = self.queue.delete(run_id)
                self.feed.deleted(run_id)
        except KeyError:
            raise NotFound(f"scan {run_id!r} not found") from None
        self.storage.forget(run_id)
        self.publisher.forget(run_id)
        self.storage.remove([moved] if moved is not None else [], later=later)


def _motion(stage: str | None) -> str:
    """A run's calibration motion from where its part sits."""
    return "rotary" if stage == "turntable" else "linear"
