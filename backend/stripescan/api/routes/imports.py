"""``/api/imports``: another scanner's recording (a zip) imported as a finished run."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, File, Form, UploadFile, status
from fastapi.concurrency import run_in_threadpool

from stripescan.api.deps import ManagerDep, TokenDep
from stripescan.api.responses import MALFORMED, UNAUTHORIZED, errors
from stripescan.schemas.scans import ScanPublic
from stripescan.service.imports import ImportUpload, import_upload

router = APIRouter(prefix="/api/imports", tags=["imports"])


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    responses=errors({
        400: MALFORMED, 401: UNAUTHORIZED,
        413: "the request body is larger than max_import_bytes",
        422: "a zip refused (its limits, an unsafe member, no frames, no configuration) or a "
             "recording the format refuses (no calibration, frames the camera matrix does "
             "not fit, mixed sizes, a corrupt JPEG): detail says what is wrong",
        503: "another import is running (Retry-After), or the workstation cannot write",
    }),
)
async def create_import(
    manager: ManagerDep, _: TokenDep,
    file: Annotated[UploadFile, File(description="a zip of the recording's frames and its "
                                     "configuration (FabScanPi: the laser frames "
                                     "<prefix>_NNN.jpg and fabscan.config.json)")],
    format: Annotated[Literal["fabscan"], Form(description="the recording's format")] = "fabscan",
) -> ScanPublic:
    """Import a recorded turn: checked, processed (cloud.ply, mesh.ply, report.json,
    frames.csv, its frames kept) and stored as a finished run named
    ``imported: <folder>``, answered when done (a few seconds for 20 frames)."""
    upload = ImportUpload(file=file.file, file_name=file.filename or "", format=format)
    row = await run_in_threadpool(import_upload, upload, store=manager.store,
                                  busy=manager.importing)
    return manager.imported(row)  # the runs feed tells every page
