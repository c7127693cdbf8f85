"""``/api/parts``: the sample parts and their pictures."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import Response

from stripescan.api import catalog
from stripescan.api.responses import INVALID, Responses, errors
from stripescan.api.schemas import PartPublic, PartsPublic

router = APIRouter(prefix="/api/parts", tags=["parts"])

_NOT_FOUND: Responses = errors({404: "unknown part", 422: INVALID})


@router.get("")
def read_parts() -> PartsPublic:
    return catalog.read_parts()


@router.get("/{name}", responses=_NOT_FOUND)
def read_part(name: str) -> PartPublic:
    return catalog.part_public(catalog.find_part(name))


@router.get(
    "/{name}/thumbnail.png",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}}, **_NOT_FOUND},
)
def read_part_thumbnail(name: str) -> Response:
    return Response(
        content=catalog.part_thumbnail(catalog.find_part(name)),
        media_type="image/png",
        headers={"Cache-Control": "max-age=3600"},
    )
