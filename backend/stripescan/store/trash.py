"""Run folders and files on their way out: ``<data_dir>/.trash``.

Removing a run with kept frames unlinks thousands of files, hundreds of MB: seconds
on a slow disk. A deletion therefore only *moves* what it deletes into the trash
under its locks (:meth:`Trash.put`: a rename on the same file system, instant) and
removes it afterwards, outside every lock (:meth:`Trash.remove`), so the scan
worker, a scan POST or another deletion never waits for the disk. What a crash left
there between the two is removed when the store opens (:meth:`Trash.empty`). The
trash is not under ``runs/``: it is never listed as a run, and the storage figures
count it as the data directory's, not a run's, until it is gone.

On a full disk the space is freed only by the removal: a write that must follow the
move (the row's deletion, the note of deleted files) goes through
:meth:`Trash.write_or_free`, which removes the moved files at once and tries again
when the write fails for lack of room.
"""

from __future__ import annotations

import errno
import logging
import os
import secrets
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

TRASH_DIR = ".trash"
"""The data directory's folder of what is being removed."""

T = TypeVar("T")
log = logging.getLogger(__name__)
_NO_ROOM_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT})


def no_room(exc: BaseException) -> bool:
    """Whether ``exc`` says the disk (or the quota) is full: an ``OSError`` ENOSPC or
    EDQUOT, or SQLite's ``database or disk is full`` (as SQLAlchemy wraps it too)."""
    seen: BaseException | None = exc
    for _ in range(4):  # the error, what SQLAlchemy wrapped, what that was caused by
        if seen is None:
            return False
        if isinstance(seen, OSError) and seen.errno in _NO_ROOM_ERRNOS:
            return True
        if "disk is full" in str(seen):
            return True
        seen = getattr(seen, "orig", None) or seen.__cause__
    return False


class Trash:
    """The trash folder of one data directory (made if missing).

    Args:
        data_dir: the data directory; the trash is its :data:`TRASH_DIR`.
    """

    def __init__(self, data_dir: Path) -> None:
        self.root = Path(data_dir) / TRASH_DIR
        self.root.mkdir(parents=True, exist_ok=True)

    def put(self, path: Path, *, name: str) -> Path | None:
        """Move ``path`` (a file or a folder of the data directory) into the trash as
        ``<name>.<8 hex>``, one rename; where it lies now (None: ``path`` was not there).

        A rename the trash cannot take (a file system that refuses it) removes ``path``
        where it is instead, now, and answers None.
        """
        if not os.path.lexists(path):
            return None
        target = self.root / f"{name}.{secrets.token_hex(4)}"
        try:
            self.root.mkdir(exist_ok=True)  # a trash removed by hand meanwhile
            os.replace(path, target)
        except OSError as exc:
            log.warning("%s could not be moved to the trash (%s): removed in place", path, exc)
            self.remove(path)
            return None
        return target

    def put_back(self, moved: Path, path: Path) -> None:
        """Move ``moved`` (from :meth:`put`) back to ``path``, where it was; removed
        instead when it cannot go back."""
        try:
            os.replace(moved, path)
        except OSError as exc:
            log.warning("%s could not be put back to %s (%s): removed", moved, path, exc)
            self.remove(moved)

    def remove(self, *paths: Path | None) -> None:
        """Remove ``paths`` (files or folders; None is skipped) and all under them. The
        slow part of a deletion: never called under a lock a request or the worker
        takes, except to free the room a write needs (:meth:`write_or_free`)."""
        for path in paths:
            if path is None:
                continue
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path, ignore_errors=True)
            else:
                try:
                    path.unlink(missing_ok=True)
                except OSError as exc:  # as rmtree's ignore_errors: left for the next start
                    log.warning("%s could not be removed: %s", path, exc)

    def empty(self) -> list[Path]:
        """Remove everything in the trash (what a crash left between a deletion's move
        and its removal); call it where nobody deletes yet (at start). What it removed."""
        left = sorted(self.root.iterdir())
        self.remove(*left)
        return left

    def write_or_free(self, moved: list[Path], write: Callable[[], T], *,
                      before_free: Callable[[], object] | None = None) -> T:
        """``write()``; if it fails for lack of room (:func:`no_room`), remove ``moved``
        now (the room their files hold; ``before_free()`` first, e.g. to measure them),
        clear the list, and ``write()`` once more: what that raises is raised (the moved
        files are gone by then)."""
        try:
            return write()
        except Exception as exc:
            if not moved or not no_room(exc):
                raise
            log.warning("no room to record a deletion: its files are removed first")
        if before_free is not None:
            before_free()
        self.remove(*moved)
        moved.clear()
        return write()
