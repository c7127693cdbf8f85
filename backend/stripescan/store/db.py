"""Runs kept in the history database and their files (``<data_dir>/runs/<id>/``).

The table ``runs`` (and ``recipes``, store/recipes.py; ``jobs`` and ``job_runs``,
store/jobs.py), through SQLAlchemy Core (store/tables.py) on the database of
store/engine.py: SQLite in the data folder by default (WAL: readers never wait for the
scan's writes), or a shared PostgreSQL server. The schema is Alembic's
(store/migrate.py), brought to the newest revision when the store opens. All threads
share the store behind one lock (the scan runs in a worker thread, the API in the event
loop and its thread pool). Run ids are uuid4 hex; anything else is refused before a
query or a path is built from it.
"""

from __future__ import annotations

import fcntl
import platform
import re
import threading
from collections.abc import Callable, Mapping
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

import sqlalchemy as sa

from stripescan import atomic
from stripescan.store.calibrations import CalibrationBook
from stripescan.store.engine import DB_ERRORS, READ, Database, open_engine, sqlite_url
from stripescan.store.jobs import JobBook
from stripescan.store.migrate import BATCH, upgrade
from stripescan.store.notify import RunChange, announce, announces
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
from stripescan.store.tables import runs
from stripescan.store.trash import Trash

T = TypeVar("T")

RUN_FILES: tuple[str, ...] = ("cloud.ply", "mesh.ply", "report.json", "frames.csv")
"""The files a run may have, in the order the API lists them."""

SWEEP_DEPTH = 2
"""How deep the start-up sweep looks for temporaries under the data directory: the
directory itself (retention.json), its folders (calibrations/, parts/) and theirs
(runs/<id>/, calibrations/<id>/); not a run's frames/."""

LOCK_NAME = "stripescan.lock"
STATION_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")
"""A station name that is safe as a folder name (settings.STATION_PATTERN)."""


class StoreInUse(RuntimeError):
    """Another process holds the data directory."""


class OtherStation(TransitionError):
    """The run belongs to another station of a shared history: only it changes or
    deletes the run (the API answers 409 with this reason)."""


_COLUMNS = (
    "id", "created_at", "started_at", "ended_at", "part", "mode", "controller", "exposure_ms",
    "label", "config", "status", "progress", "frames", "points", "metrics", "error",
    "comparison_id", "station",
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

    Args:
        data_dir: the station's data folder (its run files; its history too when
            ``url`` is None).
        url: the history's database (None: ``<data_dir>/stripescan.db``).
        station: this workstation's name in the history (None: the host name).
        shared_root: every station's data folder on a shared file system, each named
            by its station (another station's files are read from there), or None.

    Raises:
        StoreInUse: another process has the data directory open.
        BadDatabaseURL: ``url`` names no database the store can use.
    """

    def __init__(self, data_dir: Path, url: str | None = None, *,
                 station: str | None = None, shared_root: Path | None = None) -> None:
        self.data_dir = Path(data_dir)
        self.station = station or platform.node() or "station"
        self.shared_root = Path(shared_root) if shared_root is not None else None
        self.runs_dir = self.data_dir / "runs"
        self.runs_dir.mkdir(parents=True, exist_ok=True)
        self.trash = Trash(self.data_dir)
        """Where deleted run folders and files wait for their removal (store/trash.py)."""
        self.url = url or sqlite_url(self.data_dir)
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
            self.engine = open_engine(self.url)
        except BaseException:
            self._lock_file.close()
            raise
        try:
            upgrade(self.engine, station=self.station)
        except BaseException:  # not a database, or not writable: release the directory
            self.engine.dispose()
            self._lock_file.close()
            raise
        self._db = Database(self.engine, self._lock)
        self.recipes = RecipeBook(self._db)
        self.jobs = JobBook(self._db)
        self.calibrations = CalibrationBook(self._db, self.station)
        self.trash.empty()  # a crash between a deletion's move and its removal
        self.remove_temp_files()

    def remove_temp_files(self) -> list[Path]:
        """Remove the temporary files a killed writer left under the data directory
        (:func:`stripescan.atomic.sweep`, :data:`SWEEP_DEPTH` deep: only the atomic
        writes' own names; nobody else writes there while this store holds the data
        directory). Returns what was removed."""
        return atomic.sweep(self.data_dir, depth=SWEEP_DEPTH)

    def close(self) -> None:
        with self._lock:
            self.engine.dispose()
            self._lock_file.close()

    def _tie(self) -> Any:
        """What orders runs made in the same microsecond: SQLite's rowid (the order of
        inserts); PostgreSQL has none and takes the id."""
        return sa.literal_column("rowid") if self._db.dialect == "sqlite" else runs.c.id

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

    def path_of(self, row: RunRow, name: str) -> Path | None:
        """Path of one of a run's files: in this station's folder, or, for another
        station's run, in that station's data folder under ``shared_root`` (None: not
        there, or no shared root)."""
        if row.station == self.station:
            return self.file_path(row.id, name)
        if (self.shared_root is None or name not in RUN_FILES or not is_run_id(row.id)
                or not STATION_RE.match(row.station)):
            return None
        path = self.shared_root / row.station / "runs" / row.id / name
        return path if path.is_file() else None

    def files_of(self, row: RunRow) -> list[str]:
        """Names of a run's files this station can serve (:meth:`path_of`)."""
        return [name for name in RUN_FILES if self.path_of(row, name) is not None]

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
            station=self.station,
        )
        values = {k: _db_value(k, getattr(row, k)) for k in _COLUMNS}
        with self._db.begin() as conn:
            conn.execute(sa.insert(runs).values(values))
        self.run_dir(row.id).mkdir(parents=True, exist_ok=True)
        return row

    def get(self, run_id: str) -> RunRow | None:
        """The run, or None (also for anything that is not a run id)."""
        if not is_run_id(run_id):
            return None
        with self._db.read() as conn:
            record = conn.execute(sa.select(runs).where(runs.c.id == run_id)).first()
        return _row(record._mapping) if record is not None else None

    def list_runs(
        self,
        *,
        part: str | None = None,
        status: RunState | None = None,
        mode: str | None = None,
        comparison_id: str | None = None,
        station: str | None = None,
        limit: int = 100,
        offset: int = 0,
        now: bool = False,
    ) -> tuple[list[RunRow], int]:
        """Runs matching every filter given (of every station unless ``station`` names
        one), newest first, and how many match in all. ``now``: on a connection of its
        own, without the store's lock, as :meth:`count_now` (the runs feed's snapshot
        while the worker waits inside a write)."""
        where = [runs.c[column] == _db_value(column, value) for column, value in (
            ("part", part), ("status", status), ("mode", mode),
            ("comparison_id", comparison_id), ("station", station),
        ) if value is not None]
        query = sa.select(runs).where(*where).order_by(runs.c.created_at.desc(), self._tie().desc()).limit(limit)

        def listed(conn: sa.Connection) -> tuple[list[RunRow], int]:
            count = int(conn.execute(
                sa.select(sa.func.count()).select_from(runs).where(*where)).scalar_one())
            records = conn.execute(query.offset(offset)).all()
            return [_row(r._mapping) for r in records], count

        return self._read_now(listed) if now else self._read(listed)

    def rows_now(self, run_ids: list[str]) -> dict[str, RunRow]:
        """The runs of ``run_ids`` there are, by id, read on a connection of its own
        without the store's lock (:meth:`count_now`): the runs feed's reads of other
        stations' changes never wait for this station's worker (a history copied in at
        once: a thousand ids a query, ``store.migrate.BATCH``)."""
        wanted = sorted({i for i in run_ids if is_run_id(i)})
        if not wanted:
            return {}

        def read(conn: sa.Connection) -> dict[str, RunRow]:
            found: dict[str, RunRow] = {}
            for i in range(0, len(wanted), BATCH):
                query = sa.select(runs).where(runs.c.id.in_(wanted[i:i + BATCH]))
                found.update((str(r.id), _row(r._mapping)) for r in conn.execute(query))
            return found

        return self._read_now(read)

    def ids_in(self, states: frozenset[RunState]) -> list[str]:
        """Ids of this station's runs in any of ``states``, oldest first."""
        query = (sa.select(runs.c.id).where(runs.c.station == self.station,
                                            runs.c.status.in_([s.value for s in states]))
                 .order_by(runs.c.created_at, self._tie()))
        with self._db.read() as conn:
            return [str(r) for r in conn.execute(query).scalars()]

    def count_now(self, state: RunState) -> int:
        """:meth:`count` on a connection of its own, without the store's lock (a writer
        never blocks a WAL reader): /api/health answers while a run folder is deleted."""
        return self._read_now(partial(self._count, state=state))

    def count(self, state: RunState) -> int:
        return self._read(partial(self._count, state=state))

    def _read(self, read: Callable[[sa.Connection], T]) -> T:
        """``read`` on the store's reading connection, under its lock."""
        with self._db.read() as conn:
            return read(conn)

    def _read_now(self, read: Callable[[sa.Connection], T]) -> T:
        """``read`` on a connection of its own, without the store's lock (a writer never
        blocks a WAL reader); SQLite busy (a WAL recovery, rare): the locked way."""
        try:
            with self.engine.connect().execution_options(**READ) as conn:
                return read(conn)
        except DB_ERRORS:
            if self._db.dialect != "sqlite":
                raise  # a server away: the caller says so
            return self._read(read)

    def _count(self, conn: sa.Connection, state: RunState) -> int:
        """How many of this station's runs are in ``state``."""
        query = sa.select(sa.func.count()).select_from(runs).where(
            runs.c.station == self.station, runs.c.status == state.value)
        return int(conn.execute(query).scalar_one())

    def update(self, run_id: str, **fields: Any) -> None:
        """Set progress fields of a run (not its status: see :meth:`transition`)."""
        unknown = set(fields) - _UPDATABLE
        if unknown:
            raise ValueError(f"cannot update {', '.join(sorted(unknown))}")
        if not fields or not is_run_id(run_id):
            return
        values = {k: _db_value(k, v) for k, v in fields.items()}
        with self._db.begin() as conn:
            conn.execute(sa.update(runs).where(
                runs.c.id == run_id, runs.c.station == self.station).values(values))

    def transition(self, run_id: str, new: RunState, **fields: Any) -> RunRow:
        """Move a run to state ``new`` (and set ``fields``) if its current state allows it.

        Raises:
            KeyError: no such run.
            OtherStation: another station holds the run.
            TransitionError: the current state forbids the change.
        """
        unknown = set(fields) - _UPDATABLE
        if unknown:
            raise ValueError(f"cannot update {', '.join(sorted(unknown))}")
        this = runs.c.id == run_id
        with self._db.begin() as conn:
            found = conn.execute(sa.select(runs.c.status, runs.c.station).where(this)
                                 .with_for_update()).first()
            if found is None:
                raise KeyError(run_id)
            status = self._own(run_id, found.station, found.status)
            check_transition(run_id, RunState(status), new)
            values = {k: _db_value(k, v) for k, v in {"status": new, **fields}.items()}
            conn.execute(sa.update(runs).where(this).values(values))
            record = conn.execute(sa.select(runs).where(this)).one()
        return _row(record._mapping)

    def delete(self, run_id: str) -> None:
        """Remove a run that has ended, with its files, before returning
        (:meth:`discard`, then the folder's removal outside the store's lock).

        Raises:
            KeyError: no such run.
            OtherStation: another station holds the run.
            TransitionError: the run is queued or running.
        """
        self.trash.remove(self.discard(run_id))

    def discard(self, run_id: str) -> Path | None:
        """Remove a run that has ended from the history; its folder is moved to the
        trash (one rename) and answered, for the caller to remove
        (``store.trash.remove``) once it holds no lock (None: it had no folder).

        The files go first: on a full disk the row's deletion fails, the trash is then
        removed at once (the room the database needs) and the deletion tried again; if
        the disk still has no room, the run stays listed without its files and the call
        raises. A deletion the history refuses for another reason (a server away) puts
        the folder back: the run stays whole.

        Raises:
            KeyError: no such run.
            OtherStation: another station holds the run.
            TransitionError: the run is queued or running.
        """
        this = runs.c.id == run_id
        with self._lock:
            with self._db.read() as conn:
                found = conn.execute(sa.select(runs.c.status, runs.c.station).where(this)).first()
            if found is None:
                raise KeyError(run_id)
            state = RunState(self._own(run_id, found.station, found.status))
            if state not in FINAL:
                raise TransitionError(f"scan {run_id} is {state.value}: abort it before deleting")
            moved = self.trash.put(self.run_dir(run_id), name=run_id)
            held = [moved] if moved is not None else []

            def forget() -> None:
                with self._db.begin() as conn:
                    conn.execute(sa.delete(runs).where(this))

            try:
                self.trash.write_or_free(held, forget)
            except BaseException:
                if held:  # not for lack of room (a server away): the run stays whole
                    self.trash.put_back(held[0], self.run_dir(run_id))
                raise
        return held[0] if held else None

    def announce_files_deleted(self, row: RunRow) -> None:
        """Tell the other stations of a PostgreSQL history that this station's run lost
        its heavy files (its row unchanged, so the trigger of revision 0004 says nothing);
        nothing on SQLite."""
        if not announces(self.engine):
            return
        change = RunChange(row.id, row.station, "files", row.status.value, row.status.value)
        with self._db.begin() as conn:
            announce(conn, change)

    def check_own(self, row: RunRow) -> None:
        """Raise OtherStation unless ``row`` is this station's run."""
        self._own(row.id, row.station, row.status.value)

    def _own(self, run_id: str, station: str, status: str) -> str:
        """``status``, when the run is this station's (OtherStation else)."""
        if station != self.station:
            raise OtherStation(f"scan {run_id} belongs to station {station!r}: only that "
                               f"station changes or deletes it (this is {self.station!r})")
        return status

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
