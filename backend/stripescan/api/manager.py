"""The ScanManager: what the routes ask of the workstation's runs.

It validates what a request asks for and puts it together from three parts: the
:class:`~stripescan.api.queue.RunQueue` (one rig, FIFO, states, abort), the
:class:`~stripescan.api.publisher.RunPublisher` (event bus, previews, 3D view,
progress saves) and the store. Ta/Tb and the set point are measured by
:mod:`stripescan.scan` on a rig from the same rig factory as the scans.
"""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Iterator
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from stripescan.api import catalog
from stripescan.api.calibrations import RIG, CalibrationStore
from stripescan.api.errors import Gone, InvalidRequest, NotFound, Unavailable
from stripescan.api.events import EventBus, Subscription
from stripescan.api.messages import EndMessage, StateMessage
from stripescan.api.publisher import LiveRun as LivePhase
from stripescan.api.publisher import RunPublisher, Viewer, compact
from stripescan.api.queue import (
    CRASH_ERROR,
    NOT_STARTED_ERROR,
    SHUTDOWN_ERROR,
    RunQueue,
    config_from_json,
    storage_error,
    writing,
)
from stripescan.api.schemas import (
    MAX_LABEL_CHARS,
    CompareCreate,
    ComparePublic,
    CompareRun,
    ComparisonPublic,
    FixedSweepPublic,
    FramePublic,
    ReprocessCreate,
    RunPhase,
    ScanCreate,
    ScanPublic,
    ScansPublic,
)
from stripescan.api.setpoint_schemas import SetPointCreate, SetPointPublic
from stripescan.api.storage import StorageKeeper
from stripescan.geometry.export import points_csv, stl_bytes
from stripescan.geometry.ply import read_ply_mesh, read_ply_points
from stripescan.hardware import DeviceConfig, RigFactory, rig_factory, with_calibration
from stripescan.hardware.replay import has_frames
from stripescan.parts import Part, PartError, list_parts
from stripescan.runnames import RUN_PALETTE, distinct_run_id
from stripescan.scan import ScanConfig, find_ta_tb, read_frames_csv
from stripescan.scan.baselines import find_best_fixed
from stripescan.scan.compare import best_fixed_sweep_ms, check_labels, comparison_runs
from stripescan.scan.setpoint import default_stages_mm, measure_set_point
from stripescan.settings import Settings
from stripescan.store import FINAL, RunRow, RunState, Store, TransitionError, new_run_id
from stripescan.stripe import BpnnModel

__all__ = ["CRASH_ERROR", "NOT_STARTED_ERROR", "SHUTDOWN_ERROR", "ScanManager", "Viewer",
           "storage_error"]

SWEEP_BUSY = "a set-point measurement is running: try again when it has ended (a few seconds)"
FAULTS_REFUSED = "fault injection is off on this workstation (allow_fault_injection)"


def _phase(status: RunState, live: LivePhase | None) -> RunPhase:
    """A run's phase: its status, with a running one's acquisition or surface step."""
    if status is RunState.RUNNING:
        return live.phase if live is not None else "acquiring"
    return status.value  # type: ignore[return-value]


class ScanManager:
    """Runs scans one at a time, in the order they were asked for, and shows them.

    Args:
        store: the run database.
        bus: where websocket updates go.
        settings: the workstation settings (``realtime``, ``preview_fps``, ``rig``).
        viewer: the 3D view, or None.
        rigs: the rig factory (default: the one ``settings.rig`` names).
        model: the BPNN, loaded once at start-up (None: the shipped weights).
    """

    def __init__(self, *, store: Store, bus: EventBus, settings: Settings,
                 viewer: Viewer | None = None, rigs: RigFactory | None = None,
                 model: BpnnModel | None = None) -> None:
        self.store = store
        self.bus = bus
        self.settings = settings
        self.viewer = viewer
        self.rigs = rigs if rigs is not None else rig_factory(
            settings.rig, DeviceConfig(**settings.device_options()))
        self.model = model
        self.calibrations = CalibrationStore(settings.data_dir)
        self.publisher = RunPublisher(store=store, bus=bus, preview_fps=settings.preview_fps,
                                      viewer=viewer, model=model)
        self.queue = RunQueue(store=store, publisher=self.publisher, rig_factory=self.rigs,
                              realtime=settings.realtime, public=self.public, model=model,
                              parts_dir=settings.part_dirs, rigs_for=self.rigs_for,
                              on_end=self._after_run)
        self.storage = StorageKeeper(store=store, settings=settings, delete_run=self.delete)
        self._sweeping = threading.Lock()
        """Held while a set-point sweep runs: one at a time, the others are 503."""

    # -- life -----------------------------------------------------------------------------

    def start(self) -> None:
        """Start the worker (runs still queued in the store are queued again)."""
        self.queue.start()

    def stop(self, timeout_s: float | None = None) -> None:
        """Abort the running scan (it ends as aborted), drop the queue, join the worker
        (for ``timeout_s``, default the settings' ``worker_stop_s``)."""
        self.queue.stop(self.settings.worker_stop_s if timeout_s is None else timeout_s)
        self.bus.close_all()

    @property
    def active_id(self) -> str | None:
        return self.queue.active_id

    def queued_count(self) -> int:
        return self.store.count(RunState.QUEUED)

    # -- reading --------------------------------------------------------------------------

    def _row(self, run_id: str) -> RunRow:
        row = self.store.get(run_id)
        if row is None:
            raise NotFound(f"scan {run_id!r} not found")
        return self.queue.with_end(row)

    def public(self, row: RunRow) -> ScanPublic:
        """The API's view of a stored run, with the live numbers of the running one."""
        row = self.queue.with_end(row)
        progress, frames, points = row.progress, row.frames, row.points
        live = self.publisher.live(row.id) if row.status is RunState.RUNNING else None
        if live is not None:
            progress, frames, points = live.progress, len(live.trace), live.points
        return ScanPublic(
            id=row.id, part=row.part, mode=row.mode,  # type: ignore[arg-type]
            controller=row.controller, exposure_ms=row.exposure_ms, label=row.label,
            status=row.status, progress=progress, frames=frames, points=points,
            created_at=row.created_at, started_at=row.started_at, ended_at=row.ended_at,
            error=row.error, metrics=row.metrics, files=self.store.files(row.id),
            comparison_id=row.comparison_id, config=row.config,
            disk_bytes=self.storage.run_bytes(row), files_deleted_at=self._deleted_at(row.id),
            phase=_phase(row.status, live), abort_requested_at=self.queue.abort_time(row.id),
            surface_progress=live.surface_progress if live is not None else None,
        )

    def _deleted_at(self, run_id: str) -> Any:
        note = self.storage.deleted(run_id)
        return note.deleted_at if note is not None else None

    def _after_run(self, run_id: str) -> None:
        self.storage.after_run(run_id)

    def read(self, run_id: str) -> ScanPublic:
        return self.public(self._row(run_id))

    def list_scans(self, *, part: str | None = None, status: RunState | None = None,
                   mode: str | None = None, comparison_id: str | None = None,
                   limit: int = 100, offset: int = 0) -> ScansPublic:
        rows, count = self.store.list_runs(part=part, status=status, mode=mode,
                                           comparison_id=comparison_id, limit=limit,
                                           offset=offset)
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
        runs = []
        for run_id in ids:
            public = self.read(run_id)
            trace = [compact(r) for r in self._records(run_id)]
            runs.append(CompareRun(**public.model_dump(), trace=trace))
        return ComparePublic(runs=runs)

    def file(self, run_id: str, name: str) -> tuple[RunRow, Path]:
        """The run and the path of one of its files (404 when missing)."""
        row = self._row(run_id)
        path = self.store.file_path(run_id, name)
        if path is None:
            note = self.storage.deleted(run_id)
            if note is not None and name in note.removed:
                when = note.deleted_at.strftime("%Y-%m-%d %H:%M")
                raise Gone(f"scan {run_id}'s {name} was deleted on {when} UTC to free disk "
                           "space; its metrics are kept")
            raise NotFound(f"scan {run_id} has no file {name!r} (yet)")
        return row, path

    def export(self, run_id: str, source: str, name: str) -> bytes | Iterator[str]:
        """``mesh.stl`` (bytes) or ``cloud.csv`` (text chunks) made from the run's
        ``source`` PLY (404 when the run has none yet)."""
        _, path = self.file(run_id, source)
        try:
            if name == "mesh.stl":
                vertices, faces = read_ply_mesh(path)
                return stl_bytes(vertices, faces)
            points, props = read_ply_points(path)
        except FileNotFoundError:
            raise NotFound(f"scan {run_id} has no file {source!r} (it was deleted)") from None
        return points_csv(points, props)

    def subscribe(self, run_id: str, loop: asyncio.AbstractEventLoop,
                  ) -> tuple[Subscription, StateMessage, EndMessage | None]:
        """A websocket's subscription and first message, taken together so no frame is
        missed or repeated; and the end message when the run has already ended."""
        with self.queue.lock:
            row = self._row(run_id)
            sub, trace = self.publisher.subscribe(
                run_id, loop, lambda: self._stored_records(run_id))
            public = self.public(row)
        end = EndMessage(scan=public) if row.status in FINAL else None
        return sub, StateMessage(scan=public, trace=trace), end

    def unsubscribe(self, sub: Subscription) -> None:
        self.bus.unsubscribe(sub)

    # -- the 3D view ----------------------------------------------------------------------

    def show_in_viewer(self, ids: list[str], layout: Literal["overlay", "side_by_side"],
                       ) -> tuple[list[str], list[str]]:
        """Show runs in the 3D view, re-adding from their files the ones it dropped.

        Returns:
            (shown, missing): missing runs are unknown or have no cloud.ply yet.
        """
        if self.viewer is None:
            raise Unavailable("the 3D view is off in this workstation's settings")
        for run_id in ids:
            row = self._row(run_id)
            if not self.viewer.has_run(run_id):
                self._reload_into_viewer(row)
        missing = [i for i in ids if not self.viewer.has_run(i)]
        shown = [i for i in ids if i not in missing]
        if shown:
            missing += self.viewer.show_runs(shown, layout)
        return [i for i in shown if i not in missing], missing

    def _reload_into_viewer(self, row: RunRow) -> None:
        """Put a stored run back into the 3D view from its cloud.ply and mesh.ply."""
        cloud = self.store.file_path(row.id, "cloud.ply")
        if cloud is None:
            return
        try:
            points, props = read_ply_points(cloud)
        except (OSError, ValueError, KeyError):
            return
        asw = np.asarray(props.get("asw_px", np.zeros(len(points))), dtype=np.float64)
        mesh_path = self.store.file_path(row.id, "mesh.ply")
        mesh = None
        if mesh_path is not None:
            try:
                mesh = read_ply_mesh(mesh_path)
            except (OSError, ValueError, KeyError):
                mesh = None
        self.publisher.show_stored(row, points, asw, mesh)

    # -- calibrations ---------------------------------------------------------------------

    def resolve_calibration(self, name: str | None) -> str:
        """The calibration a new run uses: an id, or ``"rig"`` for the rig's own.

        Args:
            name: None (the active one, else the rig's own), ``"rig"``, or an id.

        Raises:
            InvalidRequest: an unknown id, or a camera-only calibration (422).
        """
        if name is None:
            return self.calibrations.active_id or RIG
        if name == RIG:
            return RIG
        try:
            calibration = self.calibrations.calibration(name)
        except NotFound:
            known = [*self.calibrations.ids()[:5], RIG]
            raise InvalidRequest("calibration", f"unknown calibration {name!r} (known: "
                                 f"{', '.join(known)})") from None
        if calibration is None:
            raise InvalidRequest("calibration", f"calibration {name} has no laser plane (a "
                                 "camera-only manifest): scans cannot use it")
        return name

    def rigs_for(self, calibration: str | None) -> RigFactory:
        """The rig factory of a run that uses ``calibration`` (None or "rig": the rig's
        own; an id: rigs that triangulate with it, ``with_calibration``).

        Raises:
            NotFound: the calibration was deleted.
        """
        if calibration is None or calibration == RIG:
            return self.rigs
        measured = self.calibrations.calibration(calibration)
        if measured is None:
            raise NotFound(f"calibration {calibration} has no laser plane")
        return with_calibration(self.rigs, measured,
                                name=self.calibrations.ref(calibration))

    def delete_calibration(self, cal_id: str) -> None:
        """Delete a calibration (409: the active one, or one a queued or running run uses)."""
        from stripescan.store import ACTIVE

        with self.queue.lock:
            in_use = []
            for run_id in self.store.ids_in(ACTIVE):
                row = self.store.get(run_id)
                if row is not None and row.config.get("calibration") == cal_id:
                    in_use.append(run_id)
            self.calibrations.delete(cal_id, in_use=in_use)

    # -- acting ---------------------------------------------------------------------------

    def _part(self, name: str) -> Part:
        known = list_parts(parts_dir=self.settings.part_dirs)
        if name not in known:
            raise NotFound(f"unknown part {name!r} (known: {', '.join(known)})")
        try:
            return catalog.load(name, parts_dir=self.settings.part_dirs)
        except PartError as exc:
            raise InvalidRequest("part", str(exc)) from None

    @staticmethod
    def _check_range(part: Part, start_mm: float | None, stop_mm: float | None) -> None:
        start = part.scan_range_mm[0] if start_mm is None else start_mm
        stop = part.scan_range_mm[1] if stop_mm is None else stop_mm
        length = part.size_mm[1]
        for name, value in (("start_mm", start), ("stop_mm", stop)):
            if not 0.0 <= value <= length:
                raise InvalidRequest(
                    name, f"must lie on the part ({part.name}: 0..{length:g} mm), got {value:g}")
        if stop <= start:
            raise InvalidRequest("stop_mm", f"must be greater than start_mm ({start:g}), got {stop:g}")

    def create(self, body: ScanCreate, *, comparison_id: str | None = None) -> ScanPublic:
        """Queue a run; the worker starts it when the rig is free (FIFO)."""
        if body.faults is not None and not self.settings.allow_fault_injection:
            raise InvalidRequest("faults", FAULTS_REFUSED)
        part = self._part(body.part)
        self._check_range(part, body.start_mm, body.stop_mm)
        config = ScanConfig(**{**body.model_dump(exclude={"faults"}),
                               "band_px": tuple(body.band_px),
                               "calibration": self.resolve_calibration(body.calibration)})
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
        row = self.queue.enqueue(lambda: self.store.create(
            part=config.part, mode=config.mode, controller=config.controller,
            exposure_ms=config.exposure_ms, label=config.label, config=stored,
            comparison_id=comparison_id, run_id=self._fresh_id()))
        return self.public(row)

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
        self._check_range(part, body.start_mm, body.stop_mm)
        calibration = self.resolve_calibration(None)
        try:
            ta, tb = find_ta_tb(part, controller=body.controller, seed=body.seed,
                                target_px=body.target_px, band_px=body.band_px,
                                rig_factory=self.rigs_for(calibration), model=self.model)
        except RuntimeError as exc:
            raise InvalidRequest("part", str(exc)) from None
        except ValueError as exc:  # the models check band and set point first; a safety net
            raise InvalidRequest("band_px", str(exc)) from None
        base = ScanConfig(part=body.part, step_mm=body.step_mm, start_mm=body.start_mm,
                          stop_mm=body.stop_mm, asw_method=body.asw_method, seed=body.seed,
                          band_px=tuple(body.band_px), target_px=body.target_px,  # type: ignore[arg-type]
                          calibration=calibration)
        sweep = None
        if body.runs is not None and "best_fixed" in body.runs:
            sweep = find_best_fixed(part, seed=body.seed, exposures_ms=best_fixed_sweep_ms(ta, tb),
                                    rig_factory=self.rigs_for(calibration), model=self.model)
        runs = comparison_runs(base, ta, tb, (body.controller,),
                               labels=None if body.runs is None else check_labels(body.runs),
                               best_fixed_ms=None if sweep is None else sweep.best_points_ms)
        comparison_id = new_run_id()
        scans = [self._enqueue(cfg, None, comparison_id) for _, cfg in runs]
        return ComparisonPublic(comparison_id=comparison_id, ta_ms=ta, tb_ms=tb, scans=scans,
                                labels=[label for label, _ in runs],
                                best_fixed_sweep=None if sweep is None
                                else FixedSweepPublic.model_validate(asdict(sweep)))

    def set_point(self, body: SetPointCreate) -> SetPointPublic:
        """Measure the sensor's favourite stripe width on a part (about 4 to 8 s).

        Like Ta and Tb for a comparison, it is measured on a rig of its own, beside
        any scan in progress: on the simulated sensor the two do not interfere.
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
            study = measure_set_point(rigs(part, body.seed, None), stages,
                                      method=body.method, frames=body.frames, model=self.model)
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
        """Delete an ended run's heavy files (clouds, meshes, frames); keep its metrics."""
        with self.queue.lock, writing():
            row = self._row(run_id)
            self.storage.delete_files(row)
        self.publisher.forget(run_id)
        return self.read(run_id)

    def delete(self, run_id: str) -> None:
        """Delete a run that has ended, with its files."""
        try:
            self.queue.delete(run_id)
        except KeyError:
            raise NotFound(f"scan {run_id!r} not found") from None
        self.storage.forget(run_id)
        self.publisher.forget(run_id)
