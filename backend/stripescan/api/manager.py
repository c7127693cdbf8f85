"""The ScanManager: one rig, a FIFO queue of runs, one worker thread.

Routes ask the manager; the manager asks the store (every status change goes
through :meth:`stripescan.store.Store.transition`, the one transition check),
runs :func:`stripescan.scan.run_scan` in its worker thread, and publishes what
happens on the :class:`EventBus` (websockets) and to the 3D viewer. A slow or
vanished browser never slows the scan: publishing does not wait.

Storage that cannot be written (a full disk, a broken database) is reported, not
crashed on: a request that must write answers 503, a scan that cannot write its
files or progress ends failed with the reason, and the worker goes on.
"""

from __future__ import annotations

import asyncio
import logging
import queue
import sqlite3
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any, Literal, Protocol

import cv2
import numpy as np
import numpy.typing as npt
from plyfile import PlyData

from stripescan.api import catalog
from stripescan.api.errors import InvalidRequest, NotFound, Unavailable
from stripescan.api.events import EventBus, Subscription
from stripescan.api.messages import EndMessage, FrameMessage, PreviewMessage, StateMessage
from stripescan.api.preview import encode_preview
from stripescan.api.schemas import (
    CompactFrame,
    CompareCreate,
    ComparePublic,
    CompareRun,
    ComparisonPublic,
    FramePublic,
    ScanCreate,
    ScanPublic,
    ScansPublic,
    SetPointCreate,
    SetPointPublic,
)
from stripescan.hardware import Faults, Rig, SimulatedRig
from stripescan.parts import Part, PartError, list_parts
from stripescan.scan import (
    FrameEvent,
    ScanConfig,
    ScanResult,
    find_ta_tb,
    read_frames_csv,
    run_scan,
)
from stripescan.scan.setpoint import default_stages_mm, find_set_point
from stripescan.settings import Settings
from stripescan.store import (
    FINAL,
    RunRow,
    RunState,
    Store,
    TransitionError,
    new_run_id,
    to_jsonable,
    utc_now,
)

log = logging.getLogger(__name__)

PROGRESS_SAVE_S = 0.5
"""How often a running scan's progress is written to the database, s."""
STOP_TIMEOUT_S = 30.0
SHUTDOWN_ERROR = "aborted: the server shut down during the run"
SWEEP_BUSY = "a set-point measurement is running: try again when it has ended (a few seconds)"
NOT_STARTED_ERROR = "the server stopped before the run started"
CRASH_ERROR = "the server stopped before the run ended"
FAULTS_REFUSED = "fault injection is off on this workstation (allow_fault_injection)"


def storage_error(exc: OSError | sqlite3.Error) -> str:
    """Why the run store could not be written, in one line."""
    if isinstance(exc, OSError):
        where = f" ({exc.filename})" if exc.filename else ""
        return f"could not write the run's data: {exc.strerror or exc}{where}"
    return f"could not write the run database: {exc}"


@contextmanager
def _writing() -> Iterator[None]:
    """Turn a storage failure of a request into 503 (Unavailable) with the reason."""
    try:
        yield
    except (OSError, sqlite3.Error) as exc:
        raise Unavailable(storage_error(exc)) from None


class Viewer(Protocol):
    """The 3D view the manager feeds (:class:`stripescan.viewer.SceneViewer`)."""

    def begin_run(self, run_id: str, label: str, part_name: str) -> None: ...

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


@dataclass
class _ActiveRun:
    """What the manager knows of the run the worker is scanning."""

    id: str
    abort: threading.Event = field(default_factory=threading.Event)
    shutdown: bool = False
    trace: list[dict[str, Any]] = field(default_factory=list)
    progress: float = 0.0
    points: int = 0
    last_preview: float = float("-inf")
    last_saved: float = field(default_factory=time.monotonic)


def _compact(record: dict[str, Any]) -> CompactFrame:
    return CompactFrame(**{k: record[k] for k in CompactFrame.model_fields})


def _rig(config: ScanConfig, faults: dict[str, Any] | None) -> Rig | None:
    """The simulated rig of a run that asked for faults (None: the scan's own default)."""
    if not faults:
        return None
    return SimulatedRig(catalog.load(config.part), seed=config.seed, faults=Faults(**faults))


def _config_from_json(data: dict[str, Any]) -> ScanConfig:
    fields = {k: v for k, v in data.items() if k in ScanConfig.__dataclass_fields__}
    if "band_px" in fields:
        fields["band_px"] = tuple(fields["band_px"])
    return ScanConfig(**fields)


def _record_dict(event: FrameEvent) -> dict[str, Any]:
    return to_jsonable(event.record.to_dict())  # type: ignore[no-any-return]


class ScanManager:
    """Runs scans one at a time, in the order they were asked for.

    Args:
        store: the run database.
        bus: where websocket updates go.
        settings: the workstation settings (``realtime``, ``preview_fps``).
        viewer: the 3D view, or None.
    """

    def __init__(
        self, *, store: Store, bus: EventBus, settings: Settings, viewer: Viewer | None = None
    ) -> None:
        self.store = store
        self.bus = bus
        self.settings = settings
        self.viewer = viewer
        self._lock = threading.RLock()
        self._queue: queue.Queue[str | None] = queue.Queue()
        self._active: _ActiveRun | None = None
        self._stopping = False
        self._thread: threading.Thread | None = None
        self._unrecorded: dict[str, tuple[RunState, dict[str, Any]]] = {}
        """Ends of runs the database could not record yet: shown, and written later."""
        self._sweeping = threading.Lock()
        """Held while a set-point sweep runs: one at a time, the others are 503."""

    # -- life ------------------------------------------------------------------------------

    def start(self) -> None:
        """Start the worker; queued runs in the store (none after recovery) are queued again."""
        for run_id in self.store.ids_in(frozenset({RunState.QUEUED})):
            self._queue.put(run_id)
        self._thread = threading.Thread(target=self._work, name="stripescan-scan", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = STOP_TIMEOUT_S) -> None:
        """Abort the running scan (it ends as aborted), drop the queue, join the worker."""
        with self._lock:
            self._stopping = True
            if self._active is not None:
                self._active.shutdown = True
                self._active.abort.set()
            for run_id in self.store.ids_in(frozenset({RunState.QUEUED})):
                try:
                    row = self.store.transition(
                        run_id, RunState.INTERRUPTED, ended_at=utc_now(), error=NOT_STARTED_ERROR
                    )
                except (KeyError, TransitionError):
                    continue
                self.bus.publish_end(run_id, self._end_message(row))
        self._queue.put(None)
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                log.error("the scan worker did not stop within %.0f s", timeout_s)
        self._record_ends()
        self.bus.close_all()

    @property
    def active_id(self) -> str | None:
        with self._lock:
            return self._active.id if self._active is not None else None

    def queued_count(self) -> int:
        return self.store.count(RunState.QUEUED)

    # -- reading ---------------------------------------------------------------------------

    def _row(self, run_id: str) -> RunRow:
        row = self.store.get(run_id)
        if row is None:
            raise NotFound(f"scan {run_id!r} not found")
        return self._with_end(row)

    def _with_end(self, row: RunRow) -> RunRow:
        """The stored run, with its end if the database could not record it yet."""
        with self._lock:
            end = self._unrecorded.get(row.id)
        return row if end is None else replace(row, status=end[0], **end[1])

    def _record_ends(self) -> None:
        """Write the ends the database refused (a disk that has room again)."""
        with self._lock:
            for run_id, (status, ended) in list(self._unrecorded.items()):
                try:
                    self.store.transition(run_id, status, **ended)
                except (OSError, sqlite3.Error):
                    return
                except (KeyError, TransitionError):
                    pass
                del self._unrecorded[run_id]

    def public(self, row: RunRow) -> ScanPublic:
        """The API's view of a stored run, with the live numbers of the running one."""
        row = self._with_end(row)
        progress, frames, points = row.progress, row.frames, row.points
        with self._lock:
            active = self._active
            if active is not None and active.id == row.id and row.status is RunState.RUNNING:
                progress, frames, points = active.progress, len(active.trace), active.points
        return ScanPublic(
            id=row.id,
            part=row.part,
            mode=row.mode,  # type: ignore[arg-type]
            controller=row.controller,
            exposure_ms=row.exposure_ms,
            label=row.label,
            status=row.status,
            progress=progress,
            frames=frames,
            points=points,
            created_at=row.created_at,
            started_at=row.started_at,
            ended_at=row.ended_at,
            error=row.error,
            metrics=row.metrics,
            files=self.store.files(row.id),
            comparison_id=row.comparison_id,
            config=row.config,
        )

    def read(self, run_id: str) -> ScanPublic:
        return self.public(self._row(run_id))

    def list_scans(
        self,
        *,
        part: str | None = None,
        status: RunState | None = None,
        mode: str | None = None,
        comparison_id: str | None = None,
        limit: int = 100,
        offset: int = 0,
    ) -> ScansPublic:
        rows, count = self.store.list_runs(
            part=part, status=status, mode=mode, comparison_id=comparison_id, limit=limit,
            offset=offset,
        )
        return ScansPublic(data=[self.public(r) for r in rows], count=count)

    def _records(self, run_id: str) -> list[dict[str, Any]]:
        """Frame records so far: live for the running scan, else from frames.csv."""
        with self._lock:
            if self._active is not None and self._active.id == run_id:
                return list(self._active.trace)
        path = self.store.file_path(run_id, "frames.csv")
        return read_frames_csv(path.read_bytes()) if path is not None else []

    def trace(self, run_id: str) -> list[FramePublic]:
        self._row(run_id)
        return [FramePublic(**r) for r in self._records(run_id)]

    def compare_runs(self, ids: list[str]) -> ComparePublic:
        runs = []
        for run_id in ids:
            public = self.read(run_id)
            trace = [_compact(r) for r in self._records(run_id)]
            runs.append(CompareRun(**public.model_dump(), trace=trace))
        return ComparePublic(runs=runs)

    def show_in_viewer(
        self, ids: list[str], layout: Literal["overlay", "side_by_side"]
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
        assert self.viewer is not None
        cloud = self.store.file_path(row.id, "cloud.ply")
        if cloud is None:
            return
        try:
            v = PlyData.read(str(cloud))["vertex"].data
        except (OSError, ValueError, KeyError):
            return
        pts = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
        names = v.dtype.names or ()
        asw = (np.asarray(v["asw_px"], dtype=np.float64) if "asw_px" in names
               else np.zeros(len(pts)))
        self.viewer.begin_run(row.id, row.label or row.id[:8], row.part)
        self.viewer.add_points(row.id, pts, asw)
        mesh = self.store.file_path(row.id, "mesh.ply")
        if mesh is not None:
            try:
                verts, faces = _read_mesh(mesh)
            except (OSError, ValueError, KeyError):
                faces = np.zeros((0, 3), np.int64)
            if len(faces):
                self.viewer.set_surface(row.id, verts, faces)
        self.viewer.end_run(row.id)

    def file(self, run_id: str, name: str) -> tuple[RunRow, Path]:
        """The run and the path of one of its files (404 when missing)."""
        row = self._row(run_id)
        path = self.store.file_path(run_id, name)
        if path is None:
            raise NotFound(f"scan {run_id} has no file {name!r} (yet)")
        return row, path

    # -- acting ----------------------------------------------------------------------------

    def _part(self, name: str) -> Part:
        if name not in list_parts():
            raise NotFound(f"unknown part {name!r} (known: {', '.join(list_parts())})")
        try:
            return catalog.load(name)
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
                    name, f"must lie on the part ({part.name}: 0..{length:g} mm), got {value:g}"
                )
        if stop <= start:
            raise InvalidRequest("stop_mm", f"must be greater than start_mm ({start:g}), got {stop:g}")

    def create(self, body: ScanCreate, *, comparison_id: str | None = None) -> ScanPublic:
        """Queue a run; the worker starts it when the rig is free (FIFO)."""
        if body.faults is not None and not self.settings.allow_fault_injection:
            raise InvalidRequest("faults", FAULTS_REFUSED)
        part = self._part(body.part)
        self._check_range(part, body.start_mm, body.stop_mm)
        fields = body.model_dump(exclude={"faults"})
        config = ScanConfig(**{**fields, "band_px": tuple(body.band_px)})
        stored = asdict(config)
        if body.faults is not None:
            stored["faults"] = body.faults.model_dump()
        with self._lock:
            if self._stopping:
                raise Unavailable("the workstation is shutting down")
            with _writing():
                row = self.store.create(
                    part=config.part,
                    mode=config.mode,
                    controller=config.controller,
                    exposure_ms=config.exposure_ms,
                    label=config.label,
                    config=stored,
                    comparison_id=comparison_id,
                )
            self._queue.put(row.id)
        return self.public(row)

    def compare(self, body: CompareCreate) -> ComparisonPublic:
        """Find Ta and Tb of the part, then queue Ta-fixed, Tb-fixed and adaptive runs."""
        part = self._part(body.part)
        self._check_range(part, body.start_mm, body.stop_mm)
        try:
            ta, tb = find_ta_tb(body.part, controller=body.controller, seed=body.seed,
                                target_px=body.target_px, band_px=body.band_px)
        except RuntimeError as exc:
            raise InvalidRequest("part", str(exc)) from None
        except ValueError as exc:  # the models check band and set point first; a safety net
            raise InvalidRequest("band_px", str(exc)) from None
        comparison_id = new_run_id()
        common: dict[str, Any] = {
            "part": body.part,
            "step_mm": body.step_mm,
            "start_mm": body.start_mm,
            "stop_mm": body.stop_mm,
            "asw_method": body.asw_method,
            "seed": body.seed,
            "band_px": tuple(body.band_px),
            "target_px": body.target_px,
        }
        bodies = [
            {**common, "mode": "fixed", "exposure_ms": ta, "label": f"Ta fixed {ta:.3g} ms"},
            {**common, "mode": "fixed", "exposure_ms": tb, "label": f"Tb fixed {tb:.3g} ms"},
            {
                **common,
                "mode": "adaptive",
                "controller": body.controller,
                "exposure_ms": float(np.sqrt(ta * tb)),
                "label": f"adaptive ({body.controller})",
            },
        ]
        scans = [
            self.create(ScanCreate.model_validate(b), comparison_id=comparison_id)
            for b in bodies
        ]
        return ComparisonPublic(comparison_id=comparison_id, ta_ms=ta, tb_ms=tb, scans=scans)

    def set_point(self, body: SetPointCreate) -> SetPointPublic:
        """Measure the sensor's favourite stripe width on a part (about 4 s).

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
            study = find_set_point(SimulatedRig(part, seed=body.seed), stages,
                                   frames=body.frames)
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
        with self._lock:
            row = self._row(run_id)
            if row.status is RunState.QUEUED:
                with _writing():
                    row = self.store.transition(run_id, RunState.ABORTED, ended_at=utc_now())
                self.bus.publish_end(run_id, self._end_message(row))
            elif row.status is RunState.RUNNING and self.active_id == run_id:
                assert self._active is not None
                self._active.abort.set()
            else:
                raise TransitionError(
                    f"scan {run_id} is {row.status.value}: only queued or running scans "
                    "can be aborted"
                )
            return self.public(row)

    def delete(self, run_id: str) -> None:
        """Delete a run that has ended, with its files."""
        with self._lock:
            self._record_ends()
            try:
                with _writing():
                    self.store.delete(run_id)
            except KeyError:
                raise NotFound(f"scan {run_id!r} not found") from None
        self._viewer("remove_run", run_id)

    def subscribe(
        self, run_id: str, loop: asyncio.AbstractEventLoop
    ) -> tuple[Subscription, StateMessage, EndMessage | None]:
        """A websocket's subscription and first message, taken together so no frame is
        missed or repeated; and the end message when the run has already ended."""
        with self._lock:
            row = self._row(run_id)
            trace = [_compact(r) for r in self._records(run_id)]
            sub = self.bus.subscribe(run_id, loop)
            public = self.public(row)
        end = EndMessage(scan=public) if row.status in FINAL else None
        return sub, StateMessage(scan=public, trace=trace), end

    def unsubscribe(self, sub: Subscription) -> None:
        self.bus.unsubscribe(sub)

    # -- the worker ------------------------------------------------------------------------

    def _end_message(self, row: RunRow) -> EndMessage:
        return EndMessage(scan=self.public(row))

    def _work(self) -> None:
        while True:
            run_id = self._queue.get()
            if run_id is None:
                return
            try:
                self._run_one(run_id)
            except Exception:  # keep the worker alive whatever one run does
                log.exception("scan %s: unexpected failure of the worker", run_id)

    def _run_one(self, run_id: str) -> None:
        with self._lock:
            if self._stopping:
                return
            self._record_ends()
            try:
                row = self.store.transition(run_id, RunState.RUNNING, started_at=utc_now())
            except (KeyError, TransitionError):
                return  # aborted or deleted while it waited
            active = _ActiveRun(id=run_id)
            self._active = active
            self.bus.publish_state(run_id, StateMessage(scan=self.public(row), trace=[]))
        label = row.label or f"{row.mode} {row.exposure_ms:g} ms"
        self._viewer("begin_run", run_id, label, row.part)
        result: ScanResult | None = None
        try:
            config = _config_from_json(row.config)
            result = run_scan(
                config,
                rig=_rig(config, row.config.get("faults")),
                on_frame=partial(self._on_frame, active),
                should_abort=active.abort.is_set,
                out_dir=self.store.run_dir(run_id),
                realtime=self.settings.realtime,
                abort_reason=lambda: SHUTDOWN_ERROR if active.shutdown else None,
            )
            status = RunState(result.status)
            error = result.error
            metrics = to_jsonable(result.metrics)
            frames, points = len(result.records), int(result.points.shape[0])
        except (OSError, sqlite3.Error) as exc:
            log.error("scan %s failed: %s", run_id, storage_error(exc))
            status, error, metrics = RunState.FAILED, storage_error(exc), {}
            frames, points = len(active.trace), active.points
        except Exception as exc:
            log.exception("scan %s failed", run_id)
            status, error, metrics = RunState.FAILED, f"{type(exc).__name__}: {exc}", {}
            frames, points = len(active.trace), active.points
        if status is RunState.ABORTED and active.shutdown:
            error = error or SHUTDOWN_ERROR
        progress = 1.0 if status is RunState.FINISHED else active.progress
        ended: dict[str, Any] = {
            "ended_at": utc_now(), "progress": progress, "frames": frames, "points": points,
            "metrics": metrics, "error": error,
        }
        with self._lock:
            try:
                row = self.store.transition(run_id, status, **ended)
            except (OSError, sqlite3.Error) as exc:
                # Shown as ended now; written before the next run or at shutdown. If the
                # database never takes it, the next start marks the run interrupted.
                log.error("scan %s ended %s, but it could not be recorded: %s", run_id,
                          status.value, storage_error(exc))
                self._unrecorded[run_id] = (status, ended)
            finally:
                self._active = None
            self.bus.publish_end(run_id, self._end_message(row))
        self._show_surface(run_id, result)
        self._viewer("end_run", run_id)

    def _on_frame(self, active: _ActiveRun, event: FrameEvent) -> None:
        record = _record_dict(event)
        message = FrameMessage(**record, total_points=event.total_points, progress=event.progress)
        with self._lock:
            active.trace.append(record)
            active.progress = float(event.progress)
            active.points = int(event.total_points)
            self.bus.publish_frame(active.id, message)
        if self.viewer is not None and event.new_points.shape[0]:
            asw = np.nan if event.record.asw_px is None else event.record.asw_px
            self._viewer(
                "add_points", active.id, event.new_points,
                np.full(event.new_points.shape[0], asw, dtype=np.float64),
            )
        now = time.monotonic()
        if (
            now - active.last_preview >= 1.0 / self.settings.preview_fps
            and self.bus.has_subscribers(active.id)
        ):
            active.last_preview = now
            try:
                width, height, centers, jpeg = encode_preview(
                    event.image, event.center_cols, event.center_rows
                )
            except (RuntimeError, ValueError, cv2.error):
                log.exception("scan %s: no preview of frame %d", active.id, event.record.index)
            else:
                meta = PreviewMessage(
                    index=event.record.index, width=width, height=height, centers=centers
                )
                self.bus.publish_preview(active.id, meta, jpeg)
        if now - active.last_saved >= PROGRESS_SAVE_S:
            active.last_saved = now
            self.store.update(
                active.id, progress=active.progress, frames=len(active.trace),
                points=active.points,
            )

    def _viewer(self, method: str, *args: Any) -> None:
        """Call the viewer; its faults are logged, never passed on to the scan."""
        if self.viewer is None:
            return
        try:
            getattr(self.viewer, method)(*args)
        except Exception:
            log.exception("3D viewer: %s failed", method)

    def _show_surface(self, run_id: str, result: ScanResult | None) -> None:
        if self.viewer is None:
            return
        try:
            mesh = self.store.file_path(run_id, "mesh.ply")
            if mesh is not None:
                vertices, faces = _read_mesh(mesh)
            elif result is not None and result.surface is not None:
                vertices, faces = result.surface.vertices, result.surface.faces
            else:
                return
        except Exception:
            log.exception("scan %s: no surface for the 3D viewer", run_id)
            return
        if faces.shape[0]:
            self._viewer("set_surface", run_id, vertices, faces)


def _read_mesh(path: Path) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Vertices (V, 3) and triangle faces (F, 3) of a run's mesh.ply."""
    ply = PlyData.read(str(path))
    v = ply["vertex"]
    vertices = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
    indices = ply["face"]["vertex_indices"]
    faces = (np.vstack(indices).astype(np.int64) if len(indices)
             else np.zeros((0, 3), dtype=np.int64))
    return vertices, faces
