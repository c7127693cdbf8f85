"""Inspection jobs in the workstation: kept in the store, scanned through the scan queue
(POST /api/scans' path) and measured when their run ends (docs/measure.md)."""

from __future__ import annotations

import csv
import io
import logging
from collections.abc import Callable
from typing import Any

from pydantic import ValidationError

from stripescan.measure import JobError, parse_job, read_cloud, run_job
from stripescan.schemas.jobs import (
    JobCreate,
    JobMeasurePublic,
    JobPublic,
    JobResultPublic,
    JobResultsPublic,
    JobRunPublic,
    JobsPublic,
    JobVerdictPublic,
    JobVerdictsPublic,
)
from stripescan.schemas.scans import ScanCreate, ScanPublic
from stripescan.service.errors import InvalidRequest, NotFound
from stripescan.store import JobRow, RunState, Store, is_run_id, new_run_id, utc_now

log = logging.getLogger(__name__)


def _public(row: JobRow) -> JobPublic:
    body = row.body
    return JobPublic(id=row.id, name=row.name, part=row.part, scan=body.get("scan", {}),
                     tools=body["tools"], created_at=row.created_at)


class JobService:
    """The jobs of one workstation.

    Args:
        store: the run store, which keeps the jobs and their results.
        queue_scan: queues a scan as POST /api/scans does (the scan manager's ``create``).
        check_part: raises NotFound for a part the workstation does not have.

    The manager tells the service when a run has ended (:meth:`after_run`); the
    service knows nothing else of it.
    """

    def __init__(self, store: Store, *, queue_scan: Callable[[ScanCreate], ScanPublic],
                 check_part: Callable[[str], object]) -> None:
        self.store = store
        self._queue_scan = queue_scan
        self._check_part = check_part

    def _scan_body(self, part: str, scan: dict[str, Any]) -> ScanCreate:
        try:
            return ScanCreate.model_validate({**scan, "part": part})
        except ValidationError as exc:
            first = exc.errors()[0]
            where = ".".join(str(p) for p in first["loc"])
            raise InvalidRequest(f"scan.{where}", first["msg"]) from None

    def create(self, body: JobCreate) -> JobPublic:
        """Keep a job: its tools' form and its scan settings checked (each tool's
        geometry is checked when it measures, so one bad tool errs alone)."""
        data = body.model_dump()
        try:
            parse_job(data)
        except JobError as exc:
            raise InvalidRequest("tools", str(exc).removeprefix("job.")) from None
        self._check_part(body.part)  # an unknown part is refused now
        self._scan_body(body.part, body.scan)
        return _public(self.store.jobs.save(new_run_id(), data, utc_now()))

    def list(self) -> JobsPublic:
        data = [_public(r) for r in self.store.jobs.list_jobs()]
        return JobsPublic(data=data, count=len(data))

    def verdicts(self) -> JobVerdictsPublic:
        """The newest runs started for jobs, each with its job's verdict."""
        data = [JobVerdictPublic(run_id=r, job_id=j, job=n, ok=ok, measured=m)
                for r, j, n, ok, m in self.store.jobs.verdicts()]
        return JobVerdictsPublic(data=data, count=len(data))

    def _row(self, job_id: str) -> JobRow:
        row = self.store.jobs.get(job_id) if is_run_id(job_id) else None
        if row is None:
            raise NotFound(f"job {job_id!r} not found")
        return row

    def read(self, job_id: str) -> JobPublic:
        return _public(self._row(job_id))

    def start_run(self, job_id: str) -> JobRunPublic:
        """Queue a scan with the job's settings; it is measured when it ends."""
        row = self._row(job_id)
        scan = self._queue_scan(self._scan_body(row.part, row.body.get("scan", {})))
        self.store.jobs.add_run(scan.id, row.id, utc_now())
        return JobRunPublic(job_id=row.id, scan=scan)

    def after_run(self, run_id: str) -> None:
        """Measure a job's run that has just ended (called in the scan worker)."""
        job_id = self.store.jobs.job_of(run_id)
        if job_id is None:
            return
        try:
            self.measure(run_id, job_id)
        except Exception:  # never take the worker down
            log.exception("measuring run %s for job %s failed", run_id, job_id)
            self.store.jobs.set_result(run_id, {"error": "measuring failed (see the log)",
                                                "tools": []}, None, utc_now())

    def measure(self, run_id: str, job_id: str) -> None:
        row = self._row(job_id)
        run = self.store.get(run_id)
        folder = self.store.file_path(run_id, "cloud.ply")
        if run is None or run.status is not RunState.FINISHED or folder is None:
            status = "gone" if run is None else run.status.value
            self.store.jobs.set_result(run_id, {"error": f"the run ended {status}: not measured",
                                                "tools": []}, None, utc_now())
            return
        result = run_job(parse_job(row.body), read_cloud(folder))
        self.store.jobs.set_result(run_id, result, bool(result["ok"]), utc_now())

    def measure_scan(self, scan_id: str, body: JobCreate) -> JobMeasurePublic:
        """A job's tools on a run's cloud now, nothing stored (drawing a tool)."""
        try:
            job = parse_job(body.model_dump())
        except JobError as exc:
            raise InvalidRequest("tools", str(exc).removeprefix("job.")) from None
        path = self.store.file_path(scan_id, "cloud.ply") if is_run_id(scan_id) else None
        if path is None:
            raise NotFound(f"scan {scan_id!r} not found, or it has no cloud.ply yet")
        result = run_job(job, read_cloud(path), drawing=True)
        return JobMeasurePublic(job=result["job"], ok=result["ok"], tools=result["tools"])

    def results(self, job_id: str) -> JobResultsPublic:
        self._row(job_id)
        data = []
        for jr in self.store.jobs.runs(job_id):
            run = self.store.get(jr.run_id)
            result = jr.result or {}
            data.append(JobResultPublic(
                run_id=jr.run_id, status=run.status.value if run else "deleted",
                created_at=jr.created_at, measured_at=jr.measured_at, ok=jr.ok,
                error=result.get("error"), tools=result.get("tools", [])))
        return JobResultsPublic(data=data, count=len(data))

    def results_csv(self, job_id: str) -> str:
        """One row per run, one column per tool value (``tool.value``), in the job's tool
        order; a tool's ``tool.ok`` (1, 0 or empty) and the run's ``ok``."""
        row = self._row(job_id)
        results = self.results(job_id).data
        columns: list[str] = []
        for tool in row.body["tools"]:
            seen = [k for r in results for t in r.tools if t.name == tool["name"]
                    for k in t.values]
            columns += [f"{tool['name']}.{k}" for k in dict.fromkeys(seen)]
            columns.append(f"{tool['name']}.ok")
        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(["run_id", "status", "measured_at", "ok", *columns])
        for r in results:
            cells: dict[str, Any] = {}
            for t in r.tools:
                cells.update({f"{t.name}.{k}": f"{v:.6f}" for k, v in t.values.items()})
                cells[f"{t.name}.ok"] = "" if t.ok is None else int(t.ok)
            writer.writerow([r.run_id, r.status, r.measured_at.isoformat() if r.measured_at
                             else "", "" if r.ok is None else int(r.ok),
                             *(cells.get(c, "") for c in columns)])
        return out.getvalue()
