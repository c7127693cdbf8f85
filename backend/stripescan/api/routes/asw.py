"""``/api/asw``: ASW and centres of any stripe image file."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, File, HTTPException, Query, Request, UploadFile, status

from stripescan.api.deps import ModelDep, SettingsDep, TokenDep
from stripescan.api.responses import INVALID, MALFORMED, TOO_LARGE, UNAUTHORIZED, errors
from stripescan.imageio import Channel
from stripescan.schemas.config import AswPublic
from stripescan.stripe import WidthMethod

router = APIRouter(prefix="/api", tags=["asw"])


@router.post(
    "/asw",
    responses=errors({
        400: MALFORMED, 401: UNAUTHORIZED, 413: TOO_LARGE,
        422: f"not a usable image, or {INVALID}",
        503: "the BPNN model is missing, or another image is being measured (Retry-After)",
    }),
)
def measure_image(
    request: Request,
    file: Annotated[UploadFile, File(description="a stripe image: PNG, BMP, JPEG or TIFF")],
    settings: SettingsDep,
    _: TokenDep,
    model: ModelDep,
    method: WidthMethod = "bpnn",
    interval: Annotated[int, Query(ge=1, le=64)] = 1,
    channel: Channel = "red",
    vertical: bool = False,
) -> AswPublic:
    """Average stripe width (BPNN or Gaussian fits) and sub-pixel centres of an image."""
    data = file.file.read(settings.max_upload_bytes + 1)
    if len(data) > settings.max_upload_bytes:
        raise HTTPException(
            status_code=status.HTTP_413_CONTENT_TOO_LARGE,
            detail=f"file: larger than the {settings.max_upload_bytes} bytes accepted",
        )
    return request.app.state.measurer.measure(  # type: ignore[no-any-return]
        data, model=model, method=method, interval=interval, channel=channel, vertical=vertical
    )
