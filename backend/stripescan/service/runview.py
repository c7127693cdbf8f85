"""A run as the API shows it, and the rig factory of a run's calibration: what both the
run queue (for its state and end messages, and to open a run's rig) and the scan
manager (for its answers) need, built before either so the queue never calls back
into the manager."""

from __future__ import annotations

from datetime import datetime

from stripescan.devices import RigFactory, with_calibration
from stripescan.schemas.runs import RunPhase
from stripescan.schemas.scans import ScanPublic
from stripescan.service.calibrations import RIG, CalibrationStore
from stripescan.service.errors import NotFound
from stripescan.service.publisher import LiveRun, RunPublisher
from stripescan.service.storage import StorageKeeper
from stripescan.store import RunRow, RunState, Store


def phase(status: RunState, live: LiveRun | None) -> RunPhase:
    """A run's phase: its status, with a running one's acquisition or surface step."""
    if status is RunState.RUNNING:
        return live.phase if live is not None else "acquiring"
    return status.value  # type: ignore[return-value]


class RunViews:
    """Stored runs as the API shows them, with the live numbers of the running one, its
    disk use and whether its files were deleted."""

    def __init__(self, *, store: Store, publisher: RunPublisher,
                 storage: StorageKeeper) -> None:
        self.store = store
        self.publisher = publisher
        self.storage = storage

    def public(self, row: RunRow, *, abort_time: datetime | None) -> ScanPublic:
        """``row`` (with its end when the database could not record it yet) as the API
        shows it; ``abort_time``: when the server took an abort of it."""
        progress, frames, points = row.progress, row.frames, row.points
        live = self.publisher.live(row.id) if row.status is RunState.RUNNING else None
        if live is not None:
            progress, frames, points = live.progress, len(live.trace), live.points
        note = self.storage.deleted(row.id)
        return ScanPublic(
            id=row.id, part=row.part, mode=row.mode,  # type: ignore[arg-type]
            controller=row.controller, exposure_ms=row.exposure_ms, label=row.label,
            status=row.status, progress=progress, frames=frames, points=points,
            created_at=row.created_at, started_at=row.started_at, ended_at=row.ended_at,
            error=row.error, metrics=row.metrics, files=self.store.files_of(row),
            comparison_id=row.comparison_id, config=row.config,
            disk_bytes=self.storage.run_bytes(row),
            files_deleted_at=note.deleted_at if note is not None else None,
            phase=phase(row.status, live), abort_requested_at=abort_time,
            surface_progress=live.surface_progress if live is not None else None,
            station=row.station,
        )


class RigChooser:
    """The rig factory of a run by the calibration it names: the workstation's rigs, or
    rigs that triangulate with a measured calibration (``with_calibration``)."""

    def __init__(self, rigs: RigFactory, calibrations: CalibrationStore) -> None:
        self.rigs = rigs
        self.calibrations = calibrations

    def __call__(self, calibration: str | None) -> RigFactory:
        """The factory of a run that uses ``calibration`` (None or "rig": the rig's own).

        Raises:
            NotFound: the calibration was deleted or has no laser plane.
        """
        if calibration is None or calibration == RIG:
            return self.rigs
        measured = self.calibrations.calibration(calibration)
        if measured is None:
            raise NotFound(f"calibration {calibration} has no laser plane")
        return with_calibration(self.rigs, measured, name=self.calibrations.ref(calibration))
