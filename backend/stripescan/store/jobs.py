"""Inspection jobs and their results, in the run database's ``jobs`` and ``job_runs``
tables.

A job is kept as the JSON of its file (name, part, scan settings, tools); each run
started for a job has a row in ``job_runs`` (its job, and once it has been measured
the measurement as JSON with its overall verdict). Ids are uuid4 hex, like the runs'.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime
from typing import Any

import sqlalchemy as sa

from stripescan.store.engine import Database
from stripescan.store.tables import job_runs, jobs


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


def _job(row: Mapping[Any, Any]) -> JobRow:
    return JobRow(id=row["id"], name=row["name"], part=row["part"], body=json.loads(row["body"]),
                  created_at=datetime.fromisoformat(row["created_at"]))


def _run(row: Mapping[Any, Any]) -> JobRun:
    return JobRun(run_id=row["run_id"], job_id=row["job_id"],
                  created_at=datetime.fromisoformat(row["created_at"]),
                  measured_at=None if row["measured_at"] is None
                  else datetime.fromisoformat(row["measured_at"]),
                  ok=None if row["ok"] is None else bool(row["ok"]),
                  result=None if row["result"] is None else json.loads(row["result"]))


class JobBook:
    """The jobs of one run database (it shares the store's engine and lock)."""

    def __init__(self, db: Database) -> None:
        self._db = db

    def save(self, job_id: str, body: dict[str, Any], now: datetime) -> JobRow:
        with self._db.begin() as conn:
            conn.execute(sa.insert(jobs).values(id=job_id, name=body["name"], part=body["part"],
                                                body=json.dumps(body),
                                                created_at=now.isoformat()))
        found = self.get(job_id)
        assert found is not None
        return found

    def get(self, job_id: str) -> JobRow | None:
        with self._db.read() as conn:
            row = conn.execute(sa.select(jobs).where(jobs.c.id == job_id)).first()
        return None if row is None else _job(row._mapping)

    def list_jobs(self) -> list[JobRow]:
        """Every job, oldest first."""
        with self._db.read() as conn:
            rows = conn.execute(sa.select(jobs).order_by(jobs.c.created_at, jobs.c.id)).all()
        return [_job(r._mapping) for r in rows]

    def add_run(self, run_id: str, job_id: str, now: datetime) -> None:
        with self._db.begin() as conn:
            conn.execute(sa.insert(job_runs).values(run_id=run_id, job_id=job_id,
                                                    created_at=now.isoformat()))

    def job_of(self, run_id: str) -> str | None:
        """The job a run was started for (None: none)."""
        with self._db.read() as conn:
            job_id = conn.execute(sa.select(job_runs.c.job_id)
                                  .where(job_runs.c.run_id == run_id)).scalar()
        return None if job_id is None else str(job_id)

    def set_result(self, run_id: str, result: dict[str, Any], ok: bool | None,
                   now: datetime) -> None:
        with self._db.begin() as conn:
            conn.execute(sa.update(job_runs).where(job_runs.c.run_id == run_id).values(
                result=json.dumps(result), ok=None if ok is None else int(ok),
                measured_at=now.isoformat()))

    def runs(self, job_id: str) -> list[JobRun]:
        """The job's runs, oldest first."""
        with self._db.read() as conn:
            rows = conn.execute(sa.select(job_runs).where(job_runs.c.job_id == job_id)
                                .order_by(job_runs.c.created_at, job_runs.c.run_id)).all()
        return [_run(r._mapping) for r in rows]

    def run(self, run_id: str) -> JobRun | None:
        with self._db.read() as conn:
            row = conn.execute(sa.select(job_runs).where(job_runs.c.run_id == run_id)).first()
        return None if row is None else _run(row._mapping)

    def verdicts(self, limit: int = 1000) -> list[tuple[str, str, str, bool | None, bool]]:
        """(run id, job id, job name, ok, measured) of the newest job runs."""
        r, j = job_runs, jobs
        query = (sa.select(r.c.run_id, r.c.job_id, j.c.name, r.c.ok, r.c.measured_at)
                 .join_from(r, j, j.c.id == r.c.job_id)
                 .order_by(r.c.created_at.desc()).limit(limit))
        with self._db.read() as conn:
            rows = conn.execute(query).all()
        return [(x.run_id, x.job_id, x.name, None if x.ok is None else bool(x.ok),
                 x.measured_at is not None) for x in rows]
