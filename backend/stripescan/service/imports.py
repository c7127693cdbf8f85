"""Other scanners' recordings brought into the workstation (``POST /api/imports``), and
the reprocessing of such a turn (``POST /api/scans/{id}/reprocess`` on a rotary run).

An import is done whole before it is answered: the zip is checked
(:mod:`stripescan.service.importzip`), its frames and configuration extracted into a
hidden working folder under the data directory, imported and processed there
(:func:`stripescan.scan.turntable.import_turn`, what ``stripescan import`` runs), and
only then is the run folder moved into ``runs/<id>`` and its row stored, finished. Bad
input therefore leaves no row and no folder: the format finds a corrupt JPEG or a frame
of another size only as it reads the frames, which a run row made first (202, then a
failed run) could not have undone. One import (or turn reprocessing) runs at a time;
another meanwhile is 503 with Retry-After.
"""

from __future__ import annotations

import logging
import shutil
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from stripescan.recording.imports import FORMATS, ImportFormatError
from stripescan.recording.outputs import write_json_atomic
from stripescan.recording.replay import ReplayError
from stripescan.runnames import distinct_run_id
from stripescan.scan.turntable import TurnResult, import_turn, reprocess_turn
from stripescan.schemas.common import MAX_LABEL_CHARS
from stripescan.service.errors import InvalidRequest, Unavailable
from stripescan.service.frames import save_last_frame
from stripescan.service.importzip import ImportZipError, extract, open_checked
from stripescan.store import RunRow, RunState, Store, new_run_id, to_jsonable, utc_now
from stripescan.stripe import CenterMethod

log = logging.getLogger(__name__)

WORK_DIR = ".imports"
"""The data directory's hidden working folder of imports (emptied after each)."""
BUSY = "an import is running: try again when it has ended"
BUSY_RETRY_S = 5


@dataclass(frozen=True)
class ImportUpload:
    """An uploaded recording.

    Attributes:
        file: the zip (seekable: the upload's spooled file).
        file_name: its name as uploaded.
        format: one of :data:`stripescan.recording.imports.FORMATS`.
    """

    file: BinaryIO
    file_name: str
    format: str = "fabscan"


def import_upload(upload: ImportUpload, *, store: Store, busy: threading.Lock) -> RunRow:
    """Check, import and store an uploaded recording; its finished run.

    Raises:
        InvalidRequest: an unknown format, a zip refused, or a recording the format
            refuses (422, the message says why; nothing is written).
        Unavailable: another import is running (503).
    """
    if upload.format not in FORMATS:
        raise InvalidRequest("format", f"unknown format {upload.format!r}; known: "
                             f"{', '.join(FORMATS)}")
    with _one_at_a_time(busy), _workdir(store) as work:
        try:
            zf, plan = open_checked(upload.file, upload.file_name)
            with zf:
                frames_dir, config = extract(zf, plan, work / "source")
            out = work / "run"
            done = import_turn(upload.format, frames_dir, config, out)
        except (ImportZipError, ImportFormatError, ReplayError) as exc:
            raise InvalidRequest("file", _local(str(exc), work)) from None
        where = {"file_name": upload.file_name, "frames_dir": plan.name,
                 "config": plan.config.filename}
        extra = {"import": {**done.report.get("import", {}), **where}}
        done.report["import"] = extra["import"]  # the upload's names, not the work folder's
        write_json_atomic(out / "report.json", done.report)
        return _store_turn(store, out, done, part=f"imported: {plan.name}", label=None,
                           extra=extra)


def reprocess_rotary(store: Store, source: RunRow, *, busy: threading.Lock, asw_method: Any,
                     centres: CenterMethod | None) -> RunRow:
    """A finished turn's kept frames again, with other settings: a new finished run.

    Raises:
        InvalidRequest: the source's recording cannot be processed (422).
        Unavailable: an import is running (503).
    """
    source_dir = store.run_dir(source.id)
    with _one_at_a_time(busy), _workdir(store) as work:
        out = work / "run"
        try:
            done = reprocess_turn(source_dir, out_dir=out, centres=centres, asw_method=asw_method)
        except ReplayError as exc:
            raise InvalidRequest("scan", _local(str(exc), work)) from None
        settings = done.report["turntable"]
        label = f"reprocess {source.id[:8]} · {settings['asw_method']} · {settings['centres']}"
        extra = {"reprocess": {"source_id": source.id, "source_label": source.label}}
        return _store_turn(store, out, done, part=source.part,
                           label=label[:MAX_LABEL_CHARS], extra=extra)


class _one_at_a_time:
    """Holds ``busy`` (the workstation's one import at a time), or 503 at once."""

    def __init__(self, busy: threading.Lock) -> None:
        self.busy = busy

    def __enter__(self) -> None:
        if not self.busy.acquire(blocking=False):
            raise Unavailable(BUSY, retry_after_s=BUSY_RETRY_S)

    def __exit__(self, *exc: object) -> None:
        self.busy.release()


class _workdir:
    """A hidden working folder beside the runs (same file system: the run folder is
    moved, not copied), removed afterwards whatever happened."""

    def __init__(self, store: Store) -> None:
        self._parent = store.data_dir / WORK_DIR
        self._tmp: tempfile.TemporaryDirectory[str] | None = None

    def __enter__(self) -> Path:
        self._parent.mkdir(parents=True, exist_ok=True)
        # Held one at a time, in the one process that holds the data directory: what is
        # there now was left by a killed import.
        for stale in self._parent.glob("import-*"):
            shutil.rmtree(stale, ignore_errors=True)
        self._tmp = tempfile.TemporaryDirectory(dir=self._parent, prefix="import-")
        return Path(self._tmp.name)

    def __exit__(self, *exc: object) -> None:
        if self._tmp is not None:
            self._tmp.cleanup()


def _local(message: str, work: Path) -> str:
    """A message without the working folder's path (it names the upload's files)."""
    return message.replace(f"{work}/source/", "").replace(f"{work}/", "").replace(str(work), "")


def _store_turn(store: Store, out: Path, done: TurnResult, *, part: str, label: str | None,
                extra: dict[str, Any]) -> RunRow:
    """Move a processed turn's folder into ``runs/<id>`` and store its finished row."""
    report = done.report
    metrics = report["metrics"]
    per_turn = int(report["turntable"]["profiles_per_turn"])
    config = {**report["config"], "part": part, "label": label, "motion": "rotary",
              "stage_unit": "deg", "step_deg": 360.0 / max(per_turn, 1),
              "keep_frames": (out / "frames").is_dir(), **extra}
    if config["keep_frames"]:
        save_last_frame(out, centres=config["centres"], model=None)
    recent, _ = store.list_runs(limit=9)
    run_id = distinct_run_id([r.id for r in recent], new_run_id)
    target = store.run_dir(run_id)
    shutil.move(str(out), target)
    try:
        store.create(part=part, mode="fixed", controller=str(config["controller"]),
                           exposure_ms=float(config["exposure_ms"]), label=label,
                           config=to_jsonable(config), run_id=run_id)
    except BaseException:
        shutil.rmtree(target, ignore_errors=True)
        raise
    try:
        now = utc_now()
        store.transition(run_id, RunState.RUNNING, started_at=now)
        return store.transition(run_id, RunState.FINISHED, ended_at=utc_now(), progress=1.0,
                                frames=int(metrics["frames"]), points=int(metrics["points"]),
                                metrics=to_jsonable(metrics))
    except BaseException:
        log.exception("import %s: its row could not be finished", run_id)
        try:
            store.transition(run_id, RunState.FAILED, ended_at=utc_now(),
                             error="the import could not be recorded")
            store.delete(run_id)
        except Exception:
            log.exception("import %s: its row could not be removed", run_id)
        raise
