"""A run's kept frames: their list and each as a picture (the stripe preview's slider)."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response

from stripescan.api.deps import ManagerDep
from stripescan.api.responses import INVALID, Responses, errors
from stripescan.schemas.frames import KeptFramesPublic
from stripescan.service.frames import frame_picture, kept_frames
from stripescan.service.messages import PreviewMessage

router = APIRouter(prefix="/api/scans", tags=["scans"])

_READ: Responses = errors({404: "unknown scan, no frames kept, or no such frame",
                           422: INVALID})


@router.get("/{scan_id}/frames", responses=_READ)
def read_scan_frames(scan_id: str, manager: ManagerDep) -> KeptFramesPublic:
    """The frames the run kept (``keep_frames``, or an import), in recorded order."""
    return kept_frames(manager.store, scan_id)


@router.get("/{scan_id}/frames/{index}.png", response_class=Response,
            responses={200: {"content": {"image/png": {}}}, **_READ})
async def read_scan_frame_image(scan_id: str, index: int, manager: ManagerDep) -> Response:
    """One kept frame, shrunk as the live preview (PNG, grey levels)."""
    _, png = await run_in_threadpool(frame_picture, manager.store, scan_id, index,
                                     model=manager.model)
    return Response(content=png, media_type="image/png")


@router.get("/{scan_id}/frames/{index}", responses=_READ)
async def read_scan_frame(scan_id: str, index: int, manager: ManagerDep) -> PreviewMessage:
    """Size and centres (in the picture's pixels, with the run's settings) of
    ``frames/{index}.png``."""
    meta, _ = await run_in_threadpool(frame_picture, manager.store, scan_id, index,
                                      model=manager.model)
    return meta
