"""``/api/scans``: start, list, read, abort and delete runs; their files and traces."""

from __future__ import annotations

import os
from collections.abc import Iterator
from types import MappingProxyType
from typing import Annotated, BinaryIO

from fastapi import APIRouter, Query, status
from fastapi.responses import Response, StreamingResponse

from stripescan.api.deps import ExportsDep, ManagerDep, TokenDep
from stripescan.api.responses import (
    INVALID,
    MALFORMED,
    TOO_LARGE,
    UNAUTHORIZED,
    UNAVAILABLE,
    Responses,
    errors,
)
from stripescan.recording.records import Mode
from stripescan.schemas.scans import (
    ReprocessCreate,
    ScanCreate,
    ScanPublic,
    ScansPublic,
    TracePublic,
)
from stripescan.service.errors import NotFound
from stripescan.store import FINAL, RunState

router = APIRouter(prefix="/api/scans", tags=["scans"])

_READ: Responses = errors({404: "unknown scan", 422: INVALID})
_ACT: Responses = errors({
    401: UNAUTHORIZED, 404: "unknown scan", 409: "the scan's state forbids it", 422: INVALID,
    503: UNAVAILABLE,
})

MAX_OFFSET = 2**31 - 1
"""Largest page offset (SQLite takes 64-bit integers; a larger one would be a 500)."""

MEDIA_TYPES = MappingProxyType({
    "cloud.ply": "application/octet-stream",
    "mesh.ply": "application/octet-stream",
    "report.json": "application/json",
    "frames.csv": "text/csv",
})


@router.post(
    "",
    status_code=status.HTTP_202_ACCEPTED,
    responses=errors({
        400: MALFORMED, 401: UNAUTHORIZED, 404: "unknown part", 413: TOO_LARGE, 422: INVALID,
        503: UNAVAILABLE,
    }),
)
def create_scan(body: ScanCreate, manager: ManagerDep, _: TokenDep) -> ScanPublic:
    """Queue a scan; it runs as soon as the rig is free (FIFO, one at a time)."""
    return manager.create(body)


@router.get("", responses=errors({422: INVALID}))
def read_scans(
    manager: ManagerDep,
    part: str | None = None,
    status: RunState | None = None,
    mode: Mode | None = None,
    comparison_id: str | None = None,
    station: Annotated[str | None, Query(max_length=200, description=(
        "only the runs of this station (a shared history lists every station's)"))] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 100,
    offset: Annotated[int, Query(ge=0, le=MAX_OFFSET)] = 0,
) -> ScansPublic:
    """Runs, newest first."""
    return manager.list_scans(
        part=part, status=status, mode=mode, comparison_id=comparison_id, station=station,
        limit=limit, offset=offset,
    )


@router.get("/{scan_id}", responses=_READ)
def read_scan(scan_id: str, manager: ManagerDep) -> ScanPublic:
    return manager.read(scan_id)


@router.post(
    "/{scan_id}/abort",
    status_code=status.HTTP_202_ACCEPTED,
    responses=_ACT,
)
def abort_scan(scan_id: str, manager: ManagerDep, _: TokenDep) -> ScanPublic:
    """Abort a queued run at once, or a running one after its current frame."""
    return manager.abort(scan_id)


@router.post(
    "/{scan_id}/reprocess",
    status_code=status.HTTP_202_ACCEPTED,
    responses=errors({
        400: MALFORMED, 401: UNAUTHORIZED, 404: "unknown scan",
        409: "the scan has not ended or kept no frames", 413: TOO_LARGE, 422: INVALID,
        503: UNAVAILABLE,
    }),
)
def reprocess_scan(scan_id: str, body: ReprocessCreate, manager: ManagerDep,
                   _: TokenDep) -> ScanPublic:
    """Queue a new run that replays this run's kept frames with other processing settings;
    its config names the source (``reprocess.source_id``)."""
    return manager.reprocess(scan_id, body)


@router.delete(
    "/{scan_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    response_class=Response,
    responses=_ACT,
)
def delete_scan(scan_id: str, manager: ManagerDep, _: TokenDep) -> Response:
    manager.delete(scan_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get("/{scan_id}/trace", responses=_READ)
def read_scan_trace(scan_id: str, manager: ManagerDep) -> TracePublic:
    """Every frame's record so far."""
    return TracePublic(frames=manager.trace(scan_id))


@router.get(
    "/{scan_id}/files/{name}",
    response_class=Response,
    responses={
        200: {"content": {t: {} for t in sorted(set(MEDIA_TYPES.values()))}},
        **_READ,
    },
)
def read_scan_file(scan_id: str, name: str, manager: ManagerDep) -> Response:
    """One of the run's files; a running scan's partial ones as they are now."""
    row, path = manager.file(scan_id, name)
    media_type = MEDIA_TYPES[name]
    filename = f"{scan_id[:8]}-{name}"
    # Opened before the answer starts: a DELETE racing this GET either comes first (a
    # clean 404) or the open file is sent whole (its data stays until it is closed).
    try:
        file = path.open("rb")
    except FileNotFoundError:
        raise NotFound(f"scan {scan_id} has no file {name!r} (it was deleted)") from None
    disposition = {"Content-Disposition": f'attachment; filename="{filename}"'}
    if row.status in FINAL:
        size = os.fstat(file.fileno()).st_size
        return StreamingResponse(_chunks(file), media_type=media_type,
                                 headers={**disposition, "Content-Length": str(size)})
    # Still being written: one read of the file as it is now (cloud.ply is replaced
    # atomically; frames.csv grows, so its unfinished last line is cut).
    with file:
        data = file.read()
    if name == "frames.csv" and not data.endswith(b"\n"):
        data = data[: data.rfind(b"\n") + 1]
    return Response(content=data, media_type=media_type, headers=disposition)


def _chunks(file: BinaryIO, size: int = 256 * 1024) -> Iterator[bytes]:
    """The open file's bytes, then it is closed (also when the client goes away)."""
    with file:
        while chunk := file.read(size):
            yield chunk


EXPORTS = MappingProxyType({"mesh.stl": ("mesh.ply", "model/stl"), "cloud.csv": ("cloud.ply", "text/csv")})
"""Exports made on request from the run's PLY files: name -> (source file, media type)."""


@router.get(
    "/{scan_id}/export/{name}",
    response_class=Response,
    responses={200: {"content": {t: {} for _, t in sorted(EXPORTS.values())}}, **_READ},
)
def export_scan_file(scan_id: str, name: str, manager: ManagerDep,
                     exports: ExportsDep) -> Response:
    """The run's mesh as binary STL (``mesh.stl``) or its cloud as CSV (``cloud.csv``),
    in mm, made from mesh.ply / cloud.ply (units in the STL header and the CSV's first
    line)."""
    if name not in EXPORTS:
        raise NotFound(f"no export {name!r}: one of {', '.join(sorted(EXPORTS))}")
    source, media_type = EXPORTS[name]
    body = exports.export(manager, scan_id, source, name)
    disposition = {"Content-Disposition": f'attachment; filename="{scan_id[:8]}-{name}"'}
    return StreamingResponse(body, media_type=media_type, headers=disposition)
