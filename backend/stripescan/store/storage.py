"""Disk use of the run folders, and deleting a run's heavy files while its row stays.

Disk use is what ``du -s -B1`` reports: the blocks allocated (``st_blocks * 512``) of
every file and folder under the run's folder, links not followed. A run's *heavy*
files are its clouds, meshes and kept frames (:data:`HEAVY_FILES`,
:data:`HEAVY_DIRS`); after :func:`delete_heavy_files` its report.json, frames.csv and
calibration.json stay, with a note of what was removed (:data:`DELETED_NOTE`); the
files go to the data directory's trash (store/trash.py), measured (:func:`count_freed`)
and removed outside the locks.
"""

from __future__ import annotations

import json
import os
from contextlib import AbstractContextManager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from stripescan import atomic
from stripescan.store.trash import Trash

HEAVY_FILES: tuple[str, ...] = ("cloud.ply", "mesh.ply")
"""A run's files that "delete files, keep metrics" removes."""
HEAVY_DIRS: tuple[str, ...] = ("frames",)
"""A run's folders that it removes (the kept frames)."""
DELETED_NOTE = "files_deleted.json"
"""Written in a run's folder when its heavy files were deleted: when, what, bytes freed."""


def disk_bytes(path: Path) -> int:
    """Bytes allocated on disk to ``path`` and everything under it (``du -s -B1``);
    0 when it does not exist. Entries that vanish while it counts are skipped."""
    try:
        st = path.lstat()
    except FileNotFoundError:
        return 0
    total = st.st_blocks * 512
    if not path.is_dir() or path.is_symlink():
        return total
    stack = [path]
    while stack:
        folder = stack.pop()
        try:
            entries = list(os.scandir(folder))
        except (FileNotFoundError, NotADirectoryError):
            continue
        for entry in entries:
            try:
                total += entry.stat(follow_symlinks=False).st_blocks * 512
                if entry.is_dir(follow_symlinks=False):
                    stack.append(Path(entry.path))
            except FileNotFoundError:
                continue
    return total


@dataclass(frozen=True)
class FilesDeleted:
    """What :func:`delete_heavy_files` removed from a run's folder."""

    deleted_at: datetime
    removed: tuple[str, ...]
    """The files and folders removed (names in the run's folder)."""
    bytes_freed: int


def delete_heavy_files(run_dir: Path, *, now: datetime, trash: Trash,
                       lock: AbstractContextManager[object]) -> tuple[FilesDeleted, list[Path]]:
    """Move a run's clouds, meshes and kept frames into ``trash`` (a rename each); note it
    in :data:`DELETED_NOTE`, without their bytes (a stat per file, thousands of frames):
    :func:`count_freed` adds those once the caller holds no lock but ``lock``, the
    note's (held here to read and write the note). The note, and where they lie now,
    for the caller to measure and remove (``trash.remove``); on a full disk they are
    measured, then removed before the note is written (:meth:`Trash.write_or_free`),
    and the list is empty. A note that cannot be written for another reason puts them
    back (and raises).

    Deleting again removes what has appeared since (nothing, for an ended run) and keeps
    the first note's time, adding up the bytes freed.
    """
    removed: list[str] = []
    moved: list[Path] = []
    came_from: dict[Path, Path] = {}
    for name in (*HEAVY_FILES, *HEAVY_DIRS):
        path, folder = run_dir / name, name in HEAVY_DIRS
        if not (path.is_dir() if folder else path.is_file()):
            continue
        there = trash.put(path, name=f"{run_dir.name}-{name}")
        if there is not None:
            moved.append(there)
            came_from[there] = path
        removed.append(f"{name}/" if folder else name)
    freed = [0]  # what is measured here: what the full disk's removal takes first

    def measure() -> None:
        freed[0] = sum(disk_bytes(p) for p in moved)

    def write() -> FilesDeleted:
        with lock:
            return _add_to_note(run_dir, now=now, removed=removed, freed=freed[0])

    try:
        note = trash.write_or_free(moved, write, before_free=measure)
    except BaseException:  # not for lack of room (those are removed): they go back
        for there in moved:
            trash.put_back(there, came_from[there])
        raise
    return note, moved


def count_freed(run_dir: Path, moved: list[Path], *,
                lock: AbstractContextManager[object]) -> FilesDeleted | None:
    """Add the bytes of ``moved`` (what :func:`delete_heavy_files` moved to the trash,
    not removed yet) to the run's note, holding ``lock`` only to read and write it. The
    note; None when there is none (the run deleted meanwhile: its note went with it)."""
    freed = sum(disk_bytes(p) for p in moved)  # no lock: a stat per file
    if not freed:
        return files_deleted(run_dir)
    with lock:
        if files_deleted(run_dir) is None:
            return None
        try:
            return _add_to_note(run_dir, now=datetime.now(UTC), removed=[], freed=freed)
        except FileNotFoundError:  # its folder moved to the trash meanwhile (deleted)
            return None


def _add_to_note(run_dir: Path, *, now: datetime, removed: list[str],
                 freed: int) -> FilesDeleted:
    """The run's note with ``removed`` and ``freed`` added (``now``: its time if new),
    written."""
    earlier = files_deleted(run_dir)
    note = FilesDeleted(
        deleted_at=earlier.deleted_at if earlier else now,
        removed=tuple(dict.fromkeys([*(earlier.removed if earlier else ()), *removed])),
        bytes_freed=freed + (earlier.bytes_freed if earlier else 0),
    )
    atomic.write_json(run_dir / DELETED_NOTE, {
        "deleted_at": note.deleted_at.isoformat(), "removed": list(note.removed),
        "bytes_freed": note.bytes_freed}, indent=1)
    return note


def files_deleted(run_dir: Path) -> FilesDeleted | None:
    """The note of a run whose heavy files were deleted, else None."""
    try:
        data: dict[str, Any] = json.loads((run_dir / DELETED_NOTE).read_text())
        return FilesDeleted(deleted_at=datetime.fromisoformat(data["deleted_at"]),
                            removed=tuple(data.get("removed", ())),
                            bytes_freed=int(data.get("bytes_freed", 0)))
    except (OSError, ValueError, KeyError, TypeError):
        return None
