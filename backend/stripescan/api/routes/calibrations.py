"""``/api/calibrations``: make, list, read, draw, activate and delete calibrations."""

from __future__ import annotations

from functools import partial
from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.responses import Response
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import UploadFile

from stripescan.api.deps import ManagerDep, SettingsDep, TokenDep, WorkDep
from stripescan.api.responses import INVALID, MALFORMED, TOO_LARGE, UNAUTHORIZED, errors
from stripescan.schemas.calibrations import (
    UPLOAD_BODY,
    CalibrationCreate,
    CalibrationPublic,
    CalibrationsPublic,
)
from stripescan.service import calibrating
from stripescan.service.calibrations import RIG
from stripescan.service.errors import InvalidRequest

router = APIRouter(prefix="/api/calibrations", tags=["calibrations"])

CalibrationId = Annotated[str, Path(description="uuid4 hex")]
MAX_FILES = 200
UNSUPPORTED = ("Content-Type must be application/json (a simulated capture) or "
               "multipart/form-data (a manifest and its images)")


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    openapi_extra={"requestBody": UPLOAD_BODY},
    responses=errors({
        400: MALFORMED, 401: UNAUTHORIZED, 409: "the rig has no simulated camera",
        413: TOO_LARGE, 415: "neither JSON nor multipart",
        422: "a bad manifest or image, or a calibration refused: detail says why",
        503: "another calibration is being made (Retry-After)",
    }),
)
async def create_calibration(request: Request, settings: SettingsDep, manager: ManagerDep,
                             work: WorkDep, _: TokenDep) -> CalibrationPublic:
    """Calibrate from uploaded images (multipart: ``manifest`` and ``images``) or, on the
    simulated rig, from targets it renders (JSON ``{"simulated": {...}}``); nothing is
    kept when the calibration is refused."""
    store = manager.calibrations
    kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if kind == "application/json":
        try:
            body = CalibrationCreate.model_validate_json(await request.body())
        except ValidationError as exc:
            raise RequestValidationError(
                [{**e, "loc": ("body", *e["loc"])} for e in exc.errors()]) from None
        sim = body.simulated
        cal_id = await run_in_threadpool(  # a job of the queue: never beside a scan
            manager.queue.run_job, partial(
                calibrating.make_simulated, store, rig=settings.rig, seed=sim.seed,
                board_views=sim.board_views, laser_views=sim.laser_views))
    elif kind == "multipart/form-data":
        async with request.form(max_files=MAX_FILES, max_fields=MAX_FILES) as form:
            manifest = form.get("manifest")
            if manifest is None:
                raise InvalidRequest("manifest", "missing: send the manifest JSON as the "
                                     "'manifest' part")
            images = [(f.filename or "", f.file) for f in form.getlist("images")
                      if isinstance(f, UploadFile)]
            source = manifest.file if isinstance(manifest, UploadFile) else _Text(manifest)
            cal_id = await work.run(
                calibrating.make_uploaded, store, source, images,  # type: ignore[arg-type]
                max_image_bytes=settings.max_upload_bytes)
    else:
        raise HTTPException(status_code=status.HTTP_415_UNSUPPORTED_MEDIA_TYPE,
                            detail=UNSUPPORTED)
    return CalibrationPublic.model_validate(calibrating.detail(store, cal_id))


class _Text:
    """A form field's text, readable like an uploaded file."""

    def __init__(self, text: str) -> None:
        self._data = text.encode()

    def read(self, size: int = -1) -> bytes:
        data, self._data = (self._data, b"") if size < 0 else (self._data[:size],
                                                                 self._data[size:])
        return data


@router.get("", responses=errors({422: INVALID}))
def read_calibrations(manager: ManagerDep) -> CalibrationsPublic:
    """Calibrations, newest first (this station's, then the other stations' of a shared
    history: read-only here), and the one the next scan uses."""
    store = manager.calibrations
    data = [calibrating.summary(store, i) for i in store.ids()] + store.others()
    active = store.active_id
    return CalibrationsPublic.model_validate({
        "data": data, "count": len(data), "station": manager.store.station,
        "active": store.ref(active) if active is not None else None})


@router.get("/{calibration_id}", responses=errors({404: "unknown calibration", 422: INVALID}))
def read_calibration(calibration_id: CalibrationId, manager: ManagerDep) -> CalibrationPublic:
    return CalibrationPublic.model_validate(calibrating.detail(manager.calibrations,
                                                               calibration_id))


@router.get(
    "/{calibration_id}/views/{index}.png",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}},
               **errors({404: "unknown calibration or view", 422: INVALID})},
)
def read_calibration_view(calibration_id: CalibrationId, index: int,
                          manager: ManagerDep) -> Response:
    """A view's image with its detected corners and, for a laser view, its stripe centres."""
    data = calibrating.view_png(manager.calibrations, calibration_id, index)
    return Response(content=data, media_type="image/png")


_ACT = errors({401: UNAUTHORIZED, 404: "unknown calibration",
               409: "a camera-only calibration, the active one, or one in use", 422: INVALID})


@router.post("/{calibration_id}/activate", responses=_ACT)
def activate_calibration(calibration_id: Annotated[str, Path(
        description=f"uuid4 hex, or {RIG!r}: the rig's own calibration")],
        manager: ManagerDep, _: TokenDep) -> CalibrationsPublic:
    """Make it the calibration new scans use by default (``rig``: the rig's own)."""
    manager.calibrations.activate(None if calibration_id == RIG else calibration_id)
    return read_calibrations(manager)


@router.delete("/{calibration_id}", status_code=status.HTTP_204_NO_CONTENT,
               response_class=Response, responses=_ACT)
def delete_calibration(calibration_id: CalibrationId, manager: ManagerDep,
                       _: TokenDep) -> Response:
    """Delete a calibration with its images (not the active one, nor one a queued or
    running scan uses: 409)."""
    manager.delete_calibration(calibration_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
