"""The picture of a run's last frame (issue 15): ``preview.png`` and its meta."""

from __future__ import annotations

import json

from fastapi import APIRouter
from fastapi.responses import FileResponse

from stripescan.api.deps import ManagerDep
from stripescan.api.responses import INVALID, Responses, errors
from stripescan.schemas.runs import PREVIEW_FILE, PREVIEW_META_FILE
from stripescan.service.last_preview import stored_preview
from stripescan.service.messages import PreviewMessage

router = APIRouter(prefix="/api/scans", tags=["scans"])

_READ: Responses = errors({404: "unknown scan, or no picture of its last frame", 422: INVALID})


@router.get("/{scan_id}/preview.png", response_class=FileResponse,
            responses={200: {"content": {"image/png": {}}}, **_READ})
def read_scan_preview_image(scan_id: str, manager: ManagerDep) -> FileResponse:
    """The run's last frame, shrunk as the live preview (PNG, grey levels), kept when the
    run ended."""
    return FileResponse(stored_preview(manager.store, scan_id, PREVIEW_FILE),
                        media_type="image/png")


@router.get("/{scan_id}/preview", responses=_READ)
def read_scan_preview(scan_id: str, manager: ManagerDep) -> PreviewMessage:
    """The frame index, size and centres (in the picture's pixels) of ``preview.png``."""
    path = stored_preview(manager.store, scan_id, PREVIEW_META_FILE)
    return PreviewMessage.model_validate(json.loads(path.read_text()))
