"""Inspection jobs and their results, in the run database's ``jobs`` and ``job_runs``
tables.

A job is kept as the JSON of its file (name, part, scan settings, tools); each run
started for a job has a row in ``job_runs`` (its job, and once it has been measured
the measurement as JSON with its overall verdict). Ids are uuid4 hex, like the runs'.
"""

from __future__ import annotations

import json
import sqlite3
import threading
from dataclasses import dataclass
from datetime import datetime
from typing import Any

SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    id          TEXT PRIMARY KEY,
    name        TEXT NOT NULL,
    part        TEXT NOT NULL,
    body        TEXT NOT NULL,
    created_at  TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS job_runs (
    run_id      TEXT PRIMARY KEY,
    job_id      TEXT NOT NULL,
    created_at  TEXT NOT NULL,
    measured_at TEXT,
    ok          INTEGER,
    result      TEXT
);
CREATE INDEX IF NOT EXISTS job_runs_job ON job_runs (job_id, created_at);
"""


@dataclass(frozen=True)
class JobRow:
    """A stored job: ``body`` is the job file's JSON (name, part, scan, tools)."""

    id: str
    name: str
    part: str
    body: dict[str, Any]
    created_at: datetime


@dataclass(frozen=True)
class JobRun:
    """A run started for a job; ``result`` (and ``ok``) once it has been measured."""

    run_id: str
    job_id: str
    created_at: datetime
    measured_at: datetime | None
    ok: bool | None
    result: dict[str, Any] | None


def _job(row: sqlite3.Row) -> JobRow:
    return JobRow(id=row["id"], name=row["name"], part=row["part"], body=json.loads(row["body"]),
                  created_at=datetime.fromisoformat(row["created_at"]))


def _run(row: sqlite3.Row) -> JobRun:
    return JobRun(run_id=row["run_id"], job_id=row["job_id"],
                  created_at=datetime.fromisoformat(row["created_at"]),
                  measured_at=None if row["measured_at"] is None
                  else datetime.fromisoformat(row["measured_at"]),
                  ok=None if row["ok"] is None else bool(row["ok"]),
                  result=None if row["result"] is None else json.loads(row["result"]))


class JobBook:
    """The jobs of one run database (it shares the store's connection and lock)."""

    def __init__(self, db: sqlite3.Connection, lock: threading.RLock) -> None:
        self._db = db
        self._lock = lock
        with self._lock:
            self._db.executescript(SCHEMA)

    def save(self, job_id: str, body: dict[str, Any], now: datetime) -> JobRow:
        with self._lock:
            self._db.execute("INSERT INTO jobs (id, name, part, body, created_at) "
                             "VALUES (?, ?, ?, ?, ?)",
                             (job_id, body["name"], body["part"], json.dumps(body),
                              now.isoformat()))
        found = self.get(job_id)
        assert found is not None
        return found

    def get(self, job_id: str) -> JobRow | None:
        with self._lock:
            row = self._db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return None if row is None else _job(row)

    def list_jobs(self) -> list[JobRow]:
        """Every job, oldest first."""
        with self._lock:
            rows = self._db.execute("SELECT * FROM jobs ORDER BY created_at, id").fetchall()
        return [_job(r) for r in rows]

    def add_run(self, run_id: str, job_id: str, now: datetime) -> None:
        with self._lock:
            self._db.execute("INSERT INTO job_runs (run_id, job_id, created_at) VALUES (?, ?, ?)",
                             (run_id, job_id, now.isoformat()))

    def job_of(self, run_id: str) -> str | None:
        """The job a run was started for (None: none)."""
        with self._lock:
            row = self._db.execute("SELECT job_id FROM job_runs WHERE run_id = ?",
                                   (run_id,)).fetchone()
        return None if row is None else str(row["job_id"])

    def set_result(self, run_id: str, result: dict[str, Any], ok: bool | None,
                   now: datetime) -> None:
        with self._lock:
            self._db.execute("UPDATE job_runs SET result = ?, ok = ?, measured_at = ? "
                             "WHERE run_id = ?",
                             (json.dumps(result), None if ok is None else int(ok),
                              now.isoformat(), run_id))

    def runs(self, job_id: str) -> list[JobRun]:
        """The job's runs, oldest first."""
        with self._lock:
            rows = self._db.execute("SELECT * FROM job_runs WHERE job_id = ? "
                                    "ORDER BY created_at, run_id", (job_id,)).fetchall()
        return [_run(r) for r in rows]

    def run(self, run_id: str) -> JobRun | None:
        with self._lock:
            row = self._db.execute("SELECT * FROM job_runs WHERE run_id = ?",
                                   (run_id,)).fetchone()
        return None if row is None else _run(row)

    def verdicts(self, limit: int = 1000) -> list[tuple[str, str, str, bool | None, bool]]:
        """(run id, job id, job name, ok, measured) of the newest job runs."""
        with self._lock:
            rows = self._db.execute(
                "SELECT r.run_id, r.job_id, j.name, r.ok, r.measured_at FROM job_runs r "
                "JOIN jobs j ON j.id = r.job_id ORDER BY r.created_at DESC LIMIT ?",
                (limit,)).fetchall()
        return [(r["run_id"], r["job_id"], r["name"], None if r["ok"] is None else bool(r["ok"]),
                 r["measured_at"] is not None) for r in rows]
