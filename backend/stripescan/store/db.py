"""Runs kept in SQLite (``<data_dir>/stripescan.db``) and their files (``<data_dir>/runs/<id>/``).

The table ``runs`` (and ``recipes``, store/recipes.py; ``jobs`` and ``job_runs``,
store/jobs.py). The database runs in WAL
mode so readers never wait for the scan's writes; one connection is shared by all
threads behind a lock (the scan runs in a worker thread, the API in the event loop
and its thread pool). Run ids are uuid4 hex; anything else is refused before a query or a path is built from it.
"""

from __future__ import annotations

import fcntl
import shutil
import sqlite3
import threading
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from stripescan import atomic
from stripescan.store.jobs import JobBook
from stripescan.store.recipes import RecipeBook
from stripescan.store.rows import (
    RunRow,
    _db_value,
    _row,
    is_run_id,
    new_run_id,
    read_csv_rows,
    to_jsonable,
    utc_now,
)
from stripescan.store.states import ACTIVE, FINAL, RunState, TransitionError, check_transition

RUN_FILES: tuple[str, ...] = ("cloud.ply", "mesh.ply", "report.json", "frames.csv")
"""The files a run may have, in the order the API lists them."""

SWEEP_DEPTH = 2
"""How deep the start-up sweep looks for temporaries under the data directory: the
directory itself (retention.json), its folders (calibrations/, parts/) and theirs
(runs/<id>/, calibrations/<id>/); not a run's frames/."""

DB_NAME = "stripescan.db"
LOCK_NAME = "stripescan.lock"


class StoreInUse(RuntimeError):
    """Another process holds the data directory."""

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    id TEXT PRIMARY KEY,
    created_at TEXT NOT NULL,
    started_at TEXT,
    ended_at TEXT,
    part TEXT NOT NULL,
    mode TEXT NOT NULL,
    controller TEXT NOT NULL,
    exposure_ms REAL NOT NULL,
    label TEXT,
    config TEXT NOT NULL,
    status TEXT NOT NULL,
    progress REAL NOT NULL DEFAULT 0,
    frames INTEGER NOT NULL DEFAULT 0,
    points INTEGER NOT NULL DEFAULT 0,
    metrics TEXT NOT NULL DEFAULT '{}',
    error TEXT,
    comparison_id TEXT
);
CREATE INDEX IF NOT EXISTS runs_status ON runs (status);
CREATE INDEX IF NOT EXISTS runs_part ON runs (part);
CREATE INDEX IF NOT EXISTS runs_created ON runs (created_at);
CREATE INDEX IF NOT EXISTS runs_comparison ON runs (comparison_id);
"""

_COLUMNS = (
    "id", "created_at", "started_at", "ended_at", "part", "mode", "controller", "exposure_ms",
    "label", "config", "status", "progress", "frames", "points", "metrics", "error",
    "comparison_id",
)
_UPDATABLE = frozenset(
    {"started_at", "ended_at", "progress", "frames", "points", "metrics", "error"}
)


class Store:
    """The run database and the run files under one data directory.

    Thread-safe: every method takes the store's lock. One process at a time may
    open a data directory (an advisory lock on ``stripescan.lock``, released by the
    system when the process dies), so a second server cannot mark the first one's
    runs interrupted.

    Raises:
        StoreInUse: another process has the data directory open.
    """

    def __init__(self, data_dir: Path) -> None:
        self.data_dir = Path(data_dir)
        self.runs_dir = self.data_dir / "runs"
        self.runs_dir.mkdir(parents=True, exist_ok=True)
        self._lock_file = open(self.data_dir / LOCK_NAME, "a+")  # noqa: SIM115
        try:
            fcntl.flock(self._lock_file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._lock_file.close()
            raise StoreInUse(
                f"data directory {self.data_dir} is in use by another stripescan server"
            ) from None
        self._lock = threading.RLock()
        try:
            self._db = sqlite3.connect(
                self.data_dir / DB_NAME, check_same_thread=False, isolation_level=None,
                timeout=10.0,
            )
        except BaseException:
            self._lock_file.close()
            raise
        try:
            self._db.row_factory = sqlite3.Row
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.executescript(_SCHEMA)
            self.recipes = RecipeBook(self._db, self._lock)
            self.jobs = JobBook(self._db, self._lock)
        except BaseException:  # not a database, or not writable: release the directory
            self._db.close()
            self._lock_file.close()
            raise
        self.remove_temp_files()

    def remove_temp_files(self) -> list[Path]:
        """Remove the temporary files a killed writer left under the data directory
        (:func:`stripescan.atomic.sweep`, :data:`SWEEP_DEPTH` deep: only the atomic
        writes' own names; nobody else writes there while this store holds the data
        directory). Returns what was removed."""
        return atomic.sweep(self.data_dir, depth=SWEEP_DEPTH)

    def close(self) -> None:
        with self._lock:
            self._db.close()
            self._lock_file.close()

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                yield self._db
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")

    # -- files ---------------------------------------------------------------------------

    def run_dir(self, run_id: str) -> Path:
        """The folder of a run's files (not created).

        Raises:
            KeyError: ``run_id`` is not a run id.
        """
        if not is_run_id(run_id):
            raise KeyError(run_id)
        return self.runs_dir / run_id

    def file_path(self, run_id: str, name: str) -> Path | None:
        """Path of one of a run's files, None when the name is unknown or it is not written."""
        if name not in RUN_FILES or not is_run_id(run_id):
            return None
        path = self.runs_dir / run_id / name
        return path if path.is_file() else None

    def files(self, run_id: str) -> list[str]:
        """Names of the run files written so far."""
        return [name for name in RUN_FILES if self.file_path(run_id, name) is not None]

    # -- rows ----------------------------------------------------------------------------

    def create(
        self,
        *,
        part: str,
        mode: str,
        controller: str,
        exposure_ms: float,
        label: str | None,
        config: Mapping[str, Any],
        comparison_id: str | None = None,
        run_id: str | None = None,
    ) -> RunRow:
        """Insert a new queued run (``run_id``: a fresh id, else one drawn here) and make
        its file folder."""
        if run_id is not None and not is_run_id(run_id):
            raise ValueError(f"not a run id: {run_id!r}")
        row = RunRow(
            id=run_id or new_run_id(),
            created_at=utc_now(),
            started_at=None,
            ended_at=None,
            part=part,
            mode=mode,
            controller=controller,
            exposure_ms=float(exposure_ms),
            label=label,
            config=to_jsonable(dict(config)),
            status=RunState.QUEUED,
            comparison_id=comparison_id,
        )
        values = [_db_value(k, getattr(row, k)) for k in _COLUMNS]
        with self._transaction() as db:
            db.execute(
                f"INSERT INTO runs ({', '.join(_COLUMNS)}) VALUES ({', '.join('?' * len(_COLUMNS))})",
                values,
            )
        self.run_dir(row.id).mkdir(parents=True, exist_ok=True)
        return row

    def get(self, run_id: str) -> RunRow | None:
        """The run, or None (also for anything that is not a run id)."""
        if not is_run_id(run_id):
            return None
        with self._lock:
            record = self._db.execute("SELECT * FROM runs WHERE id = ?", (run_id,)).fetchone()
        return _row(record) if record is not None else None

    def list_runs(
        self,
        *,
        part: str | None = None,
        status: RunState | None = None,
        mode: str | None = None,
        comparison_id: str | None = None,
        limit: int = 100,
        offset: int = 0,
    ) -> tuple[list[RunRow], int]:
        """Runs matching every filter given, newest first, and how many match in all."""
        where: list[str] = []
        args: list[Any] = []
        for column, value in (
            ("part", part), ("status", status), ("mode", mode), ("comparison_id", comparison_id)
        ):
            if value is not None:
                where.append(f"{column} = ?")
                args.append(_db_value(column, value))
        clause = f" WHERE {' AND '.join(where)}" if where else ""
        with self._lock:
            count = int(self._db.execute(f"SELECT COUNT(*) FROM runs{clause}", args).fetchone()[0])
            records = self._db.execute(
                f"SELECT * FROM runs{clause} ORDER BY created_at DESC, rowid DESC LIMIT ? OFFSET ?",
                [*args, limit, offset],
            ).fetchall()
        return [_row(r) for r in records], count

    def ids_in(self, states: frozenset[RunState]) -> list[str]:
        """Ids of the runs in any of ``states``, oldest first."""
        marks = ", ".join("?" * len(states))
        with self._lock:
            records = self._db.execute(
                f"SELECT id FROM runs WHERE status IN ({marks}) ORDER BY created_at, rowid",
                [s.value for s in states],
            ).fetchall()
        return [r["id"] for r in records]

    def count_now(self, state: RunState) -> int:
        """:meth:`count` on a connection of its own, without the store's lock (a writer
        never blocks a WAL reader): /api/health answers while a run folder is deleted."""
        try:
            db = sqlite3.connect(f"file:{self.data_dir / DB_NAME}?mode=ro", uri=True,
                                 timeout=0.1)
            try:
                return int(db.execute("SELECT COUNT(*) FROM runs WHERE status = ?",
                                      (state.value,)).fetchone()[0])
            finally:
                db.close()
        except sqlite3.Error:  # busy (a WAL recovery): rare, and then the locked way
            return self.count(state)

    def count(self, state: RunState) -> int:
        with self._lock:
            return int(
                self._db.execute(
                    "SELECT COUNT(*) FROM runs WHERE status = ?", (state.value,)
                ).fetchone()[0]
            )

    def update(self, run_id: str, **fields: Any) -> None:
        """Set progress fields of a run (not its status: see :meth:`transition`)."""
        unknown = set(fields) - _UPDATABLE
        if unknown:
            raise ValueError(f"cannot update {', '.join(sorted(unknown))}")
        if not fields or not is_run_id(run_id):
            return
        sets = ", ".join(f"{k} = ?" for k in fields)
        with self._transaction() as db:
            db.execute(
                f"UPDATE runs SET {sets} WHERE id = ?",
                [*(_db_value(k, v) for k, v in fields.items()), run_id],
            )

    def transition(self, run_id: str, new: RunState, **fields: Any) -> RunRow:
        """Move a run to state ``new`` (and set ``fields``) if its current state allows it.

        Raises:
            KeyError: no such run.
            TransitionError: the current state forbids the change.
        """
        unknown = set(fields) - _UPDATABLE
        if unknown:
            raise ValueError(f"cannot update {', '.join(sorted(unknown))}")
        with self._transaction() as db:
            record = db.execute("SELECT * FROM runs WHERE id = ?", (run_id,)).fetchone()
            if record is None:
                raise KeyError(run_id)
            check_transition(run_id, RunState(record["status"]), new)
            values = {"status": new, **fields}
            sets = ", ".join(f"{k} = ?" for k in values)
            db.execute(
                f"UPDATE runs SET {sets} WHERE id = ?",
                [*(_db_value(k, v) for k, v in values.items()), run_id],
            )
            record = db.execute("SELECT * FROM runs WHERE id = ?", (run_id,)).fetchone()
        return _row(record)

    def delete(self, run_id: str) -> None:
        """Remove a run that has ended, with its files (the files first: a full disk
        then has room to record the deletion; if it still has none, the run stays listed
        without its files and the call raises).

        Raises:
            KeyError: no such run.
            TransitionError: the run is queued or running.
        """
        with self._lock:
            record = self._db.execute(
                "SELECT status FROM runs WHERE id = ?", (run_id,)
            ).fetchone()
            if record is None:
                raise KeyError(run_id)
            state = RunState(record["status"])
            if state not in FINAL:
                raise TransitionError(f"scan {run_id} is {state.value}: abort it before deleting")
            # The files first: on a full disk they free the room the database needs.
            shutil.rmtree(self.run_dir(run_id), ignore_errors=True)
            with self._transaction() as db:
                db.execute("DELETE FROM runs WHERE id = ?", (run_id,))

    def mark_interrupted(self, reason: str,
                         points_in: Callable[[Path], int | None] | None = None) -> list[str]:
        """Mark every queued or running run interrupted (after a crash); their ids.

        Frames are recounted from the run's partial ``frames.csv``; points from its
        ``cloud.ply`` by ``points_in`` (the count its header declares) where it gives
        one: frames.csv is flushed every frame, the cloud made durable once a second, so
        frames.csv's points run ahead of what the cloud holds.
        """
        marked = []
        for run_id in self.ids_in(ACTIVE):
            frames, points = self._count_frames(run_id)
            cloud = self.file_path(run_id, "cloud.ply")
            held = points_in(cloud) if points_in is not None and cloud is not None else None
            fields: dict[str, Any] = {"error": reason}
            if frames is not None:
                fields.update(frames=frames, points=points)
            if held is not None:
                fields.update(points=held)
            try:
                self.transition(run_id, RunState.INTERRUPTED, **fields)
            except (KeyError, TransitionError):
                continue
            marked.append(run_id)
        return marked

    def _count_frames(self, run_id: str) -> tuple[int | None, int]:
        path = self.file_path(run_id, "frames.csv")
        if path is None:
            return None, 0
        frames, points = 0, 0
        for row in read_csv_rows(path.read_bytes()):
            try:  # a row without a readable point count is not a frame
                frame_points = int(row["points"] or "")
            except (KeyError, TypeError, ValueError):
                continue
            frames, points = frames + 1, points + frame_points
        return frames, points
