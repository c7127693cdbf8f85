"""``/api/scans/{id}/cross-section`` and ``/heightmap``: the profiler tools of a run."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query
from fastapi.responses import Response

from stripescan.api.deps import HeightMapsDep, ManagerDep, WorkDep
from stripescan.api.responses import INVALID, errors
from stripescan.schemas.profiler import CrossSectionPublic, HeightMapPublic
from stripescan.service import profiling

router = APIRouter(prefix="/api/scans", tags=["profiler"])


@router.get("/{scan_id}/cross-section", responses=errors({
    404: "unknown scan", 409: "no frame to show (queued, none yet, none kept)",
    422: INVALID}))
def read_cross_section(scan_id: str, manager: ManagerDep,
                       column: Annotated[int, Query(ge=0, le=100_000)]) -> CrossSectionPublic:
    """One column of the run's latest frame: gray against row, and the Gaussian fit and
    BPNN width of its stripe."""
    return profiling.cross_section(manager, scan_id, column)


@router.get("/{scan_id}/heightmap", response_model=HeightMapPublic, responses=errors({
    404: "unknown scan, or no cloud.ply yet", 409: "no points yet", 422: INVALID,
    429: "too many slow requests wait already (Retry-After)",
    503: "the workstation is shutting down"}))
async def read_heightmap(scan_id: str, manager: ManagerDep, work: WorkDep,
                         maps: HeightMapsDep,
                         cell_mm: Annotated[float | None, Query(ge=0.05, le=10.0)] = None,
                         ) -> Response:
    """The run's cloud on a grid (mean height per cell), with the part's nominal surface
    and the deviation from it (made once per run and cell, in the slow-work pool)."""
    data = await work.run(maps.json, manager, scan_id, cell_mm)
    return Response(data, media_type="application/json")
