"""``/api/parts``: the parts of ``Settings.parts_dir`` and their pictures."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import Response

from stripescan.api import catalog
from stripescan.api.deps import SettingsDep
from stripescan.api.responses import INVALID, Responses, errors
from stripescan.api.schemas import PartPublic, PartsPublic

router = APIRouter(prefix="/api/parts", tags=["parts"])

_NOT_FOUND: Responses = errors({404: "unknown part", 422: INVALID})


@router.get("")
def read_parts(settings: SettingsDep) -> PartsPublic:
    return catalog.read_parts(parts_dir=settings.parts_dir)


@router.get("/{name}", responses=_NOT_FOUND)
def read_part(name: str, settings: SettingsDep) -> PartPublic:
    return catalog.part_public(catalog.find_part(name, parts_dir=settings.parts_dir))


@router.get(
    "/{name}/thumbnail.png",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}}, **_NOT_FOUND},
)
def read_part_thumbnail(name: str, settings: SettingsDep) -> Response:
    part = catalog.find_part(name, parts_dir=settings.parts_dir)
    return Response(
        content=catalog.part_thumbnail(part),
        media_type="image/png",
        headers={"Cache-Control": "max-age=3600"},
    )
