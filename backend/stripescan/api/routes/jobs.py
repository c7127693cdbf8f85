"""``/api/jobs``: inspection jobs (docs/measure.md): kept, listed, scanned and measured,
their results as JSON and CSV."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Annotated, Literal

from fastapi import APIRouter, Path, Query, status
from fastapi.responses import Response

from stripescan.api.deps import HeightMapsDep, ManagerDep, TokenDep, WorkDep
from stripescan.api.responses import INVALID, MALFORMED, UNAUTHORIZED, UNAVAILABLE, errors
from stripescan.schemas.jobs import (
    JobCreate,
    JobMeasurePublic,
    JobPublic,
    JobResultsPublic,
    JobRunPublic,
    JobsPublic,
    JobVerdictsPublic,
)
from stripescan.service.heightmaps import heightmap_file

router = APIRouter(tags=["jobs"])
GRID_TYPES: Mapping[str, str] = MappingProxyType({"tiff": "image/tiff", "csv": "text/csv"})

JobId = Annotated[str, Path(description="uuid4 hex")]
_ONE = errors({404: "unknown job", 422: INVALID})


@router.get("/api/jobs", responses=errors({422: INVALID}))
def read_jobs(manager: ManagerDep) -> JobsPublic:
    """Every job, oldest first."""
    return manager.jobs.list()


@router.post("/api/jobs", status_code=status.HTTP_201_CREATED,
             responses=errors({400: MALFORMED, 401: UNAUTHORIZED, 404: "unknown part", 422: INVALID}))
def create_job(body: JobCreate, manager: ManagerDep, _: TokenDep) -> JobPublic:
    """Keep a job (a job file's JSON)."""
    return manager.jobs.create(body)


@router.get("/api/jobs/verdicts")
def read_job_verdicts(manager: ManagerDep) -> JobVerdictsPublic:
    """The newest runs started for jobs (1000 at most), each with its job's OK/NG."""
    return manager.jobs.verdicts()


@router.get("/api/jobs/{job_id}", responses=_ONE)
def read_job(job_id: JobId, manager: ManagerDep) -> JobPublic:
    return manager.jobs.read(job_id)


@router.post("/api/jobs/{job_id}/runs", status_code=status.HTTP_202_ACCEPTED,
             responses=errors({401: UNAUTHORIZED, 404: "unknown job", 422: INVALID,
                               503: UNAVAILABLE}))
def create_job_run(job_id: JobId, manager: ManagerDep, _: TokenDep) -> JobRunPublic:
    """Scan with the job's settings (through the scan queue); measured when it ends."""
    return manager.jobs.start_run(job_id)


@router.get("/api/jobs/{job_id}/results", responses=_ONE)
def read_job_results(job_id: JobId, manager: ManagerDep) -> JobResultsPublic:
    """The job's runs, oldest first, each with its tools' results once measured."""
    return manager.jobs.results(job_id)


@router.get("/api/jobs/{job_id}/results.csv", response_class=Response,
            responses={**_ONE, 200: {"content": {"text/csv": {}}}})
def read_job_results_csv(job_id: JobId, manager: ManagerDep) -> Response:
    """One row per run, one column per tool value."""
    return Response(manager.jobs.results_csv(job_id), media_type="text/csv",
                    headers={"Content-Disposition": 'attachment; filename="results.csv"'})


@router.post("/api/scans/{scan_id}/measure",
             responses=errors({400: MALFORMED, 401: UNAUTHORIZED,
                               404: "unknown scan, or no cloud.ply yet", 422: INVALID}))
def measure_scan(scan_id: Annotated[str, Path(description="uuid4 hex")], body: JobCreate,
                 manager: ManagerDep, _: TokenDep) -> JobMeasurePublic:
    """A job's tools on the run's cloud, at once; nothing is stored."""
    return manager.jobs.measure_scan(scan_id, body)


@router.get("/api/scans/{scan_id}/heightmap.{fmt}", response_class=Response,
            responses={**errors({404: "unknown scan, or no cloud.ply yet", 409: "no points yet",
                                 422: INVALID,
                                 429: "too many slow requests wait already (Retry-After)",
                                 503: "the workstation is shutting down"}),
                       200: {"content": {"image/tiff": {}, "text/csv": {}}}})
async def read_heightmap_file(scan_id: Annotated[str, Path(description="uuid4 hex")],
                              fmt: Annotated[Literal["tiff", "csv"],
                                             Path(description="tiff or csv")],
                              manager: ManagerDep, work: WorkDep, maps: HeightMapsDep,
                              cell_mm: Annotated[float | None, Query(ge=0.05, le=10.0)] = None,
                              ) -> Response:
    """The run's height map as a 32-bit float TIFF (NaN: no point) or a CSV grid, made
    in the slow-work pool as the JSON height map is (bounded, 429 beyond it)."""
    body = await work.run(heightmap_file, maps, manager, scan_id, fmt, cell_mm)
    return Response(body, media_type=GRID_TYPES[fmt], headers={
        "Content-Disposition": f'attachment; filename="heightmap.{fmt}"'})
