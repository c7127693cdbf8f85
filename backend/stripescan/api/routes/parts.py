"""``/api/parts``: the parts of ``Settings.parts_dir`` and the operator's own, their
pictures; own parts are added (an STL or a height map) and deleted here."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, File, Form, UploadFile, status
from fastapi.responses import Response

from stripescan.api.deps import ManagerDep, OwnPartsDep, PartsDep, SettingsDep, TokenDep, WorkDep
from stripescan.api.responses import INVALID, MALFORMED, TOO_LARGE, UNAUTHORIZED, Responses, errors
from stripescan.parts import PRESETS
from stripescan.parts.upload import PartSpec
from stripescan.schemas.common import PART_NAME_PATTERN
from stripescan.schemas.parts import PartPublic, PartsPublic
from stripescan.service import catalog, ownparts
from stripescan.service.errors import InvalidRequest

router = APIRouter(prefix="/api/parts", tags=["parts"])

_NOT_FOUND: Responses = errors({404: "unknown part", 422: INVALID})


@router.get("")
def read_parts(settings: SettingsDep, parts: PartsDep) -> PartsPublic:
    return parts.read_parts(own_dir=settings.own_parts_dir)


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    responses=errors({
        400: MALFORMED, 401: UNAUTHORIZED, 409: "a part of that name exists",
        413: TOO_LARGE,
        422: "a bad file (empty, not an STL or height map, too many triangles, too large "
             "for the sensor), name, material, pitch or range: detail says what is wrong",
    }),
)
async def create_part(
    settings: SettingsDep, own: OwnPartsDep, work: WorkDep, _: TokenDep,
    file: Annotated[UploadFile, File(description="binary or ASCII STL (mm), or a height map: "
                                     "a gray 8/16-bit PNG or a 2-D .npy of heights in mm")],
    name: Annotated[str, Form(pattern=PART_NAME_PATTERN, description="the new part's name")],
    material: Annotated[str, Form(description=f"a preset: {', '.join(sorted(PRESETS))}")],
    pitch_mm: Annotated[float | None, Form(
        gt=0, description="grid pitch, mm: a height map's pixel pitch (required), an STL's "
        "rasterisation grid (default 0.2)")] = None,
    height_mm: Annotated[float | None, Form(
        gt=0, description="a PNG height map's full-scale height, mm")] = None,
    start_mm: Annotated[float | None, Form(ge=0, description="scan range start, mm "
                                           "(default 0)")] = None,
    stop_mm: Annotated[float | None, Form(ge=0, description="scan range stop, mm "
                                          "(default: the part's length)")] = None,
    step_mm: Annotated[float, Form(ge=0.005, le=10.0, description="profile step, mm")] = 0.2,
    description: Annotated[str, Form(max_length=500)] = "",
) -> PartPublic:
    """Add an own part from an STL or a height map and a material preset; it is listed
    (``user``: true), scanned and compared like a sample part."""
    file_name = file.filename or ""
    heightmap = ownparts.is_heightmap(file_name)
    if pitch_mm is None and heightmap:
        raise InvalidRequest("pitch_mm", "a height map needs its pixel pitch, mm")
    if (start_mm is None) != (stop_mm is None):
        raise InvalidRequest("start_mm", "give both start_mm and stop_mm, or neither")
    scan_range = None if start_mm is None or stop_mm is None else (start_mm, stop_mm)
    spec = PartSpec(name=name, material=material, cell_mm=pitch_mm or 0.2,
                    scan_range_mm=scan_range, step_mm=step_mm,
                    description=description or f"own part from {file_name or 'an upload'}")
    upload = ownparts.Upload(file_name=file_name, data=await file.read(), spec=spec,
                             height_mm=height_mm)
    part = await work.run(own.add, upload, stop=work.stopping)
    return catalog.part_public(part, own_dir=settings.own_parts_dir)


@router.get("/{name}", responses=_NOT_FOUND)
def read_part(name: str, settings: SettingsDep, parts: PartsDep) -> PartPublic:
    return catalog.part_public(parts.find(name), own_dir=settings.own_parts_dir)


@router.delete(
    "/{name}", status_code=status.HTTP_204_NO_CONTENT, response_class=Response,
    responses=errors({401: UNAUTHORIZED, 404: "unknown part",
                      409: "a sample part, or a part a queued or running scan uses",
                      422: INVALID}),
)
def delete_part(name: str, own: OwnPartsDep, manager: ManagerDep, _: TokenDep) -> Response:
    """Delete an own part and its recipes (the workstation's parts cannot be deleted, nor
    a part a queued or running scan uses: 409)."""
    own.delete(name, store=manager.store, queue_lock=manager.queue.lock)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get(
    "/{name}/thumbnail.png",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}}, **_NOT_FOUND},
)
def read_part_thumbnail(name: str, parts: PartsDep) -> Response:
    return Response(
        content=parts.thumbnail(parts.find(name)),
        media_type="image/png",
        headers={"Cache-Control": "max-age=3600"},
    )
