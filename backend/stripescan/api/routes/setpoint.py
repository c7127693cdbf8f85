"""``/api/setpoint``: the sensor's favourite stripe width, measured on a part."""

from __future__ import annotations

from fastapi import APIRouter

from stripescan.api.deps import ManagerDep, TokenDep
from stripescan.api.responses import INVALID, MALFORMED, TOO_LARGE, UNAUTHORIZED, errors
from stripescan.api.schemas import SetPointCreate, SetPointPublic

router = APIRouter(prefix="/api/setpoint", tags=["setpoint"])


@router.post(
    "",
    responses=errors({
        400: MALFORMED, 401: UNAUTHORIZED, 404: "unknown part", 413: TOO_LARGE, 422: INVALID,
        503: "another set-point measurement is running",
    }),
)
def measure_set_point(body: SetPointCreate, manager: ManagerDep, _: TokenDep) -> SetPointPublic:
    """Sweep the stripe width on a few profiles of the part and return the width whose
    centre lines are smoothest (the set point ``target_px``) with its band ``band_px``:
    what ``stripescan setpoint`` prints. Takes about 4 s (3 profiles x 4 frames; at most
    5 x 8, about 12 s); one at a time; nothing is stored."""
    return manager.set_point(body)
