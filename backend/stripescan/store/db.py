"""Runs kept in SQLite (``<data_dir>/stripescan.db``) and their files (``<data_dir>/runs/<id>/``).

The table ``runs`` (and ``recipes``, store/recipes.py). The database runs in WAL
mode so readers never wait for the scan's writes; one connection is shared by all
threads behind a lock (the scan runs in a worker thread, the API in the event loop
and its thread pool). Run ids are uuid4 hex; anything else is refused before a query or a path is built from it.
"""

from __future__ import annotations

import csv
import fcntl
import io
import json
import math
import re
import shutil
import sqlite3
import threading
import uuid
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from stripescan.store.recipes import RecipeBook
from stripescan.store.states import ACTIVE, FINAL, RunState, TransitionError, check_transition

RUN_ID_RE = re.compile(r"^[0-9a-f]{32}$")
RUN_FILES: tuple[str, ...] = ("cloud.ply", "mesh.ply", "report.json", "frames.csv")
"""The files a run may have, in the order the API lists them."""

TEMP_FILE_RE = re.compile(
    r"^\.(cloud\.ply|mesh\.ply|report\.json|frames\.csv)(\.[a-z0-9_]{8})?\.tmp$"
)
"""The temporary files the writers of the run files make beside them (geometry.ply's
``.cloud.ply.<8 characters>.tmp``, the engine's ``.frames.csv.tmp``); a killed server
may leave them."""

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


def is_run_id(value: str) -> bool:
    """True when ``value`` has the form of a run id (32 lowercase hex characters)."""
    return bool(RUN_ID_RE.match(value))


def new_run_id() -> str:
    """A fresh run id (uuid4 hex)."""
    return uuid.uuid4().hex


def utc_now() -> datetime:
    return datetime.now(UTC)


def to_jsonable(value: Any) -> Any:
    """``value`` with numpy scalars and arrays made plain and NaN or infinity made None."""
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.generic):
        return to_jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


@dataclass(frozen=True)
class RunRow:
    """One run as stored.

    Attributes:
        id: uuid4 hex.
        created_at, started_at, ended_at: UTC times (None: not yet).
        part, mode, controller, exposure_ms, label: what was asked (also in ``config``).
        config: the run's full scan configuration (the fields of ``ScanConfig``).
        status: its state.
        progress: 0..1 along the scan range.
        frames, points: frames taken and points measured so far.
        metrics: the run's metrics once it ended ({} before).
        error: why it failed or was interrupted, if it was.
        comparison_id: the comparison (Ta, Tb, adaptive) it belongs to, if any.
    """

    id: str
    created_at: datetime
    started_at: datetime | None
    ended_at: datetime | None
    part: str
    mode: str
    controller: str
    exposure_ms: float
    label: str | None
    config: dict[str, Any]
    status: RunState
    progress: float = 0.0
    frames: int = 0
    points: int = 0
    metrics: dict[str, Any] = field(default_factory=dict)
    error: str | None = None
    comparison_id: str | None = None


def _iso(value: datetime | None) -> str | None:
    return value.isoformat() if value is not None else None


def _parse_time(value: str | None) -> datetime | None:
    return datetime.fromisoformat(value) if value else None


def _row(record: sqlite3.Row) -> RunRow:
    return RunRow(
        id=record["id"],
        created_at=datetime.fromisoformat(record["created_at"]),
        started_at=_parse_time(record["started_at"]),
        ended_at=_parse_time(record["ended_at"]),
        part=record["part"],
        mode=record["mode"],
        controller=record["controller"],
        exposure_ms=float(record["exposure_ms"]),
        label=record["label"],
        config=json.loads(record["config"]),
        status=RunState(record["status"]),
        progress=float(record["progress"]),
        frames=int(record["frames"]),
        points=int(record["points"]),
        metrics=json.loads(record["metrics"]),
        error=record["error"],
        comparison_id=record["comparison_id"],
    )


def _db_value(key: str, value: Any) -> Any:
    if isinstance(value, datetime):
        return value.isoformat()
    if key in ("metrics", "config"):
        return json.dumps(to_jsonable(value), allow_nan=False)
    if isinstance(value, RunState):
        return value.value
    return value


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
        except BaseException:  # not a database, or not writable: release the directory
            self._db.close()
            self._lock_file.close()
            raise
        self.remove_temp_files()

    def remove_temp_files(self) -> list[Path]:
        """Remove the temporary files a killed server left in the run folders (only
        names of :data:`TEMP_FILE_RE`; nobody else writes there while this store holds
        the data directory). Returns what was removed."""
        removed = []
        for path in self.runs_dir.glob("*/.*.tmp"):
            if is_run_id(path.parent.name) and TEMP_FILE_RE.match(path.name):
                try:
                    path.unlink()
                except OSError:
                    continue
                removed.append(path)
        return removed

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

    def mark_interrupted(self, reason: str) -> list[str]:
        """Mark every queued or running run interrupted (after a crash); their ids.

        Frames and points are recounted from the run's partial ``frames.csv``.
        """
        marked = []
        for run_id in self.ids_in(ACTIVE):
            frames, points = self._count_frames(run_id)
            fields: dict[str, Any] = {"error": reason}
            if frames is not None:
                fields.update(frames=frames, points=points)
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


def read_csv_rows(data: bytes) -> list[dict[str, str]]:
    """The complete rows of a (possibly still growing) CSV file with a header, as text.

    A last line without its newline is being written and is left out. Typed records
    are the caller's: ``stripescan.scan.read_frames_csv`` reads frames.csv by the
    fields of its ``FrameRecord``.
    """
    text = data.decode("utf-8", errors="replace")
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    return list(csv.DictReader(io.StringIO(text)))
