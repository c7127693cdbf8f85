"""Disk use per run and in all, the retention setting, and deleting a run's heavy files.

:class:`StorageKeeper` counts each run folder's disk use (``store.storage.disk_bytes``,
cached by the folder's mtime, so History's refreshes do not walk every kept frame
again), applies the retention setting (``Settings.keep_runs`` / ``keep_gb``, or the
one ``PUT /api/storage/retention`` stored in ``data_dir/retention.json``, which wins)
after each run ends, and deletes a run's clouds, meshes and frames while its row and
metrics stay.

Retention keeps what other runs need: the source of a queued or running reprocess
(:func:`reprocess_sources`), and a comparison group whole (kept while any of its runs
is kept). The keeper only chooses; the manager deletes (one direction: the keeper
calls nothing of the manager).
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import threading
import time
from pathlib import Path

from stripescan import atomic
from stripescan.schemas.storage import RetentionPublic, RetentionUpdate, StoragePublic
from stripescan.service.errors import Gone, NotFound
from stripescan.settings import Settings
from stripescan.store import (
    ACTIVE,
    DB_ERRORS,
    FINAL,
    RunRow,
    Store,
    TransitionError,
    db_message,
    is_run_id,
    utc_now,
)
from stripescan.store.storage import (
    FilesDeleted,
    count_freed,
    delete_heavy_files,
    disk_bytes,
    files_deleted,
)

log = logging.getLogger(__name__)

RETENTION_FILE = "retention.json"
GB = 1e9


class StorageKeeper:
    """Disk use, retention and the deleting of heavy files of one store.

    Args:
        store: the run database and folders.
        settings: the workstation's settings (``keep_runs``, ``keep_gb``, ``data_dir``).
    """

    def __init__(self, *, store: Store, settings: Settings) -> None:
        self.store = store
        self.data_dir = Path(settings.data_dir)
        self._lock = threading.Lock()
        self._sizes: dict[str, tuple[int, int]] = {}
        """run id -> (its folder's mtime_ns, disk bytes) of runs that have ended."""
        self._removals: dict[threading.Thread, tuple[Path, ...]] = {}
        """Retention's removals still running (:meth:`remove` ``later``): what each removes."""
        self.stop_s = settings.worker_stop_s
        """What :meth:`stop` waits for them by default, s."""
        self._notes = threading.Lock()
        """Held to read and write a run's note of deleted files (last of all locks)."""
        self.retention = RetentionPublic(keep_runs=settings.keep_runs, keep_gb=settings.keep_gb)
        stored = self._read_retention()
        if stored is not None:
            self.retention = stored

    # -- disk use -------------------------------------------------------------------------

    def run_bytes(self, row: RunRow) -> int:
        """Disk use of a run's folder, bytes (recounted while it runs or when it changed)."""
        folder = self.store.run_dir(row.id)
        if row.status not in FINAL:
            return disk_bytes(folder)
        try:
            mtime = folder.stat().st_mtime_ns
        except FileNotFoundError:
            return 0
        with self._lock:
            cached = self._sizes.get(row.id)
        if cached is not None and cached[0] == mtime:
            return cached[1]
        size = disk_bytes(folder)
        with self._lock:
            self._sizes[row.id] = (mtime, size)
        return size

    def _folder_bytes(self, run_id: str) -> int:
        row = self.store.get(run_id)
        return self.run_bytes(row) if row is not None else disk_bytes(self.store.run_dir(run_id))

    def usage(self, deleted: list[str] | None = None) -> StoragePublic:
        """Disk use of every run folder and of the whole data directory."""
        runs = [p.name for p in self.store.runs_dir.iterdir() if is_run_id(p.name)]
        runs_bytes = sum(self._folder_bytes(r) for r in runs)
        others = sum(disk_bytes(p) for p in self.data_dir.iterdir() if p != self.store.runs_dir)
        own = self.data_dir.lstat().st_blocks * 512 + self.store.runs_dir.lstat().st_blocks * 512
        fs = shutil.disk_usage(self.data_dir)
        return StoragePublic(data_dir=str(self.data_dir), runs=len(runs), runs_bytes=runs_bytes,
                             data_bytes=runs_bytes + others + own, free_bytes=fs.free,
                             filesystem_bytes=fs.total, retention=self.retention,
                             deleted=deleted or [])

    def forget(self, run_id: str) -> None:
        with self._lock:
            self._sizes.pop(run_id, None)

    # -- delete files, keep metrics -------------------------------------------------------

    def delete_files(self, row: RunRow) -> tuple[FilesDeleted, list[Path]]:
        """Take an ended run's clouds, meshes and kept frames out of its folder (into
        the trash); its row and metrics stay. The note (without their bytes), and what
        the caller measures and removes (:meth:`remove_files`) once it holds no lock.

        Raises:
            TransitionError: the run is queued or running (409).
        """
        self.store.check_own(row)  # another station's files are its own
        if row.status not in FINAL:
            raise TransitionError(f"scan {row.id} is {row.status.value}: its files can be "
                                  "deleted once it has ended")
        done = delete_heavy_files(self.store.run_dir(row.id), now=utc_now(),
                                  trash=self.store.trash, lock=self._notes)
        self.forget(row.id)
        try:  # the other stations of a shared history: their pages show it
            self.store.announce_files_deleted(row)
        except DB_ERRORS as exc:  # the files are gone all the same: they see it on a refresh
            log.warning("scan %s: its files' deletion not announced, the history is "
                        "unreachable: %s", row.id, db_message(exc))
        return done

    def remove_files(self, run_id: str, moved: list[Path]) -> None:
        """After :meth:`delete_files`, holding no lock: add the moved files' bytes to the
        run's note (a stat per file: thousands of frames), then remove them."""
        try:
            count_freed(self.store.run_dir(run_id), moved, lock=self._notes)
        except OSError as exc:  # deleted all the same: only the note's count is missing
            log.warning("scan %s: the bytes its deleted files held are not noted: %s",
                        run_id, exc)
        self.remove(moved)

    def remove(self, moved: list[Path], *, later: bool = False) -> None:
        """Remove what a deletion moved to the trash (:meth:`Store.discard`,
        :meth:`delete_files`); call it holding no lock. Now, or (``later``: retention in
        the worker, so the next run waits for no disk) in a thread of its own, which
        :meth:`stop` waits for; a crash meanwhile leaves it to the store's next opening
        (``Trash.empty``)."""
        if not moved:
            return
        if not later:
            self.store.trash.remove(*moved)
            return
        thread = threading.Thread(target=self._remove_later, args=moved,
                                  name="stripescan-trash", daemon=True)
        with self._lock:  # started under it: :meth:`stop` never sees one not started
            self._removals[thread] = tuple(moved)
            try:
                thread.start()
            except BaseException:  # no thread to be had: the next start removes them
                del self._removals[thread]
                raise

    def _remove_later(self, *moved: Path) -> None:
        try:
            self.store.trash.remove(*moved)
        finally:
            with self._lock:
                self._removals.pop(threading.current_thread(), None)

    def stop(self, timeout_s: float | None = None) -> list[Path]:
        """Wait for retention's removals still running, ``timeout_s`` at most in all
        (None: the settings' ``worker_stop_s``); what they have not removed by then
        stays in the trash for the store's next opening (``Trash.empty``), logged, and
        answered."""
        timeout_s = self.stop_s if timeout_s is None else max(0.0, timeout_s)
        with self._lock:
            running = list(self._removals)
        if not running:
            return []
        log.info("waiting up to %.1f s for %d removal(s) from the trash", timeout_s,
                 len(running))
        until = time.monotonic() + timeout_s
        for thread in running:
            thread.join(max(0.0, until - time.monotonic()))
        with self._lock:
            left = [p for paths in self._removals.values() for p in paths if os.path.lexists(p)]
        if left:
            log.warning("the trash's removal did not end within %.1f s: %s left for the "
                        "next start", timeout_s, ", ".join(map(str, left)))
        return left

    def deleted(self, run_id: str) -> FilesDeleted | None:
        """When and what of the run's files were deleted, if they were."""
        return files_deleted(self.store.run_dir(run_id))

    def missing(self, row: RunRow, name: str) -> NotFound:
        """Why a run has no file ``name``: deleted to free space (410), kept on the
        station that made it, or not written (yet)."""
        note = self.deleted(row.id)
        if note is not None and name in note.removed:
            when = note.deleted_at.strftime("%Y-%m-%d %H:%M")
            return Gone(f"scan {row.id}'s {name} was deleted on {when} UTC to free disk "
                        "space; its metrics are kept")
        station, root = self.store.station, self.store.shared_root
        if row.station != station:
            return NotFound(f"scan {row.id} was made on station {row.station!r}: its {name} "
                            f"is kept there, not on this station ({station!r}); download it "
                            "from that station" + ("" if root is None else
                                                   f" (not found under {root / row.station})"))
        return NotFound(f"scan {row.id} has no file {name!r} (yet)")

    # -- retention ------------------------------------------------------------------------

    def set_retention(self, update: RetentionUpdate) -> None:
        """Keep a new retention setting (``retention.json``); the manager applies it."""
        self.retention = RetentionPublic(keep_runs=update.keep_runs, keep_gb=update.keep_gb)
        path = self.data_dir / RETENTION_FILE
        atomic.write_json(path, self.retention.model_dump(), indent=None)

    def _read_retention(self) -> RetentionPublic | None:
        try:
            data = json.loads((self.data_dir / RETENTION_FILE).read_text())
            update = RetentionUpdate.model_validate(data)
        except FileNotFoundError:
            return None
        except ValueError as exc:
            log.warning("%s is not a retention setting (%s): the settings' is used",
                        self.data_dir / RETENTION_FILE, exc)
            return None
        return RetentionPublic(keep_runs=update.keep_runs, keep_gb=update.keep_gb)

    def victims(self) -> list[str]:
        """The ended runs the retention setting deletes now, oldest last: never the source
        of a queued or running reprocess, never part of a comparison group only."""
        keep_runs, keep_gb = self.retention.keep_runs, self.retention.keep_gb
        if keep_runs is None and keep_gb is None:
            return []
        # newest first; this station's only: another's runs and files are its own to keep
        rows, _ = self.store.list_runs(station=self.store.station, limit=2**31 - 1)
        needed = reprocess_sources(self.store)
        ended = [r for r in rows if r.status in FINAL and r.id not in needed]
        doomed = ended[keep_runs:] if keep_runs is not None else []
        if keep_gb is not None:
            gone = {r.id for r in doomed}
            total = sum(self.run_bytes(r) for r in rows if r.id not in gone)
            for row in reversed(ended[1:]):  # the oldest first, never the newest ended
                if total <= keep_gb * GB:
                    break
                if row.id not in gone:
                    doomed.append(row)
                    total -= self.run_bytes(row)
        gone = {r.id for r in doomed}
        kept_groups = {r.comparison_id for r in rows if r.id not in gone and r.comparison_id}
        return [r.id for r in doomed if r.comparison_id not in kept_groups]


def reprocess_sources(store: Store) -> dict[str, str]:
    """Runs a queued or running reprocess replays: source id -> the reprocessing run's id."""
    sources = {}
    for run_id in store.ids_in(ACTIVE):
        row = store.get(run_id)
        source = (row.config.get("reprocess") or {}) if row is not None else {}
        if source.get("source_id"):
            sources[str(source["source_id"])] = run_id
    return sources


def refuse_replayed(store: Store, run_id: str, what: str) -> None:
    """Raise TransitionError (409) when a queued or running reprocess replays ``run_id``:
    ``what`` (deleting the run, or its files) would take the frames it reads."""
    user = reprocess_sources(store).get(run_id)
    if user is not None:
        raise TransitionError(f"scan {run_id} is replayed by scan {user}, queued or running "
                              f"(a reprocess): {what} when that ends")


def calibration_users(store: Store, cal_id: str) -> list[str]:
    """The queued or running runs that use calibration ``cal_id``: their ids."""
    users = []
    for run_id in store.ids_in(ACTIVE):
        row = store.get(run_id)
        if row is not None and row.config.get("calibration") == cal_id:
            users.append(run_id)
    return users
