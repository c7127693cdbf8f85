"""``/api/storage``: disk use and retention; ``DELETE /api/scans/{id}/files``: delete a
run's clouds, meshes and frames, keep its row and metrics."""

from __future__ import annotations

from fastapi import APIRouter

from stripescan.api.deps import ManagerDep, TokenDep
from stripescan.api.responses import (
    INVALID,
    MALFORMED,
    TOO_LARGE,
    UNAUTHORIZED,
    UNAVAILABLE,
    errors,
)
from stripescan.schemas.scans import ScanPublic
from stripescan.schemas.storage import RetentionUpdate, StoragePublic

router = APIRouter(tags=["storage"])


@router.get("/api/storage")
def read_storage(manager: ManagerDep) -> StoragePublic:
    """Disk use of the runs and of the whole data directory, free space, retention."""
    return manager.storage.usage()


@router.put(
    "/api/storage/retention",
    responses=errors({400: MALFORMED, 401: UNAUTHORIZED, 413: TOO_LARGE, 422: INVALID,
                      503: UNAVAILABLE}),
)
def update_retention(body: RetentionUpdate, manager: ManagerDep, _: TokenDep) -> StoragePublic:
    """Set the retention (null: no limit) and apply it at once; it applies again after
    every run that ends. The answer lists the runs it deleted."""
    manager.storage.set_retention(body)
    deleted = manager.apply_retention()
    return manager.storage.usage(deleted)


@router.delete(
    "/api/scans/{scan_id}/files",
    responses=errors({401: UNAUTHORIZED, 404: "unknown scan",
                      409: "the scan is queued or running", 503: UNAVAILABLE}),
)
def delete_scan_files(scan_id: str, manager: ManagerDep, _: TokenDep) -> ScanPublic:
    """Delete the run's clouds, meshes and kept frames (mesh.ply, cloud.ply, frames/);
    its row, metrics, report.json and frames.csv stay. Their download then answers 410."""
    return manager.delete_files(scan_id)
